# A training world for the outcome PENN (collected on training seed 1, never evaluated on): the paper's
# arena with three obstacles of three sizes off the crowded centre, two of them on the robot's
# diagonal, unaware social-force humans (docs/studies/obstacle-dawdling.md).
name: train-obstacles-diagonal
robot: {start: [-8, -8], goal: [8, 8]}
crowd:
  aware: false
obstacles:
- {center: [-4.0, -4.5], radius: 0.8}
- {center: [4.5, 4.0], radius: 1.3}
- {center: [3.0, -3.0], radius: 1.0}
