# darkpath site configuration — every field, documented.
# Validate with:  darkpath check-config deploy/site.example.yaml
# Relative paths are relative to this file's folder.

# Site name: one Zenoh key chunk (letters, digits, _ and -). Keys are darkpath/<site>/...
site: example

zenoh:
  mode: client                    # client (services), peer, or router
  connect: ["tcp/127.0.0.1:7447"] # router endpoint(s) the services connect to
  listen: []                      # extra endpoints this process listens on (peers)
  router_listen: ["tcp/127.0.0.1:7447"]  # where `darkpath router` / `darkpath up` listen
  config_file: null               # a Zenoh JSON5 file applied first (e.g. zenoh-client.json5)
  multicast_scouting: false       # keep off unless every host is on one trusted LAN
  connect_timeout_ms: -1          # -1: services wait for the router forever
  tls: null                       # {root_ca_certificate, certificate, private_key, enable_mtls}
  auth: null                      # {user, password} (router: dictionary_file of user:password)

map:
  path: maps/example.yaml         # ROS map_server YAML + PGM; shared with the robot's Nav2

cameras:                          # one entry per camera; `darkpath edge --camera <name>`
  cam0:
    source: rtsp://127.0.0.1:8554/cam0   # video file, rtsp://, http://, /dev/videoN, or a folder of images
    fps: null                     # overrides the video header (headers are often wrong)
    loop: false                   # loop a video file
    pace: true                    # play files at their frame rate (false: as fast as possible)
    start_time: 0.0               # capture time of a file's first frame
    speed: 1.0                    # paced playback speed of a file (2.0: twice real time)
    image_size: [640, 480]        # [width, height]
    intrinsics:                   # optional; from `darkpath calibrate intrinsics`
      camera_matrix: [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]
      distortion: [-0.25, 0.08, 0.0, 0.0, 0.0]   # k1 k2 p1 p2 k3 (fisheye: 4 values)
      model: standard             # standard | fisheye
    homography: null              # 3x3: undistorted pixel -> ground metres; or mark points:
    ground_points:                # >= 4 marked pairs, pixel as seen in the raw frame
      - {pixel: [102, 398], ground: [1.0, 1.0]}
      - {pixel: [548, 402], ground: [9.0, 1.0]}
      - {pixel: [520, 110], ground: [9.0, 7.0]}
      - {pixel: [130, 105], ground: [1.0, 7.0]}
    background:
      train_frames: 40            # frames of empty scene to learn min/max/max-difference
      k: 4.0                      # band width in units of D (PAPER.md §1)
      d_mode: pixel               # pixel (per-pixel D, measured better) or global (median of D(x))
      color: false                # segment in colour (all channels) instead of gray
      min_area_px: 60             # smallest blob in pixels
      min_area_m2: 0.02           # smallest blob on the ground
      update_rate: 0.02           # per-frame blend of background pixels into the model
      absorb_after_s: 30.0        # a blob still this long becomes background
      retrain_fraction: 0.6       # this much of the frame foreground at once: retrain
      morph_kernel: 3             # opening/closing kernel size, pixels
    shadow:
      enabled: true
      beta: 0.8                   # shadow if beta <= I / I_b <= gamma (eq. 2)
      gamma: 1.0                  # > 1 also removes highlights
    foot:                         # where on a blob the person stands
      axis: centroid              # centroid (camera ray through the blob centroid) or box (paper)
      half_depth_m: 0.18          # footprint centre behind the silhouette's near edge
      shadow_reach_m: 0.5         # legs lost as shadow are looked for this far below the blob
      occluder_height_m: 1.5      # the map's obstacles are this tall for the hidden-foot test
                                  # (a blob resting on an obstacle's image: feet unseen); set it
                                  # to the site's tallest furniture, 0 turns the test off
      hidden_fraction: 0.5        # a hidden foot is put this far along the floor the camera
                                  # cannot see behind the obstacle
      stack_ratio: 1.6            # a blob taller than this x a person's image height at its foot
                                  # point holds two people one behind the other: cut (0: off)
      person_height_m: 1.7        # the height that image height is computed for
    marker:                       # the guards' marker colour, OpenCV HSV (H 0-179), per camera
      hsv_lower: [5, 150, 120]
      hsv_upper: [22, 255, 255]
      min_score: 0.1              # fraction of blob pixels in range to count as evidence

fusion:                           # null = the tracker's tuned default (fusion/tracker.py)
  cycle_hz: 50.0                  # tracker cycle (publishes the track set every cycle)
  particles: null                 # per track (default 500)
  measurement_sigma: null         # σ_m of eq. 20, metres (default 0.15)
  process_noise: null             # motion noise (constant velocity: acceleration density)
  motion_model: null              # random_walk (the paper's A = I) or constant_velocity
  gate_sigmas: null               # association gate in standard deviations (default 1.5)
  max_batch_age_s: null           # older blob batches are dropped and counted
  reorder_window_s: null          # hold batches this long to put cameras in time order
  confirm_hits: null              # tentative -> confirmed
  delete_tau: null                # deletion window τ (frames)
  delete_log_likelihood: null     # weak-likelihood threshold (log of the marginal)
  history_length: null            # positions kept per track (bounded memory)
  hidden_sigma_m: null            # σ with which a foot-hidden blob moves its track (default 0:
                                  # it only keeps the track alive)
  hidden_explain_m: null          # a foot-hidden blob this close to a track (or to a seen-foot
                                  # blob) does not start a track (default 2.0, 0: off)
  marker_weight_m: null           # association cost of an unmarked blob for a track believed a
                                  # guard, metres per nat (default 1.0, 0: marker not used)
  seed: 0

scorer:
  fov_deg: 180.0                  # guard field of view (±90° about its heading)
  max_range_m: null               # optional sight range
  proximity_d_max_m: 10.0         # proximity = 1 - d / d_max, clipped to [0, 1]
  dark_path_alpha: 4.0            # covert path transform weight of visibility
  calibration: null               # JSON from `darkpath scorer calibrate --runs DIR` (labelled
                                  # runs) or `--simulate N --site S` (simulated on this map);
                                  # null: the default prior (cross-family validated)
  threshold: 0.5                  # covert-score threshold when no calibration is given
  alert_margin: 0.05              # hysteresis around the threshold
  min_track_s: 8.0                # no verdict on tracks younger than this
  intercept_lookahead_s: 3.0      # intercept target: where the intruder will be this far ahead
  role_rule: friendly             # friendly (marker evidence) or second_entity (paper's rule)
  friendly_threshold: 0.5
  visibility_cache: null          # folder for the generalized map cache (default .darkpath-cache)
  publish_hz: 2.0                 # scores and intercept updates per second
  update_hz: 10.0                 # track sets scored per second (fusion publishes faster)
  guard_beat: null                # the guards' patrol loop [[x, y], ...] metres (>= 3 points)
                                  # for `scorer calibrate --simulate`; null: generated on the map

robot:
  enabled: true
  namespace: ""                   # zenoh-bridge-ros2dds namespace, e.g. /bot1
  goal_topic: goal_pose           # Nav2's bt_navigator listens here
  frame_id: map
  rate_limit_hz: 1.0              # at most this many goals per second
  rmw_zenoh: false                # also publish in the rmw_zenoh key form
  domain_id: 0
  pose_key: null                  # Zenoh key of the robot's pose (CDR), e.g. bot1/amcl_pose
  pose_type: PoseStamped          # PoseStamped or Odometry
