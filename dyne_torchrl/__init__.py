"""dyne-torchrl: dynamics-aware action embeddings (DynE) and isometric regularization on TorchRL.

Importing the package selects MuJoCo's OpenGL backend (via ``dyne_envs``) before mujoco loads.
"""

import dyne_envs  # noqa: F401  (first: chooses MUJOCO_GL before mujoco/dm_control are imported)

__version__ = "0.1.0"

from dyne_torchrl.config import register_configs
from dyne_torchrl.config.naming import register_resolver

# The YAML groups of conf/ list their typed schema first in their defaults: it must be stored
# before Hydra composes any of them; their run directories use the ``dyne_run`` resolver.
register_configs()
register_resolver()
