"""Timing helpers shared by the Python benchmark scripts beside it."""

from __future__ import annotations

import json
import platform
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


def cpu() -> str:
    """The CPU's model name and its widest vector instruction set, for every timing."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.processor() or "unknown CPU"
    name = next((line.split(":", 1)[1].strip() for line in text.splitlines() if line.startswith("model name")), "?")
    flags = next((line for line in text.splitlines() if line.startswith("flags")), "")
    isa = "AVX-512" if " avx512f" in flags else "AVX2" if " avx2" in flags else "no AVX2"
    return f"{name}, {isa}"
