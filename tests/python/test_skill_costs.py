"""scripts/skill_costs.py: predicted against simulated CD + EMD of recorded skills toward a target."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import Any

import dexwm_py
import numpy as np
from scipy.stats import spearmanr

MODEL = Path(__file__).resolve().parents[2] / "models" / "reshaping.safetensors"


def row(start: float, simulated: float, predicted: float) -> dict[str, Any]:
    return {"episode": 0, "skill": "palm_press", "start": start, "simulated": simulated, "predicted": [predicted]}


def test_the_summary_reports_bias_ranking_and_gains_of_known_rows(script: ModuleType) -> None:
    # Three skills from a start of 0.020: the simulator gains with the first two; the model
    # predicts every skill 0.001 worse than simulated, so only the first is predicted to gain.
    sim = [0.0180, 0.0195, 0.0230]
    rows = [row(0.020, s, s + 0.001) for s in sim]
    head, model = script.summarise(rows, ["m"])
    assert head == "3 skills; 2 gain in the simulator, 1 by more than 0.0005 (best -0.00200)"
    assert "bias +0.00100" in model and "rank correlation 1.00" in model
    assert "1 predicted to gain more than 0.0005 (1 of them gain)" in model
    assert "the simulator's best skill ranked 1 of 3" in model and "best predicted gain -0.00100" in model
    assert "on the 0 skills that leave the cost within 5e-05 of the start, n/a" in model
    still = [row(0.020, 0.020, 0.0204), row(0.020, 0.018, 0.019)]
    _, model = script.summarise(still, ["m"])
    assert model.endswith("on the 1 skills that leave the cost within 5e-05 of the start, +0.00040")
    # A model that ranks the skills backwards ranks the simulator's best last.
    backwards = [row(0.020, s, p) for s, p in zip(sim, [0.0230, 0.0195, 0.0180], strict=True)]
    _, model = script.summarise(backwards, ["m"])
    assert f"rank correlation {spearmanr([0.0230, 0.0195, 0.0180], sim).statistic:.2f}" in model
    assert "ranked 3 of 3" in model


def test_each_recorded_skill_is_scored_as_simulated_and_as_predicted_from_its_start(
    script: ModuleType, tmp_path: Path
) -> None:
    out = tmp_path / "d.mcap"
    config = {"reshape_sampler": {"skills_per_clay": 1}}
    dexwm_py.collect("ability", "reshaping", 2, out, seed=5, steps=3, config=config)
    target = dexwm_py.letter_target("A")
    model = dexwm_py.WorldModel.load(MODEL)
    rows = script.skill_costs(str(out), target, [model])
    ds = dexwm_py.Dataset(out)
    assert len(rows) == len(ds) == 2
    for r, info in zip(rows, ds.episodes, strict=True):
        ep = ds.episode(r["episode"])
        obj = np.asarray(ep["object"])
        assert r["skill"] == info["params"]["episode"]["skill"]
        assert abs(r["start"] - dexwm_py.cd_emd(obj[0], target)) < 1e-9
        assert abs(r["simulated"] - dexwm_py.cd_emd(obj[-1], target)) < 1e-9
        # The prediction steps the model once per recorded step (frames - 1), step by step here.
        x = obj[0]
        for t in range(len(obj) - 1):
            x = model.step(x, ep["hand"][t], ep["particle_action"][t])
        assert abs(r["predicted"][0] - dexwm_py.cd_emd(x, target)) < 1e-6
    # A gate of 1 µm holds every particle: the prediction is the start.
    gated = script.skill_costs(str(out), target, [model], gate=1e-6)
    assert all(abs(g["predicted"][0] - g["start"]) < 1e-9 for g in gated)
    # One skill per clay: every episode starts from the block (settled afresh: alike to 1e-5).
    assert abs(rows[0]["start"] - rows[1]["start"]) < 1e-5
