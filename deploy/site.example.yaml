# darkpath site configuration — every field, documented.
# Validate with:  darkpath check-config deploy/site.example.yaml
# Relative paths are relative to this file's folder.
# Several hosts: each host may hold only what it runs (deploy/site.camera.example.yaml,
# deploy/site.core.example.yaml), or all hosts share this one file: a host checks only the
# sources of the cameras it runs (`check-config --camera NAME` / `--core`).

# Site name: one Zenoh key chunk (letters, digits, _ and -). Keys are darkpath/<site>/...
site: example

zenoh:
  mode: client                    # client (services), peer, or router
  connect: ["tcp/127.0.0.1:7447"] # router endpoint(s) the services connect to
  listen: []                      # extra endpoints this process listens on (peers)
  router_listen: []               # where `darkpath router` / `darkpath up` listen; empty: the
                                  # listen endpoints of config_file, else tcp/127.0.0.1:7447
                                  # (several hosts: e.g. ["tcp/0.0.0.0:7447"])
  config_file: null               # a Zenoh JSON5 file applied first (e.g. zenoh-client.json5)
  multicast_scouting: false       # keep off unless every host is on one trusted LAN
  connect_timeout_ms: -1          # -1: services wait for the router forever
  tls: null                       # {root_ca_certificate, certificate, private_key, enable_mtls}
  auth: null                      # {user, password} (router: dictionary_file of user:password)
  security:                       # credentials of `darkpath secure init` (README: Security)
    dir: secure                   # site CA, <identity>.pem / -key.pem, zenoh-router.json5
    enabled: null                 # null: on when dir holds ca.pem; false: plain tcp (development only)
    identity: null                # commands' identity on this host (default operator; viewer: read-only)
  reconnect_ms: 250               # clients retry the router this often (back this soon after it returns)

map:                              # needed where the scorer runs; a camera host may leave it out
                                  # (or lack its file: its edge then runs without the map and
                                  # its hidden-foot test, and its foot points differ)
  path: maps/example.yaml         # ROS map_server YAML + PGM; shared with the robot's Nav2
  margin_m: 2.0                   # coordinates further outside the map are invalid input

start_at: null                    # wall-clock time (Unix seconds or ISO 8601 with a zone, e.g.
                                  # 2026-12-16T23:00:00Z) at which every paced file source plays
                                  # its first frame: recordings replay in step on several hosts;
                                  # a late or restarted edge skips to the frame due (edge --start-at);
                                  # once playing, no frame is skipped (status: behind_s)
clock_skew_s: 2.0                 # how far ahead of its receiver's clock a role or intercept
                                  # target may be stamped; further is refused as "future"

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
      model: w4                   # w4 (the paper's band rule), mog2 or knn (OpenCV's)
      train_frames: 40            # training samples per pixel (people may walk and stand meanwhile):
                                  # a first model from the first 40 frames, then ...
      train_stride: 3             # ... fitted again from every 3rd of the first 120 frames, a
                                  # window that outlasts a passer-by (1: no second fit)
      k: 4.0                      # band width in units of D (PAPER.md §1)
      d_mode: pixel               # pixel (per-pixel D, measured better) or global (median of D(x))
      color: false                # segment in colour (all channels) instead of gray
      update_rate: 0.02           # per-frame blend of background pixels into the model
      absorb_after_s: 120.0       # a blob still this long becomes background (people wait)
      retrain_fraction: 0.6       # this much of the frame foreground at once: retrain
      retrain_after_frames: 2     # ... for this many frames in a row
      update_every: 8             # upkeep (update, band, ghosts) every n frames
      reject_sigma: 2.5           # training: a sample this many robust sigmas (MAD) off the
                                  # pixel's median is a passer-by, not background
      d_floor: 2.0                # D is at least this many grey levels
      flutter_fraction: 0.2       # a second band where rejected training samples recur near one
                                  # value in this share of samples (tape, leaves; 0: off)
      flutter_runs: 4             # ... in at least this many separate runs (not a stander)
      gain_compensation: true     # divide out the camera's automatic gain
      gain_sample_step: 8         # gain measured on every 8th pixel and row
      band_quantile: 0.1          # N and M keep tracking this low/high quantile of background
      band_step: 2.0              # ... this many grey levels per upkeep (0: band fixed)
      ghost_edge_ratio: 0.5       # a blob whose outline is an edge of the background, not of
                                  # the frame (< this fraction), is a ghost: absorbed (0: off)
      mog2: {history: 500, var_threshold: 16.0, detect_shadows: true}   # model: mog2
      knn: {history: 500, dist2_threshold: 400.0, detect_shadows: true} # model: knn
    blobs:
      min_area_px: 60             # smallest blob in pixels
      min_area_m2: 0.02           # smallest blob on the ground
      morph_kernel: 3             # closing kernel size, pixels of the reduced mask
      scale: 2                    # labelling on the mask reduced by this
      min_fill: 0.3               # a reduced pixel is on at this fill
      open_iterations: 0
      close_iterations: 1
      connectivity: 8
    mask:                         # image regions to ignore, polygons in raw pixels
      ignore:                     # (timestamp overlays, fluttering tape, trees, screens)
        - [[0, 0], [200, 0], [200, 24], [0, 24]]
    shadow:
      enabled: true
      beta: 0.8                   # shadow if beta <= I / I_b <= gamma (eq. 2)
      gamma: 1.0                  # > 1 also removes highlights
      chroma_tol: 0.1             # colour: a shadow darkens the channels alike, to this
    foot:                         # where on a blob the person stands
      axis: centroid              # centroid (camera ray through the blob centroid) or box (paper)
      half_depth_m: 0.18          # footprint centre behind the silhouette's near edge
      shadow_reach_m: 0.5         # legs lost as shadow are looked for this far below the blob
      occluder_height_m: 1.5      # the map's obstacles are this tall for the hidden-foot test
                                  # (a blob resting on an obstacle's image: feet unseen); set it
                                  # to the site's tallest furniture, 0 turns the test off
      hidden_fraction: 0.5        # a hidden foot is put this far along the floor the camera
                                  # cannot see behind the obstacle
      seen_height_m: 1.55         # a blob flagged hidden that is as tall as a person this tall
                                  # at its near edge shows the whole person: feet in view,
                                  # located as seen (0: off)
      stack_ratio: 1.6            # a blob taller than this x a person's image height at its foot
                                  # point holds two people one behind the other: cut (0: off);
                                  # an upper part that reaches the near one is placed where a
                                  # person with his head at its top stands
      person_height_m: 1.7        # a standing person's height (0.5-2.5 m): the person model
      person_width_m: 0.5         # a person's width, arms in
      min_height_m: 0.6           # a blob shorter than a person this tall at its foot: dropped
      join_gap_m: 1.0             # a too-short blob this near above another: one person (split
                                  # clothing: legs like the floor), joined (0: off)
      split_width_ratio: 1.7      # a full-height blob wider than this many person widths:
                                  # people side by side, cut at the column profile; one not
                                  # that wide but upright with two heads on its outline is
                                  # cut at the neck between them (0: both off)
      noise_ratio: 0.1            # a foot point's image error as a fraction of a person's pixel
                                  # height there, mapped through H into a ground covariance sent
                                  # with each blob (long along the camera's ray, growing with
                                  # distance; edge/ground_noise.py); 0: none sent (fusion then
                                  # uses fusion.gate.sigma)
      hidden_noise_ratio: 0.5     # the same for the foot row when the feet are hidden
      noise_floor_m: 0.2          # added to every blob's ground std: footprint, calibration
    marker:                       # the guards' marker colour, OpenCV HSV (H 0-179), per camera
      hsv_lower: [5, 150, 120]
      hsv_upper: [22, 255, 255]
      min_score: 0.1              # fraction of blob pixels in range to count as evidence
    backlog:                      # batches held while no fusion can receive them (router down,
                                  # core not up yet); sent on return, right after the live one
      max_bytes: 4000000          # at most this many encoded bytes (the oldest go first)
      max_age_s: 30.0             # a held batch older than this is let go (counted in the status)

fusion:                           # the tracker's settings (fusion/params.py); omit a key for its default
  filter:
    particles: 500                # per track
    motion_model: constant_velocity  # or random_walk (the paper's A = I)
    process_noise: 0.3            # constant velocity: acceleration density m²/s³ (random walk: m/√s)
    seed: 0
  gate:
    sigma: 0.3                    # σ_m of eq. 20, metres (gate, weights and initiation): the
                                  # edge's ground error, far people included (bench/RESULTS.md)
    sigmas: 1.5                   # association gate in standard deviations
    floor_m: 1.25                 # ... or within this distance
  marker:
    weight_m: 1.0                 # association cost of an unmarked blob for a track believed a
                                  # guard, metres per nat (0: marker not used)
  hidden:
    sigma_m: 0.0                  # σ with which a foot-hidden blob moves its track (0: it only
                                  # keeps the track alive)
    explain_m: 2.0                # a foot-hidden blob this close to a track (or to a seen-foot
                                  # blob) does not start a track (0: off)
    weigh_with_cov: true          # a foot-hidden blob that carries the edge's ground covariance
                                  # (long along the ray) moves its track with it (false: presence)
    start_tracks: false           # true: a foot-hidden blob far from everyone may start a track
                                  # (a person entering with his feet cut by the image border);
                                  # false: only seen feet start tracks (guesses behind desks and
                                  # walls land metres off and start false ones)
  initiation:
    window: 3                     # K of N frames: N
    hits: 2                       # K
  deletion:
    tau: 10                       # deletion window τ (frames)
    log_lik_threshold: -4.0       # weak-likelihood threshold (log of the marginal)
    confirm_hits: 2               # tentative -> confirmed
    stitch_birth_m: 0.5           # a track born this near a confirmed one is its child; when the
                                  # parent is deleted as stale, a child born within
    stitch_within_s: 5.0          # this long before and still within
    stitch_keep_m: 1.0            # this distance goes on with its id (0 m birth: never)
  occlusion:                      # people hidden by people (fusion/occlusion.py); the geometry is
                                  # each camera's own calibration above (no calibration: no hold)
    hold_s: 0.0                   # a track hidden behind another tracked person's blob is kept
                                  # (coasting, unreported) this long after its last measurement;
                                  # 0: never held (default: measured, it did not help on average)
    box_margin: 0.1               # that blob's image box widened by this fraction of its width per side
    outside_likelihood: 0.05      # weight of a held track's particles outside that box (1: none moved)
    min_apart_m: 0.75             # a track this near the hiding blob's ground point is not held
    min_age_s: 2.0                # only tracks seen over at least this long are held
  feeder:
    max_batch_age_s: 2.0          # older blob batches are too old for the filters: they refine
                                  # the tracks' history instead (status tracker.<camera>.to_history)
    max_late_s: 30.0              # older still: dropped and counted (tracker.<camera>.late)
    max_future_s: 10.0            # a camera's batches this far ahead of the site clock are dropped
                                  # (less far: held until the site clock reaches them)
    max_wait_s: 0.1               # a frame waits for a late camera at most this long (each
                                  # camera's own wait is learned from its lateness)
    max_camera_hz: 60.0           # batches one camera may send per second of capture time (an
                                  # outage's backlog passes; a flood: tracker.<camera>.over_rate)
  history_length: 256             # positions kept per track (bounded memory)

state_dir: null                   # what survives a restart: fusion's reserved track ids, the
                                  # scorer's role overrides (default .darkpath-state beside this file)

scorer:
  fov_deg: 180.0                  # guard field of view (±90° about its heading)
  max_range_m: null               # optional sight range
  proximity_d_max_m: 10.0         # proximity = 1 - d / d_max, clipped to [0, 1]
  dark_path_alpha: 4.0            # covert path transform weight of visibility
  calibration: null               # JSON from `darkpath scorer calibrate --runs DIR` (labelled
                                  # runs) or `--simulate N --site S` (simulated on this map);
                                  # null: the default prior (cross-family validated)
  threshold: null                 # covert-score threshold; null: the calibration's own (the default prior's without one)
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
  max_target_age_s: 5.0           # a target older than the newest one by more than this is stale

console:                          # `darkpath console` (and `darkpath up` once a user exists)
  listen: 127.0.0.1               # 0.0.0.0 to serve the LAN (put TLS in front: a reverse proxy)
  port: 8420                      # 0: any free port (printed)
  users: {}                       # `darkpath console --site S --add-user NAME --role operator|viewer`
                                  # writes NAME: {role: ..., password_scrypt: scrypt$...}
  events_db: null                 # SQLite event history (default <site>.events.sqlite here)
  retention_days: 30.0            # events (and their figure-3 PNGs) older than this are deleted
  push_hz: 15.0                   # track updates per second to each page
  max_message_bytes: 4096         # a larger WebSocket message is refused
  session_hours: 12.0             # a login lasts this long
