# An evaluation world with static obstacles (not in any training data): a 30 x 12 m arena crossed
# lengthwise past three obstacles of three sizes, 10-25 unaware social-force humans
# (docs/studies/obstacle-dawdling.md).
name: obstacles-30x12-unaware
arena_size: [30, 12]
robot: {start: [-13, 0], goal: [13, 0]}
crowd:
  n_humans: [10, 25]
  aware: false
obstacles:
- {center: [-6.0, 0.5], radius: 1.0}
- {center: [0.0, -1.0], radius: 1.5}
- {center: [6.5, 1.0], radius: 0.7}
