"""Timing helpers shared by the Python benchmark scripts beside it."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def best_per_call(fn: Callable[[int], None], calls: int, repeats: int = 7) -> float:
    """Seconds per call of the fastest of `repeats` runs of `fn(calls)`."""
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        fn(calls)
        best = min(best, (time.perf_counter() - t) / calls)
    return best


def criterion(name: str) -> float:
    """The median (s) criterion measured for benchmark `name` in its last run."""
    est = json.loads((ROOT / "target" / "criterion" / name / "new" / "estimates.json").read_text())
    return est["median"]["point_estimate"] * 1e-9
