"""Timing helpers shared by the Python benchmark scripts beside it."""

from __future__ import annotations

import json
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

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
    if " avx512_bf16" in flags:
        isa += " (with BF16)"
    return f"{name}, {isa}"


class PlannedUpdate(NamedTuple):
    """What `planned_update` measured of one update."""

    seconds: float
    """Wall-clock seconds of the update."""
    cost: float
    """Best predicted cost (the mean of an ensemble's members)."""
    done: float
    """CD + EMD of the clay after the executed skills, carried out in the simulator."""
    before: float
    """CD + EMD of the clay before."""
    every_member_gains: bool
    """Every member predicts the executed skills to lower the cost (what the closed loop needs to act)."""


def planned_update(
    hand: str,
    model: Any,
    config: dict[str, object],
    seed: int,
    target: Any,
    execute: int,
    steps: int = 8,
    preset: Any = "quick",
) -> PlannedUpdate:
    """One reshaping planning update from the start scene (`config` over `preset`), then its first
    `execute` skills carried out in the simulator."""
    import dexwm_py

    scene = dexwm_py.ReshapingScene(hand)
    planner = dexwm_py.Planner(model=model, preset=preset, config=config, seed=seed)
    t = time.perf_counter()
    update = planner.plan(scene, target)
    seconds = time.perf_counter() - t
    for placement in update["placements"][:execute]:
        scene.execute_skill(placement, steps=steps)
    clay = scene.object_particles()
    done = dexwm_py.chamfer(clay, target) + dexwm_py.emd(clay, target)[0]
    gains = all(c < update["current_cost"] for c in update["executed_costs"])
    return PlannedUpdate(seconds, update["cost"], done, update["current_cost"], gains)


def update_cells(updates: list[PlannedUpdate]) -> str:
    """Table cells of `planned_update` results over seeds: mean seconds, the best predicted costs, the costs after."""
    secs = statistics.mean(u.seconds for u in updates)
    best = ", ".join(f"{u.cost:.4f}" for u in updates)
    done = ", ".join(f"{u.done:.4f}" for u in updates)
    return f"{secs:.1f} | {best} | {done}"


SETTING_HEAD = (
    "| s per update | mean best predicted | every member predicts a gain | mean after the skills |\n|---|---|---|---|"
)
"""The columns of `setting_cells`, for a table with one leading column of its own."""


def setting_cells(updates: list[PlannedUpdate], baseline: float | None = None) -> str:
    """Table cells of one setting's updates: mean seconds (and the speed-up over `baseline`
    seconds), mean best predicted cost, the updates every member predicts to gain, the mean cost
    after the skills carried out."""
    secs = statistics.fmean(u.seconds for u in updates)
    speed = "" if baseline is None else f" ({baseline / secs:.2f}x)"
    return (
        f"{secs:.2f}{speed} | {statistics.fmean(u.cost for u in updates):.5f} | "
        f"{sum(u.every_member_gains for u in updates)}/{len(updates)} | {statistics.fmean(u.done for u in updates):.5f}"
    )


def target_cloud(name: str) -> Any:
    """A letter (one character) or a shipped example target by name."""
    import dexwm_py

    if len(name) == 1:
        return dexwm_py.letter_target(name)
    return dexwm_py.read_ply(str(ROOT / "examples" / "targets" / f"{name}.ply"))[0]
