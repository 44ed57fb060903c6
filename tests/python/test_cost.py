"""Chamfer and exact EMD against scipy and POT."""

from __future__ import annotations

import dexwm_py
import numpy as np
import ot
import pytest
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist


def clouds(kind: str, rng: np.random.Generator, n: int = 300) -> tuple[np.ndarray, np.ndarray]:
    if kind == "random":
        return rng.random((n, 3)).astype(np.float32) * 0.05, rng.random((n, 3)).astype(np.float32) * 0.05
    if kind == "ties":  # points on a lattice: many equal distances
        g = np.stack(np.meshgrid(*[np.arange(7)] * 3), -1).reshape(-1, 3)[:n].astype(np.float32) * 0.01
        return g, g[::-1] + np.float32(0.01)
    if kind == "duplicates":
        a = np.repeat(rng.random((n // 10, 3)).astype(np.float32), 10, axis=0)
        return a, rng.random((n, 3)).astype(np.float32)
    centres = rng.random((5, 3)) * 0.05  # clustered
    a = (centres[rng.integers(0, 5, n)] + rng.normal(0, 1e-3, (n, 3))).astype(np.float32)
    b = (centres[rng.integers(0, 5, n)] + rng.normal(0, 1e-3, (n, 3))).astype(np.float32)
    return a, b


@pytest.mark.parametrize("kind", ["random", "ties", "duplicates", "clustered"])
def test_emd_is_the_optimal_assignment(kind: str) -> None:
    rng = np.random.default_rng(0)
    a, b = clouds(kind, rng)
    cost = cdist(a.astype(np.float64), b.astype(np.float64))
    r, c = linear_sum_assignment(cost)
    scipy_cost = cost[r, c].sum()
    ours_r, ours_c = dexwm_py.linear_sum_assignment(cost)
    assert cost[ours_r, ours_c].sum() == pytest.approx(scipy_cost, rel=1e-9)
    assert sorted(ours_c) == list(range(len(a)))
    pot = ot.emd2(np.full(len(a), 1 / len(a)), np.full(len(b), 1 / len(b)), cost)
    value, assignment = dexwm_py.emd(a, b)
    assert value == pytest.approx(scipy_cost / len(a), rel=1e-6)
    assert value == pytest.approx(pot, rel=1e-6)
    assert np.linalg.norm(a - b[assignment], axis=1).mean() == pytest.approx(value, rel=1e-5)


def test_chamfer_matches_kdtree() -> None:
    rng = np.random.default_rng(1)
    a, b = clouds("random", rng)
    b = b[:200]
    expected = cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean()
    assert dexwm_py.chamfer(a, b) == pytest.approx(expected, rel=1e-5)


def test_bad_inputs() -> None:
    with pytest.raises(ValueError, match="equal size"):
        dexwm_py.emd(np.zeros((3, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="not finite"):
        dexwm_py.chamfer(np.array([[np.nan, 0, 0]]), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="square"):
        dexwm_py.linear_sum_assignment(np.zeros((2, 3)))


def test_cd_emd_is_the_planning_cost_against_scipy() -> None:
    rng = np.random.default_rng(2)
    a, b = clouds("clustered", rng)
    cost = cdist(a.astype(np.float64), b.astype(np.float64))
    r, c = linear_sum_assignment(cost)
    expected = cKDTree(b).query(a)[0].mean() + cKDTree(a).query(b)[0].mean() + cost[r, c].mean()
    assert dexwm_py.cd_emd(a, b) == pytest.approx(expected, rel=1e-5)
    assert dexwm_py.cd_emd(a, a) == 0.0
    with pytest.raises(ValueError, match="equal size"):
        dexwm_py.cd_emd(np.zeros((3, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="not finite"):
        dexwm_py.cd_emd(np.array([[np.inf, 0, 0]] * 2), np.zeros((2, 3)))
