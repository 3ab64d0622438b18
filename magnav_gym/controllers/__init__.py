"""The paper's controllers as policies with SB3's predict() protocol (docs/model.md §5)."""

from .modes import POLICIES, Mode1, Mode2, Mode3, RandomPolicy, ScriptedPolicy, make_policy

__all__ = ["POLICIES", "Mode1", "Mode2", "Mode3", "RandomPolicy", "ScriptedPolicy", "make_policy"]
