"""The force table's disk cache returns exactly what a fresh build gives, and survives a bad file."""

import numpy as np

from magnav_gym.params import profile, replace
from magnav_gym.physics import forces


def test_disk_cache_roundtrip_and_corrupt_file(tmp_path, monkeypatch):
    monkeypatch.setenv("MAGNAV_CACHE_DIR", str(tmp_path))
    p = replace(profile("P"), **{"magnet.depth": 0.0231, "numerics.table_dx_half_range": 0.02})
    forces._cached_table.cache_clear()
    built = forces.force_table(p)
    files = list(tmp_path.glob("force_table_*.npy"))
    assert len(files) == 1 and not list(tmp_path.glob(".*tmp"))
    forces._cached_table.cache_clear()
    loaded = forces.force_table(p)
    assert np.array_equal(built.data, loaded.data) and np.array_equal(built.meta, loaded.meta)
    files[0].write_bytes(b"not a numpy file")
    forces._cached_table.cache_clear()
    rebuilt = forces.force_table(p)
    assert np.array_equal(built.data, rebuilt.data)
    forces._cached_table.cache_clear()


def test_cache_disabled(tmp_path, monkeypatch):
    monkeypatch.setenv("MAGNAV_CACHE_DIR", "")
    assert forces.cache_dir() is None
