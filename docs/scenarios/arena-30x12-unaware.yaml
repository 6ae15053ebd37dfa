# A 30 x 12 m arena with 10-30 unaware social-force humans and no obstacle: start and goal lie
# beyond the paper's +-10 m (docs/worlds.md measures every method here).
name: arena-30x12-unaware
arena_size: [30, 12]
robot: {start: [-13, 0], goal: [13, 0]}
crowd:
  n_humans: [10, 30]
  aware: false
