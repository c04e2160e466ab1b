# A camera host's site file: only what this host runs (`darkpath edge --camera cam0`).
# Validate on the camera host with:  darkpath check-config /etc/darkpath/site.yaml
# Everything else (map, fusion, scorer, robot) lives in the core's file; deploy/site.example.yaml
# documents every field. Where obstacles hide feet, add the map too (`map: {path: ...}`, a copy
# of the core's): without it the edge has no hidden-foot test and says so in its log.
site: example                     # the same site name on every host

zenoh:
  connect: ["tcp/192.168.10.1:7447"]   # the router on the core host

# start_at: 2026-12-16T23:00:00Z  # replaying recordings on several hosts: the same on all

cameras:
  cam0:                           # this host's camera only; its name is the edge's identity
    source: rtsp://127.0.0.1:8554/cam0
    image_size: [640, 480]
    ground_points:                # from `darkpath calibrate ground` on this host
      - {pixel: [102, 398], ground: [1.0, 1.0]}
      - {pixel: [548, 402], ground: [9.0, 1.0]}
      - {pixel: [520, 110], ground: [9.0, 7.0]}
      - {pixel: [130, 105], ground: [1.0, 7.0]}
