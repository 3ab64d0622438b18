"""The execution layer's helpers: every fan-out collects through them (benchmark, constrained, reproduce,
evaluate, calibrate), so their ordering contract is tested once here."""

from __future__ import annotations

from magnav_gym.experiments.execution import LocalBackend, ordered_map, progress_map


class _Reversed:
    """A backend whose units finish in the reverse order (as Ray's may)."""

    name = "reversed"

    def map(self, fn, units):
        for u in reversed(list(units)):
            yield u, fn(u)


def _square(unit: dict) -> int:
    return unit["k"] ** 2


def test_ordered_map_returns_results_in_unit_order_whatever_order_they_finish_in():
    units = [{"k": k, "tag": [k, "x"]} for k in (3, 1, 4, 1, 5)]  # equal units have equal results
    want = [9, 1, 16, 1, 25]
    assert ordered_map(_Reversed(), _square, units) == want
    assert ordered_map(LocalBackend(), _square, units) == want
    assert ordered_map(None, _square, units, "squares", progress=True) == want  # None: this process


def test_progress_map_yields_each_unit_once_with_its_result():
    units = [{"k": k} for k in range(6)]
    got = list(progress_map(_Reversed(), _square, units, "squares", progress=True))
    assert sorted(u["k"] for u, _ in got) == list(range(6))
    assert all(r == u["k"] ** 2 for u, r in got)
    assert [u["k"] for u, _ in got] == [5, 4, 3, 2, 1, 0]  # as they finish, not reordered
