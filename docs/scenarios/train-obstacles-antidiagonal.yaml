# A training world for the outcome PENN (collected on training seed 1, never evaluated on): the paper's
# arena crossed on the other diagonal past three obstacles of three sizes off the centre, aware
# social-force humans (docs/studies/obstacle-dawdling.md).
name: train-obstacles-antidiagonal
robot: {start: [-8, 8], goal: [8, -8]}
crowd:
  aware: true
obstacles:
- {center: [-3.5, 3.0], radius: 1.5}
- {center: [5.0, -4.5], radius: 0.6}
- {center: [0.0, -3.5], radius: 0.9}
