#!/usr/bin/env python3
"""One paper-preset planning update (500 samples x 4 skills x 10 iterations, MPPI, 8 model steps
per skill) in Rust (dexwm_py.Planner) against a reference planner written in Python, in one run.

The Python planner does what the Rust one does, the way a Python research code base would: the
same MPPI over the same skill space (sampling and refits in numpy), the same default model
(models/reshaping.safetensors) in PyTorch, Chamfer by two scipy cKDTree queries and EMD by scipy's
cdist + linear_sum_assignment; skills are placed next to the predicted clay and mapped to hand
particles by dexwm_py (ReshapingScene.place_skill, Hand.particles), as it has no kinematics of its
own. Both run on 2 threads.

The Rust update runs in full. Every Python candidate costs the same work whatever the others do,
so the Python planner is timed on --python-samples candidates of each of --python-iterations
iterations and its time is scaled to 500 x 10 candidates (--python-samples 500
--python-iterations 10 times it in full: about an hour and a half on 2 cores). Before timing, the
Python planner scores the Rust plan's best sequence: both predictions of it must agree.

    .venv/bin/python benches/plan_vs_python.py [--python-samples 24] [--python-iterations 2] [--keep 0.5]
        [--precision bf16]

With --keep the Rust planner prunes candidates after each skill (successive halving, `keep` of
`[planner]`); the Python planner predicts every candidate in full. With --precision bf16 the Rust
model runs its per-edge products in bf16 (CPUs with AVX512_BF16); the Python one stays in f32.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import dexwm_py
import numpy as np
import torch
from dexwm_py import model as dm
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

MODEL = Path(__file__).resolve().parent.parent / "models" / "reshaping.safetensors"
STAGES = ("placement", "fk", "model", "cost")


class ReferencePlanner:
    """Sampling MPC over skill sequences in Python: MPPI as `dexwm_plan::Optimizer::Mppi`
    (temperature 0.1 of the cost spread, fixed spread), parameters as `SkillSpace::decode`."""

    def __init__(self, scene: dexwm_py.ReshapingScene, net: torch.nn.Module, config: dict) -> None:
        self.scene, self.net, self.config = scene, net, config
        self.space = config["space"]
        self.hand = dexwm_py.Hand.builtin(scene.hand)
        self.particle_set = scene.hand_particle_set
        self.timing = dict.fromkeys(STAGES, 0.0)

    def decode(self, skill: int, params: np.ndarray) -> dict:
        s = self.space
        v = np.clip(params, -1.0, 1.0)
        name = s["skills"][skill]

        def lerp(r: list[float], x: float) -> float:
            return r[0] + (r[1] - r[0]) * (x + 1.0) / 2.0

        press = name == "palm_press"
        return {
            "skill": name,
            "yaw0": float(np.pi * v[2]),
            "yaw": float(s["yaw"] * v[3]),
            "close": 0.0 if press else lerp(s["close"], v[4]),
            "depth": s["clearance"] + lerp(s["depth"], v[4]) if press else 0.0,
            "offset": [float(s["offset"] * v[0]), float(s["offset"] * v[1])],
            "clearance": s["clearance"],
        }

    def predict(self, obj: np.ndarray, sequence: list[tuple[int, np.ndarray]]) -> np.ndarray | None:
        t = self.timing
        for skill, params in sequence:
            t0 = time.perf_counter()
            try:
                q0, targets = self.scene.place_skill(self.decode(skill, params), self.space["steps"], obj)
            except dexwm_py.DexwmError:
                return None
            t1 = time.perf_counter()
            x = self.hand.particles(self.particle_set, np.vstack([q0[None], targets]))
            actions = np.diff(x, axis=0)
            t2 = time.perf_counter()
            with torch.no_grad():
                roll = self.net.rollout(torch.from_numpy(obj), torch.from_numpy(x[0]), torch.from_numpy(actions))
            obj = roll[-1].numpy()
            t3 = time.perf_counter()
            t["placement"] += t1 - t0
            t["fk"] += t2 - t1
            t["model"] += t3 - t2
        return obj

    def cost(self, pred: np.ndarray, target: np.ndarray) -> float:
        t0 = time.perf_counter()
        cd = cKDTree(target).query(pred)[0].mean() + cKDTree(pred).query(target)[0].mean()
        c = cdist(pred.astype(np.float64), target.astype(np.float64))
        rows, cols = linear_sum_assignment(c)
        j = float(cd + c[rows, cols].mean())
        self.timing["cost"] += time.perf_counter() - t0
        return j

    def plan(self, target: np.ndarray, samples: int, iterations: int, seed: int = 0) -> float:
        """One update: `iterations` rounds of `samples` candidates; returns the best cost."""
        cfg, rng = self.config, np.random.default_rng(seed)
        h, skills = cfg["horizon"], len(self.space["skills"])
        probs = np.full((h, skills), 1.0 / skills)
        mean, std = np.zeros((h, 5)), np.tile(np.asarray(cfg["init_std"], float), (h, 1))
        obj = self.scene.object_particles()
        best = np.inf
        for _ in range(iterations):
            k = np.stack([rng.choice(skills, size=samples, p=probs[i]) for i in range(h)], 1)  # (S, h)
            x = mean + std * rng.standard_normal((samples, h, 5))
            x[..., 2] = (x[..., 2] + 1.0) % 2.0 - 1.0  # the start yaw wraps
            x = np.clip(x, -1.0, 1.0)
            costs = np.full(samples, np.inf)
            for s in range(samples):
                pred = self.predict(obj, [(int(k[s, i]), x[s, i]) for i in range(h)])
                if pred is not None:
                    costs[s] = self.cost(pred, target)
            ok = np.isfinite(costs)
            if not ok.any():
                continue
            best = min(best, costs[ok].min())
            c = costs[ok]
            w = np.exp(-(c - c.min()) / max(cfg["optimizer"]["temperature"] * (c.mean() - c.min()), 1e-12))
            w /= w.sum()
            for i in range(h):
                freq = np.bincount(k[ok, i], weights=w, minlength=skills)
                probs[i] = np.maximum(freq, 0.05)
                probs[i] /= probs[i].sum()
                mean[i] = w @ x[ok, i]
                yaw = np.pi * x[ok, i, 2]
                mean[i, 2] = np.arctan2(w @ np.sin(yaw), w @ np.cos(yaw)) / np.pi
        return best


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--python-samples", type=int, default=24, help="candidates per iteration timed in Python")
    p.add_argument("--python-iterations", type=int, default=2, help="iterations timed in Python")
    p.add_argument("--samples", type=int, help="override the paper preset's 500 samples (both planners)")
    p.add_argument("--iterations", type=int, help="override the paper preset's 10 iterations (both planners)")
    p.add_argument("--keep", type=float, help="successive halving in Rust: share of candidates kept after each skill")
    p.add_argument("--model", type=Path, default=MODEL, help="the model both planners predict with")
    p.add_argument(
        "--precision", default="f32", choices=["f32", "bf16"], help="Rust's dense layers (bf16: CPUs with AVX512_BF16)"
    )
    p.add_argument("--hand", default="ability")
    p.add_argument("--letter", default="X")
    args = p.parse_args()
    torch.set_num_threads(2)
    dexwm_py.set_num_threads(2)
    scene = dexwm_py.ReshapingScene(args.hand)
    target = dexwm_py.letter_target(args.letter)
    config = None if args.keep is None else {"keep": args.keep}
    model = dexwm_py.WorldModel(args.model, precision=args.precision)
    planner = dexwm_py.Planner(
        model=model, preset="paper", config=config, samples=args.samples, iterations=args.iterations
    )
    cfg = planner.config
    n_candidates = cfg["samples"] * cfg["iterations"]
    forwards = n_candidates * cfg["horizon"] * cfg["space"]["steps"]

    t = time.perf_counter()
    update = planner.plan(scene, target)
    t_rust = time.perf_counter() - t
    rt = update["timing"]
    cpu = sum(rt[s] for s in STAGES)

    ref = ReferencePlanner(scene, dm.load(args.model).eval(), cfg)
    # The same candidate through both: Rust's best sequence, scored by the Python planner.
    best_seq = [(int(c["skill"]), np.asarray(c["params"], float)) for c in update["choices"]]
    pred = ref.predict(scene.object_particles(), best_seq)
    if pred is None:
        raise SystemExit("the Python planner could not place the Rust plan's skills")
    j_py = ref.cost(pred, target)
    print(f"Rust's best plan: J = {update['cost']:.5f} predicted in Rust, {j_py:.5f} in the Python planner")
    if abs(j_py - update["cost"]) > 2e-3:
        raise SystemExit("the two planners disagree on the same plan")

    ref.timing = dict.fromkeys(STAGES, 0.0)
    t = time.perf_counter()
    ref.plan(target, args.python_samples, args.python_iterations)
    timed = args.python_samples * args.python_iterations
    t_py = (time.perf_counter() - t) * n_candidates / timed
    py_total = sum(ref.timing.values())

    preset = "paper preset" if (args.samples, args.iterations) == (None, None) else "paper preset with overrides"
    print(
        f"{preset}: {cfg['samples']} samples x {cfg['horizon']} skills x {cfg['iterations']} iterations, "
        f"{cfg['space']['steps']} steps per skill = {forwards:,} model forwards; {args.hand}, letter {args.letter}"
    )
    if args.precision != "f32":
        print(f"Rust's model runs its per-edge products in {args.precision}; Python's is f32")
    if cfg["keep"] < 1.0:
        print(f"Rust drops all but the best {cfg['keep']} of the candidates after each skill but the last")
    print(
        f"Rust   (dexwm_py.Planner, 2 threads, {args.precision}): {t_rust:8.1f} s; best J {update['cost']:.4f} "
        f"(doing nothing {update['current_cost']:.4f})"
    )
    print("         CPU time: " + ", ".join(f"{s} {100 * rt[s] / cpu:.2f} %" for s in STAGES))
    scaled = "" if timed == n_candidates else f" (timed on {timed} of {n_candidates} candidates, scaled)"
    print(f"Python (PyTorch + scipy, 2 threads):  {t_py:8.1f} s{scaled}")
    print("         time:     " + ", ".join(f"{s} {100 * ref.timing[s] / py_total:.2f} %" for s in STAGES))
    print(f"ratio (Python / Rust): {t_py / t_rust:.2f}x")


if __name__ == "__main__":
    main()
