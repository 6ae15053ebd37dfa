"""lrmpc: socially aware robot navigation in crowds (LR-MPC and its baselines).

Importing the package is cheap: heavy dependencies (pyrvo, matplotlib, gymnasium,
and later torch and casadi) are imported lazily by the modules that need them.
"""

__version__ = "0.1.0"
