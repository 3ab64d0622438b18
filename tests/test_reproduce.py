"""magnav reproduce --quick: every table and figure, resume after an interruption, clear errors."""

import json

import pytest

from magnav_gym.experiments.reproduce import pareto_front, reproduce


def test_pareto_front_by_hand():
    import numpy as np

    er = np.array([1.0, 2.0, 3.0, 1.5, 2.5])
    nmax = np.array([5.0, 3.0, 1.0, 6.0, 3.5])
    assert pareto_front(er, nmax).tolist() == [0, 1, 2]


@pytest.mark.slow
def test_quick_reproduce_interrupted_then_resumed(tmp_path, monkeypatch):
    """Interrupted after two chunks; then one chunk truncated (a kill during a copy) and the other replaced by
    another stage's file: resume recomputes both (with a warning), keeps what is valid, and the results are
    those of the seeds, not of the damaged files."""
    import numpy as np

    from magnav_gym.experiments import reproduce as R

    monkeypatch.setattr(R, "_learned_stage", lambda *a, **k: "")  # the learned stage is the benchmark's test
    out = tmp_path / "rq"
    with pytest.raises(KeyboardInterrupt):
        reproduce(str(out), quick=True, trials=4, progress=False, quiet=True, _stop_after_chunks=2)
    first = sorted(p.name for p in (out / "mc").glob("*.npz"))
    assert first == ["mode1_0000.npz", "mode2_0000.npz"]  # finished chunks kept, nothing half-written
    assert not list(out.rglob(".*tmp*"))
    good = dict(np.load(out / "mc" / "mode1_0000.npz"))
    mode2 = (out / "mc" / "mode2_0000.npz").read_bytes()
    (out / "mc" / "mode1_0000.npz").write_bytes(mode2[: len(mode2) // 2])  # truncated
    (out / "table4").mkdir(exist_ok=True)
    (out / "table4" / "data.npz").write_bytes(mode2)  # another stage's file in its place
    mtime = (out / "mc" / "mode2_0000.npz").stat().st_mtime_ns
    with pytest.warns(UserWarning, match="recomputing"):
        path = reproduce(str(out), resume=True, progress=False, quiet=True)
    assert (out / "mc" / "mode2_0000.npz").stat().st_mtime_ns == mtime  # a valid chunk is not redone
    again = dict(np.load(out / "mc" / "mode1_0000.npz"))
    for k in ("seeds", "Er", "NMax"):
        np.testing.assert_array_equal(again[k], good[k])  # recomputed to the same numbers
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
    with pytest.raises(FileNotFoundError, match="settings.json"):
        reproduce(str(tmp_path / "full"), resume=True, quiet=True, progress=False)
    (tmp_path / "part").mkdir()
    (tmp_path / "part" / "settings.json").write_text('{"quick": true, "trials": 4}')
    with pytest.raises(ValueError, match="--trials 4"):
        reproduce(str(tmp_path / "part"), resume=True, trials=8, quiet=True, progress=False)
