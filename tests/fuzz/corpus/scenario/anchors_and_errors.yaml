# Seed: YAML anchors, aliases, tags and a value out of range (rejected with the key's name).
name: &n anchors
vehicle:
  start: &p [1, 2, 3]
  start_yaw: !!float 1e-3
target: {position: *p}
camera: {fx: .inf}
