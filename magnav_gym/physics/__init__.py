"""The plant, one module per stage of the free-body diagram.

field (cuboid H) -> forces (magnetic, drag, gravity) -> contact (normal reaction, friction, regimes)
-> drive (DC motors / lag) -> plant (the step over substeps). Public API re-exported here.
"""

from .contact import REGIME_NAMES, rolling_threshold, sliding_threshold
from .drive import motor_steady_speed
from .field import field_H
from .forces import ForceTable, force_table, magnetic_force
from .lumen_field import lumen_field_H, lumen_force
from .lumen_geometry import Lumen, draw_lumen, load_lumen  # noqa: F401 - issue 23's lumens (§7.6)
from .lumen_plant import lumen_plant_step  # noqa: F401 - issue 23's 2-D plant step (§7.7)
from .plant import (DIAG_FIELDS, PARAM_FIELDS, REFERENCE_FIELDS, STATE_FIELDS, initial_state, pack_batch,
                    pack_params, plant_step, reference_array)

__all__ = ["DIAG_FIELDS", "PARAM_FIELDS", "REFERENCE_FIELDS", "REGIME_NAMES", "STATE_FIELDS", "ForceTable",
           "field_H", "force_table", "initial_state", "lumen_field_H", "lumen_force", "magnetic_force",
           "motor_steady_speed", "pack_batch", "pack_params", "plant_step", "reference_array",
           "rolling_threshold", "sliding_threshold"]
