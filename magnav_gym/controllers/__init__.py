"""The paper's controllers as policies with SB3's predict() protocol (docs/model.md §5); their gains in YAML
(``gains.py``, configs/controllers/)."""

from .gains import PRESETS, Mode1Gains, Mode2Gains, Mode3Gains, load_gains, load_preset
from .modes import POLICIES, Mode1, Mode2, Mode3, RandomPolicy, ScriptedPolicy, make_policy, policy_from_file

__all__ = ["POLICIES", "PRESETS", "Mode1", "Mode2", "Mode3", "Mode1Gains", "Mode2Gains", "Mode3Gains", "RandomPolicy",
           "ScriptedPolicy", "load_gains", "load_preset", "make_policy", "policy_from_file"]
