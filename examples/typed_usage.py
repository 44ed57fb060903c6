"""A typed tour of dexwm_py, checked by `mypy --strict` in the test suite."""

from __future__ import annotations

import pickle
import sys
import tempfile
from pathlib import Path

import dexwm_py
import numpy as np


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "tour.mcap"
        with dexwm_py.DatasetWriter(path) as writer:
            writer.begin_episode(
                hand="leap",
                task="pushing",
                domain="sim",
                joint_names=["j0"],
                n_hand=1,
                n_object=2,
                object_correspondence=True,
                step_dt=0.1,
                params={"note": "typed example"},
            )
            writer.write_step(np.zeros((1, 3)), np.ones((2, 3)), np.zeros(1), np.full(1, 0.1), np.zeros((1, 3)))
            writer.end_episode()
        dataset = dexwm_py.Dataset(path)
        header = dataset.episodes[0]
        arrays = dataset.episode(header["index"])
        steps: int = header["steps"]
        print(f"{header['hand']} {header['task']}: {steps} step(s), object {arrays['object'].shape}")
        dexwm_py.write_ply(Path(tmp) / "state.ply", arrays["object"][0])
        points, properties = dexwm_py.read_ply(Path(tmp) / "state.ply")
        print(f"state.ply: {points.shape[0]} points, properties {sorted(properties)}")

    # A clay scene, one planning update with the embedded model, and its first skill carried out.
    hand = pickle.loads(pickle.dumps(dexwm_py.Hand("ability")))
    scene = dexwm_py.ReshapingScene(hand)
    scene.settle(1)
    planner = dexwm_py.Planner(samples=4, iterations=1)
    update = planner.plan(scene, dexwm_py.letter_target("T"))
    cost: float = update["cost"]
    lift = scene.execute_skill(update["placements"][0])
    print(f"planned {update['placements'][0]['skill']}: predicted cost {cost:.4f}, carried out: {lift is not None}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
