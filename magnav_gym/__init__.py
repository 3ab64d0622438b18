"""magnav-gym: Gymnasium environments for a magnetically dragged soft microrobot (Guerra et al. 2026).

``import magnav_gym`` registers ``MagNav-v0``. The plant is usable without the env:
``magnav_gym.physics.plant_step``, ``magnav_gym.physics.field_H``, ``magnav_gym.physics.magnetic_force``.
"""

from .registration import ENV_ID, register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_ID", "__version__", "register_envs"]
