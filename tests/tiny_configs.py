"""Shared test fixtures: tiny training configs (the real recipes are too slow for tests)."""

PPO_YAML = """MagNav-v0:
  n_envs: 2
  n_timesteps: 256
  policy: MlpPolicy
  normalize: true
  n_steps: 64
  batch_size: 32
  n_epochs: 1
  policy_kwargs:
    net_arch: [16, 16]
"""
SAC_YAML = """MagNav-v0:
  n_envs: 2
  n_timesteps: 300
  policy: MlpPolicy
  normalize: true
  learning_starts: 100
  batch_size: 32
  buffer_size: 1000
  policy_kwargs:
    net_arch: [16, 16]
"""


def replaced(text: str, old: str, new: str, count: int = 1) -> str:
    """``text.replace(old, new)`` that fails when ``old`` is not in ``text`` exactly ``count`` times, so a test's
    edit of a shipped file cannot silently do nothing once that file's wording changes."""
    found = text.count(old)
    if found != count:
        raise AssertionError(f"test edit: expected {count} occurrence(s) of {old!r}, found {found}")
    return text.replace(old, new)
