"""scripts/widen_model.py: a widened DPI-Net computes what the narrow one does, and trains."""

from __future__ import annotations

from types import ModuleType

import numpy as np
import pytest
import torch
from dexwm_py import model as dm


def scene(rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """A block of clay, a hand just above it and one step of hand motion."""
    obj = rng.random((120, 3)) * [0.05, 0.05, 0.04] - [0.025, 0.025, 0.0]
    hand = rng.random((60, 3)) * [0.08, 0.06, 0.02] + [-0.04, -0.03, 0.042]
    act = rng.standard_normal((60, 3)) * 0.001 - [0, 0, 0.002]
    return tuple(torch.from_numpy(x.astype(np.float32)) for x in (obj, hand, act))  # type: ignore[return-value]


@pytest.mark.parametrize("residual", [False, True])
def test_a_widened_model_predicts_the_same_and_its_new_units_train(script: ModuleType, residual: bool) -> None:
    torch.manual_seed(3)
    narrow = dm.DPINet(dm.DpiConfig(hidden=16, length_scale=100.0, residual=residual))
    wide = script.widen(narrow, 40, seed=1)
    assert wide.config.hidden == 40 and wide.config.radius_inner == narrow.config.radius_inner
    obj, hand, act = scene(np.random.default_rng(0))
    with torch.no_grad():
        before = narrow(obj, hand, act)
        after = wide(obj, hand, act)
    assert (before - obj).abs().max() > 1e-6, "the scene moves the clay"
    torch.testing.assert_close(after, before, atol=1e-6, rtol=1e-5)
    # The new units' outgoing weights start at zero and get gradients.
    loss = wide(obj, hand, act).square().sum()
    loss.backward()
    grad = wide.predictor.layers[0].weight.grad
    assert grad is not None and grad[:, 16:].abs().max() > 0


def test_narrowing_is_refused(script: ModuleType) -> None:
    with pytest.raises(ValueError, match="cannot narrow"):
        script.widen(dm.DPINet(dm.DpiConfig(hidden=32)), 16, seed=0)
