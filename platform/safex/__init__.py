"""safex: distributed experiments for constrained (safe) reinforcement learning.

Importing the package is cheap on purpose: heavy dependencies (torch, ray, mlflow,
mujoco) are imported by the subpackages that need them.
"""

__version__ = "0.1.0"
