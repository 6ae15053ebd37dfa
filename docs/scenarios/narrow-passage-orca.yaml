# An example scenario file: every field not given takes the default of lrmpc.sim.scenario.
# `lrmpc scenario obstacle-unaware` prints a complete file to start from.
name: narrow-passage-orca
arena_size: [20, 20]
time_limit: 120
robot: {start: [-8, 0], goal: [8, 0]}
obstacles:
  - {center: [0, 3.0], radius: 2.0}
  - {center: [0, -3.0], radius: 2.0}
crowd:
  n_humans: [10, 20]
  model: orca        # sf | orca
  aware: true        # humans avoid the robot
