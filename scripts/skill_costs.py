"""Does a model rank skills toward a target as the simulator does? Predicted against realised CD + EMD.

    dexwm collect --hand ability --task reshaping --episodes 60 --seed 91 \
        --config examples/collect/with_strokes_one_per_clay.toml --out skills.mcap
    python scripts/skill_costs.py --data skills.mcap --target examples/targets/A.ply \
        --model models/reshaping_strokes.safetensors [--model M2 ...]

For every episode (one skill; with `skills_per_clay = 1` each starts from the block) the script
scores the clay against the target before the skill, after it as simulated, and after it as each
model predicts from the same start and the recorded hand motion (the planner's rollout). It prints
a row per episode, then per model: the mean bias of the predicted cost (predicted minus simulated),
the rank correlation of predicted and simulated costs, how many skills gain in the simulator and
how many the model predicts to gain, and where the simulator's best skill falls in the model's
ranking. Gains count beyond `--margin` (the planner's `min_improvement`, 0.0005). A model the
planner can use must rank the skills that gain above those that do not; one that predicts every
skill worse than the start never acts. The last figure, the predicted change of skills that
leave the clay as it was in the simulator, is the model's drift: gains smaller than it are noise.
"""

from __future__ import annotations

import argparse
from typing import Any

import dexwm_py
import numpy as np
from scipy.stats import spearmanr

STILL = 5e-5  # a skill whose simulated cost is within this of the start's left the clay as it was


def predict(model: dexwm_py.WorldModel, ep: Any, gate: float | None) -> np.ndarray:
    """The clay after the episode's recorded hand motion as `model` predicts it from the first frame.

    With `gate`, each step holds the clay particles farther than `gate` (m) from every hand particle
    (the planner's `motion_gate`): a probe of how much of the model's drift comes from clay the hand
    cannot be moving.
    """
    # Frame t's action moves it to frame t + 1; the last frame's is empty.
    obj, hand, act = ep["object"], ep["hand"], ep["particle_action"][: len(ep["object"]) - 1]
    return np.asarray(model.rollout(obj[0], hand[0], act, motion_gate=gate)[-1])


def skill_costs(
    data: str, target: np.ndarray, models: list[dexwm_py.WorldModel], gate: float | None = None
) -> list[dict[str, Any]]:
    """Per episode of `data`: its skill, the cost before and after (simulated, and as each model predicts)."""
    ds = dexwm_py.Dataset(data)
    rows: list[dict[str, Any]] = []
    for i, info in enumerate(ds.episodes):
        ep = ds.episode(i)
        rows.append(
            {
                "episode": i,
                "skill": info["params"].get("episode", {}).get("skill", "?"),
                "start": dexwm_py.cd_emd(ep["object"][0], target),
                "simulated": dexwm_py.cd_emd(ep["object"][-1], target),
                "predicted": [dexwm_py.cd_emd(predict(m, ep, gate), target) for m in models],
            }
        )
    return rows


def summarise(rows: list[dict[str, Any]], names: list[str], margin: float = 0.0005) -> list[str]:
    """Per model: bias, rank correlation, gains (beyond `margin`) realised and predicted, the best skill's rank."""
    start = np.array([r["start"] for r in rows], dtype=float)
    sim = np.array([r["simulated"] for r in rows], dtype=float)
    lines = [
        f"{len(rows)} skills; {int((sim < start).sum())} gain in the simulator, "
        f"{int((sim < start - margin).sum())} by more than {margin} (best {np.min(sim - start):+.5f})"
    ]
    best = int(np.argmin(sim))
    for k, name in enumerate(names):
        pred = np.array([r["predicted"][k] for r in rows], dtype=float)
        rho = spearmanr(pred, sim).statistic
        rank = int((pred < pred[best]).sum()) + 1
        promised = pred < start - margin
        # Skills that leave the clay where it was (as simulated): what the model predicts of no change.
        still = np.abs(sim - start) < STILL
        drift = f"{np.mean(pred[still] - sim[still]):+.5f}" if still.any() else "n/a"
        lines.append(
            f"{name}: bias {np.mean(pred - sim):+.5f} (predicted minus simulated), rank correlation {rho:.2f}, "
            f"{int(promised.sum())} predicted to gain more than {margin} ({int((promised & (sim < start)).sum())} "
            f"of them gain), the simulator's best skill ranked {rank} of {len(rows)}, "
            f"best predicted gain {np.min(pred - start):+.5f}; "
            f"on the {int(still.sum())} skills that leave the cost within {STILL} of the start, {drift}"
        )
    return lines


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", required=True, help="reshaping episodes, one skill each")
    p.add_argument("--target", required=True, help="target point cloud (PLY)")
    p.add_argument("--model", action="append", required=True, help="world model(s) to score")
    p.add_argument("--points", type=int, default=300, help="target points (the planner's 300)")
    p.add_argument("--gate", type=float, help="drop predicted motion of clay this far (m) from the hand")
    p.add_argument("--margin", type=float, default=0.0005, help="gains that count (the planner's min_improvement)")
    a = p.parse_args()
    target = dexwm_py.read_target(a.target, a.points)
    models = [dexwm_py.WorldModel.load(m) for m in a.model]
    rows = skill_costs(a.data, target, models, a.gate)
    print("episode  skill            start    simulated  " + "  ".join(f"model {k}" for k in range(len(models))))
    for r in rows:
        pred = "  ".join(f"{c:.5f}" for c in r["predicted"])
        print(f"{r['episode']:7d}  {r['skill']!s:15s}  {r['start']:.5f}  {r['simulated']:.5f}    {pred}")
    for line in summarise(rows, a.model, a.margin):
        print(line)


if __name__ == "__main__":
    main()
