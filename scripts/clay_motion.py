"""How far and how fast the clay moves, in reshaping datasets or `dexwm plan` trajectories.

    python scripts/clay_motion.py out/default/*_reshape.mcap        # per file: centroid shift per episode
    python scripts/clay_motion.py --steps runs/T/trajectory.mcap    # per step of every episode (skill)
    python scripts/clay_motion.py --by-skill test48_strokes_xhand.mcap   # per skill: episodes that move nothing

The per-step table gives the clay centroid's horizontal speed, the speed of the hand particles
touching the clay (within 6 mm), and how many tracked clay particles lie within 4 mm of the table
(all of the bottom layer while the clay rests on it; few when it is thrown), then the clay's
footprint on the table at the start and the end of the file and how far its centroid moved.
"""

from __future__ import annotations

import argparse

import dexwm_py
import numpy as np

TOUCH = 0.006  # m: hand particles this close to a clay particle count as touching it
TABLE = 0.004  # m: clay particles this low count as on the table
MOVED = 0.002  # m: an episode whose clay particles all move less than this touched nothing


def largest_displacement(obj: np.ndarray) -> float:
    """How far the clay particle that moved most moved over the episode (m)."""
    return float(np.linalg.norm(obj[-1] - obj[0], axis=1).max())


def by_skill(path: str) -> dict[str, list[float]]:
    """Largest clay displacement of every reshaping episode, by the skill its header records."""
    ds = dexwm_py.Dataset(path)
    out: dict[str, list[float]] = {}
    for i, info in enumerate(ds.episodes):
        skill = info["params"].get("episode", {}).get("skill", "none recorded")
        out.setdefault(skill, []).append(largest_displacement(ds.episode(i)["object"]))
    return out


def per_skill(paths: list[str]) -> None:
    print(f"file skill: episodes that move no clay particle by {1e3 * MOVED:g} mm / episodes, median largest (mm)")
    for path in paths:
        for skill, moved in sorted(by_skill(path).items()):
            mm = 1e3 * np.array(moved)
            print(f"{path} {skill}: {int((mm < 1e3 * MOVED).sum())}/{len(mm)}, {np.median(mm):.1f}")


def episode_shift(obj: np.ndarray) -> float:
    """Horizontal distance the clay's centroid moved over the episode (m)."""
    return float(np.linalg.norm(obj[-1].mean(0)[:2] - obj[0].mean(0)[:2]))


def per_file(paths: list[str]) -> None:
    print("file: episodes, centroid shift per episode in mm (median, 90th percentile, largest)")
    for path in paths:
        ds = dexwm_py.Dataset(path)
        mm = 1e3 * np.array([episode_shift(ds.episode(i)["object"]) for i in range(len(ds))])
        print(f"{path}: {len(mm)}, {np.median(mm):.1f}, {np.percentile(mm, 90):.1f}, {mm.max():.1f}")


def per_step(path: str, step_seconds: float) -> None:
    ds = dexwm_py.Dataset(path)
    print(
        f"episode step: clay speed mm/step (m/s), hand touching the clay mm/step, clay particles on the table "
        f"(steps of {1e3 * step_seconds:g} ms)"
    )
    for i in range(len(ds)):
        e = ds.episode(i)
        obj, hand = e["object"], e["hand"]
        for t in range(len(obj) - 1):
            clay = 1e3 * float(np.linalg.norm(obj[t + 1].mean(0)[:2] - obj[t].mean(0)[:2]))
            near = np.linalg.norm(hand[t][:, None] - obj[t][None], axis=2).min(1) < TOUCH
            moved = np.linalg.norm(hand[t + 1] - hand[t], axis=1)
            touching = f"{1e3 * moved[near].mean():.1f}" if near.any() else "-"
            on_table = int((obj[t][:, 2] < TABLE).sum())
            print(f"{i} {t}: {clay:.1f} ({clay * 1e-3 / step_seconds:.2f}), {touching}, {on_table}")
    first, last = ds.episode(0)["object"][0], ds.episode(len(ds) - 1)["object"][-1]
    footprint = [f"{e[0]:.0f} x {e[1]:.0f}" for e in (1e3 * np.ptp(c[:, :2], axis=0) for c in (first, last))]
    moved = 1e3 * np.linalg.norm(last.mean(0)[:2] - first.mean(0)[:2])
    print(f"whole file: footprint {footprint[0]} mm -> {footprint[1]} mm, centroid moved {moved:.0f} mm")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("files", nargs="+")
    p.add_argument("--steps", action="store_true", help="one line per step of every episode")
    p.add_argument("--by-skill", action="store_true", help="per skill: episodes that move no clay, largest motion")
    p.add_argument(
        "--step-seconds",
        type=float,
        default=0.005,
        help="simulated time per model step (default: 50 substeps of 0.1 ms, the reshaping default)",
    )
    a = p.parse_args()
    if a.steps:
        for path in a.files:
            per_step(path, a.step_seconds)
    elif a.by_skill:
        per_skill(a.files)
    else:
        per_file(a.files)


if __name__ == "__main__":
    main()
