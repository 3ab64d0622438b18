"""``magnav compare``: a few controllers on the Table 4, Monte Carlo and robustness tasks of the evaluation
suite, with the statistics of Table 2. It is ``magnav benchmark`` restricted to those three tasks and to the
policies named on the command line (each learned one as the single model given, not a multi-seed recipe),
so every controller faces the same sampled plants and noise and runs in its own interface (a learned
policy in the env it was trained in).
"""

from __future__ import annotations

from pathlib import Path

from ..controllers import POLICIES
from ..params import UserInputError
from .benchmark import benchmark

TASKS = ("table4", "monte_carlo", "robustness")


def compare(policies=("mode1", "mode2", "mode3", "ppo", "sac"), trials: int = 500, seed: int = 7,
            out: str | None = None, progress: bool = True, quiet: bool = False, backend=None,
            overwrite: bool = False) -> Path:
    from .evaluate import shipped_policies

    scripted = tuple(p for p in policies if p in POLICIES)
    shipped = shipped_policies()
    learned = {}
    for p in policies:
        if p in POLICIES:
            continue
        path = shipped.get(p, Path(p))
        if path.is_dir():
            path = path / "model.zip"
        if not path.is_file():
            raise FileNotFoundError(f"unknown policy {p!r}: use {sorted(POLICIES)}, a shipped policy "
                                    f"{sorted(shipped)} or the path of a model.zip / run folder")
        learned[Path(p).stem if p not in shipped else p] = str(path)
    if "mode3" not in scripted:
        scripted = scripted + ("mode3",)  # the reference of the goal check and the normalised scores
    if len(scripted) + len(learned) < 2:
        raise UserInputError(f"--policies {','.join(policies)!r}: name a controller to compare with mode 3 (mode 3 "
                             f"is always in), e.g. --policies mode1,{next(iter(shipped), 'mode2')}")
    return benchmark(learned, scripted=scripted, tasks=list(TASKS), trials=trials, seed=seed,
                     out=out, sweep=False, progress=progress, quiet=quiet, backend=backend, overwrite=overwrite,
                     _command="compare")
