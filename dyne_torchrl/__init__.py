"""dyne-torchrl: dynamics-aware action embeddings (DynE) and isometric regularization on TorchRL.

Importing the package selects MuJoCo's OpenGL backend (via ``dyne_envs``) before mujoco loads.
"""

import dyne_envs  # noqa: F401  (first: chooses MUJOCO_GL before mujoco/dm_control are imported)

__version__ = "0.1.0"
