# The paper's obstacle-unaware scenario seen through a 3 m sensor (the PENNs learned with 5 m):
# docs/worlds.md, "A sensor shorter than the PENN's".
name: obstacle-unaware-3m
robot: {start: [-8, -8], goal: [8, 8], sensing_range: 3.0}
crowd:
  aware: false
obstacles:
- center: [0, 0]
  radius: 1.0
