"""magnav reproduce --quick: every table and figure, resume after an interruption, clear errors."""

import json

import pytest

from magnav_gym.experiments.reproduce import pareto_front, reproduce


def test_pareto_front_by_hand():
    import numpy as np

    er = np.array([1.0, 2.0, 3.0, 1.5, 2.5])
    nmax = np.array([5.0, 3.0, 1.0, 6.0, 3.5])
    assert pareto_front(er, nmax).tolist() == [0, 1, 2]


def test_quick_reproduce_interrupted_then_resumed(tmp_path):
    out = tmp_path / "rq"
    with pytest.raises(KeyboardInterrupt):
        reproduce(str(out), quick=True, trials=4, progress=False, quiet=True, _stop_after_chunks=1)
    first = sorted(p.name for p in (out / "mc").glob("*.npz"))
    assert first == ["mode1_0000.npz"]  # one finished chunk kept, nothing half-written
    assert not list(out.rglob(".*tmp*"))
    mtime = (out / "mc" / "mode1_0000.npz").stat().st_mtime_ns
    path = reproduce(str(out), resume=True, progress=False, quiet=True)
    assert (out / "mc" / "mode1_0000.npz").stat().st_mtime_ns == mtime  # not redone
    report = (path / "report.md").read_text()
    for section in ("Table 4", "Table 5", "Table 2", "Table 6", "Figure 9", "Checks against"):
        assert section in report
    for fig in ("fig6_time_series.png", "fig7b_mode3_signals.png", "fig8_monte_carlo_boxplots.png",
                "fig9_pareto.png", "fig10_shear_thinning.png"):
        assert (path / fig).stat().st_size > 1000
    data = json.loads((path / "report.json").read_text())
    assert data["table5"]["mean"]["mode3"]["NMax"] < data["table5"]["mean"]["mode1"]["NMax"]
    assert (path / "run.yaml").is_file()


def test_reproduce_errors(tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(FileExistsError, match="--resume"):
        reproduce(str(tmp_path / "full"), quick=True, quiet=True, progress=False)
    with pytest.raises(FileNotFoundError, match="resume"):
        reproduce(str(tmp_path / "missing"), resume=True, quiet=True, progress=False)
