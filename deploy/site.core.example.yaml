# The core host's site file: router, fusion, scorer and bridge; no camera source.
# Validate on the core host with:  darkpath check-config --core /etc/darkpath/site.yaml
# deploy/site.example.yaml documents every field.
site: example

zenoh:
  connect: ["tcp/127.0.0.1:7447"]      # the core's services reach the router locally
  router_listen: ["tcp/0.0.0.0:7447"]  # where `darkpath router` listens: the camera hosts reach it

map:
  path: maps/example.yaml         # the scorer's map (and the robot's)

robot:
  enabled: true
