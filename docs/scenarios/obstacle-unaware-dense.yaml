# The paper's obstacle-unaware scenario with a denser crowd: 30-40 unaware social-force humans
# around the central obstacle (issue 17's "dense" check; docs/outcome-labels.md measures it).
name: obstacle-unaware-dense
robot: {start: [-8, -8], goal: [8, 8]}
crowd:
  n_humans: [30, 40]
  aware: false
obstacles:
- center: [0, 0]
  radius: 1.0
