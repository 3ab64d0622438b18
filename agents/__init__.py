"""Learned controllers for MagNav-v0 (installed as ``magnav_agents``): SB3 PPO and SAC training on the
batched plant (``train``), the shared env factory (``factory``) and the shipped policies (``policies/``)."""
