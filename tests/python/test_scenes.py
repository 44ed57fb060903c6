"""Scenes, the planner and pickling from Python: the simulators stepped by hand,
one planning update at a time, and the objects a Ray or multiprocessing user
would send to a worker."""

from __future__ import annotations

import _thread
import pickle
import signal
import threading
from pathlib import Path
from typing import Any

import dexwm_py
import numpy as np
import pytest

# A small, fast clay block (as the training test's data).
SMALL_CLAY = {"block_size": [0.04, 0.04, 0.03], "substeps_per_step": 30, "n_object": 100, "n_hand": 50}


def lowered(hand: dexwm_py.Hand, q: np.ndarray, lowest: float) -> np.ndarray:
    """`q` with the mount moved down so that the hand's lowest particle is at `lowest`."""
    ps = hand.sample_particles(50)
    q = q.copy()
    q[hand.joint_names.index("mount_z")] -= hand.particles(ps, q)[:, 2].min() - lowest
    return q


def test_a_hand_sweeping_into_the_box_pushes_it_and_one_passing_above_does_not() -> None:
    hand = dexwm_py.Hand("ability")
    ix = hand.joint_names.index("mount_x")
    results = {}
    for name, lowest in [("into", 0.03), ("above", 0.13)]:
        q = lowered(hand, hand.rest_q(), lowest)
        scene = dexwm_py.PushingScene(hand, q=q, box_xy=(0.3, 0.0))
        start = scene.box_pose.copy()
        for _ in range(12):
            q[ix] += 0.02
            used = scene.step(q)
            np.testing.assert_allclose(used, scene.q)
        results[name] = scene.box_pose - start
        assert scene.frames > 0
        # The object particles move with the box pose.
        pts = scene.object_particles()
        assert pts.shape == (100, 3) and pts.dtype == np.float32
        np.testing.assert_allclose(pts.mean(axis=0)[:2], scene.box_pose[:2], atol=1e-3)
    assert results["into"][0] > 0.02, results
    assert abs(results["above"][0]) < 1e-3, results


def test_pushing_scene_refuses_bad_inputs() -> None:
    scene = dexwm_py.PushingScene("ability")
    with pytest.raises(ValueError, match=r"q has 3 values, expected 10"):
        scene.step([0.0, 0.0, 0.0])
    q = scene.q
    q[4] = np.nan
    with pytest.raises(dexwm_py.KinematicsError, match="index_q1"):
        scene.step(q)
    with pytest.raises(ValueError, match="finite"):
        dexwm_py.PushingScene("ability", box_xy=(np.nan, 0.0))
    with pytest.raises(ValueError, match="unknown field"):
        dexwm_py.PushingScene("ability", config={"box_colour": 1})
    with pytest.raises(dexwm_py.KinematicsError, match="unknown hand"):
        dexwm_py.PushingScene("gripper")


def test_reshaping_scene_steps_clamps_and_branches() -> None:
    hand = dexwm_py.Hand("ability")
    scene = dexwm_py.ReshapingScene(hand, config=SMALL_CLAY)
    assert scene.object_particles().shape == (100, 3)
    assert scene.hand_particles().shape == (50, 3)
    assert len(scene.clay_particles()) >= 100
    scene.settle(1)
    # Out-of-limit joints are clamped into the limits.
    q = scene.q
    assert scene.q[4] == hand.lower[4]
    q[4] = -100.0
    used = scene.step(q)
    assert used[4] == hand.lower[4]
    # A palm press placed over the block; a branch taken before it stays as it was.
    before = scene.copy()
    start = scene.object_particles()
    press = {
        "skill": "palm_press",
        "yaw0": 0.0,
        "yaw": 0.0,
        "close": 0.5,
        "depth": 0.015,
        "offset": [0.0, 0.0],
        "clearance": 0.002,
    }
    assert scene.execute_skill(press) is not None
    after = scene.object_particles()
    # Pressed: lower on average and wider.
    assert after[:, 2].mean() < start[:, 2].mean() - 0.002, (after[:, 2].mean(), start[:, 2].mean())
    assert np.ptp(after[:, 0]) > np.ptp(start[:, 0]) + 0.002
    np.testing.assert_array_equal(before.object_particles(), start)
    assert before.substeps < scene.substeps
    iz = hand.joint_names.index("mount_z")
    # A jump the MPM grid cannot follow is refused, and the scene is unchanged.
    far = scene.q
    far[iz] += 1.0
    with pytest.raises(dexwm_py.SimulationError, match="per substep"):
        scene.step(far)
    np.testing.assert_array_equal(scene.object_particles(), after)


def test_one_planning_update_from_python_matches_the_cost_functions_and_carries_over() -> None:
    scene = dexwm_py.ReshapingScene("ability")
    scene.settle(1)
    target = dexwm_py.letter_target("X")
    planner = dexwm_py.Planner(samples=8, iterations=2, seed=3)
    update = planner.plan(scene, target)
    obj = scene.object_particles()
    current = dexwm_py.chamfer(obj, target) + dexwm_py.emd(obj, target)[0]
    assert update["current_cost"] == pytest.approx(current, rel=1e-5)
    assert len(update["iterations"]) == 2 and update["iterations"][0]["feasible"] > 0
    # The plan is the best candidate of all iterations, not of the first only.
    assert update["cost"] == pytest.approx(min(it["best"] for it in update["iterations"]), rel=1e-12)
    assert planner.updates == 1
    # The same seed gives the same plan; the second update starts warm (a new random stream).
    again = dexwm_py.Planner(samples=8, iterations=2, seed=3).plan(scene, target)
    assert again["choices"] == update["choices"]
    second = planner.plan(scene, target)
    assert second["choices"] != update["choices"] or second["cost"] <= update["cost"]
    planner.reset()
    assert planner.updates == 0 and planner.plan(scene, target)["choices"] == update["choices"]
    # Carrying out the planned skill changes the clay.
    lift = scene.execute_skill(update["placements"][0])
    assert lift is not None and lift >= 0.0
    assert np.abs(scene.object_particles() - obj).max() > 1e-3
    # Settings come back as a dict that configures an equal planner.
    assert dexwm_py.Planner(config=planner.config).config == planner.config
    # Successive halving over two skills: half the candidates' second skills, the best plan
    # among those that went on (every member predicting every candidate: screen 1).
    config = {"horizon": 2, "execute": 1, "keep": 0.5, "screen": 1.0}
    halved = dexwm_py.Planner(samples=8, iterations=1, seed=3, config=config)
    plan = halved.plan(scene, target)
    assert halved.config["keep"] == 0.5 and plan["iterations"][0]["feasible"] == 4
    # The quick preset screens: the members after the first predict the first one's best half.
    screened = dexwm_py.Planner(samples=8, iterations=1, seed=3)
    assert screened.config["screen"] == 0.5 and screened.plan(scene, target)["iterations"][0]["feasible"] == 4
    assert halved.predicted_skills == 8 + 4 and planner.predicted_skills == 8 * 2
    assert len(plan["placements"]) == 2 and np.isfinite(plan["cost"])


def test_an_ensemble_plans_with_the_mean_of_its_members_costs() -> None:
    scene = dexwm_py.ReshapingScene("ability")
    scene.settle(1)
    target = dexwm_py.letter_target("T")
    model = dexwm_py.WorldModel.load(Path(__file__).resolve().parents[2] / "models/reshaping.safetensors")
    one = dexwm_py.Planner(model=model, samples=8, iterations=2, seed=3).plan(scene, target)
    # (Every member predicting every candidate: screening would leave the twin fewer to refit on.)
    twins = dexwm_py.Planner(model=[model, model], samples=8, iterations=2, seed=3, config={"screen": 1.0})
    twice = twins.plan(scene, target)
    assert twice["choices"] == one["choices"] and twice["cost"] == one["cost"]
    assert twice["member_costs"] == [one["cost"]] * 2 and one["member_costs"] == [one["cost"]]
    # The embedded default is an ensemble of four (dexwm_plan::DEFAULT_RESHAPING_ENSEMBLE):
    # a candidate scores the mean of its members' costs.
    default = dexwm_py.Planner(samples=8, iterations=2, seed=3).plan(scene, target)
    members = default["member_costs"]
    assert len(members) == 4 and len(set(members)) == 4
    assert default["cost"] == pytest.approx(sum(members) / 4, rel=1e-12)
    assert default["executed_costs"] == members
    with pytest.raises(ValueError, match="at least one model"):
        dexwm_py.Planner(model=[])
    # A run's summary names models given in memory as such, not as the embedded default.
    run = dexwm_py.plan_reshaping(target, model=[model, model], max_skills=0)
    assert run["model"] == "<WorldModel> + <WorldModel>" and run["members"] == 2


def test_a_motion_gate_holds_the_clay_far_from_the_hand_in_the_planners_predictions() -> None:
    scene = dexwm_py.ReshapingScene("ability")
    scene.settle(1)
    target = dexwm_py.letter_target("T")
    model = dexwm_py.WorldModel.load(Path(__file__).resolve().parents[2] / "models/reshaping.safetensors")

    def plan(config: dict[str, float]) -> dict[str, Any]:
        return dexwm_py.Planner(model=model, samples=8, iterations=1, seed=3, config=config).plan(scene, target)

    plain = plan({})
    # A gate wider than the scene holds nothing: the same plan, to the bit.
    wide = plan({"motion_gate": 10.0})
    assert wide["choices"] == plain["choices"] and wide["cost"] == plain["cost"]
    # A gate of a micrometre holds every particle: every candidate predicts the clay as it is.
    obj = scene.object_particles()
    still = plan({"motion_gate": 1e-6})
    assert still["cost"] == pytest.approx(dexwm_py.chamfer(obj, target) + dexwm_py.emd(obj, target)[0], abs=1e-6)
    assert plain["cost"] != still["cost"]


def test_a_skill_placed_from_python_gives_the_planners_particle_actions() -> None:
    scene = dexwm_py.ReshapingScene("ability")
    hand = dexwm_py.Hand.builtin(scene.hand)
    pinch = {
        "skill": "fingers_pinch",
        "yaw0": 0.3,
        "yaw": 0.2,
        "close": 0.6,
        "depth": 0.0,
        "offset": [0.004, 0.0],
        "clearance": 0.002,
    }
    q0, targets = scene.place_skill(pinch, 8)
    assert q0.shape == (hand.dof,) and targets.shape == (8, hand.dof)
    # Next to a higher object the same skill starts higher.
    raised = scene.object_particles() + np.float32([0.0, 0.0, 0.01])
    q_high, _ = scene.place_skill(pinch, 8, raised)
    iz = hand.joint_names.index("mount_z")
    assert q_high[iz] > q0[iz] + 0.005
    # The particle set is the scene's: FK of it is where the scene puts its hand particles.
    branch = scene.copy()
    branch.place_hand(q0)
    np.testing.assert_allclose(hand.particles(scene.hand_particle_set, q0), branch.hand_particles(), atol=1e-6)
    assert len(scene.hand_particle_set) == branch.hand_particles().shape[0]
    with pytest.raises(ValueError, match="placement"):
        scene.place_skill({"skill": "wave"})
    with pytest.raises(ValueError, match="object"):
        scene.place_skill(pinch, 8, np.zeros((5, 2), np.float32))


def test_planner_refuses_bad_settings_and_targets() -> None:
    with pytest.raises(ValueError, match="unknown field"):
        dexwm_py.Planner(config={"sample": 3})
    with pytest.raises(ValueError, match="preset"):
        dexwm_py.Planner(preset="slow")
    with pytest.raises(ValueError, match=r"keep must be in \(0, 1\]"):
        dexwm_py.Planner(config={"keep": 0.0})
    with pytest.raises(ValueError, match="motion_gate must be a positive distance"):
        dexwm_py.Planner(config={"motion_gate": -0.03})
    with pytest.raises(ValueError, match="dynamics"):
        dexwm_py.Planner(dynamics="oracle")
    with pytest.raises(FileNotFoundError):
        dexwm_py.Planner(model="/no/such/model.safetensors")
    planner = dexwm_py.Planner(samples=2, iterations=1)
    scene = dexwm_py.ReshapingScene("ability")
    with pytest.raises(ValueError, match=r"target: expected shape \(300, 3\)"):
        planner.plan(scene, np.zeros((10, 3), np.float32))
    with pytest.raises(ValueError, match="placement"):
        scene.execute_skill({"skill": "wave"})


def test_hands_models_and_particle_sets_pickle(tmp_path: Path) -> None:
    hand = dexwm_py.Hand("leap")
    ps = hand.sample_particles(64)
    q = hand.rest_q()
    again = pickle.loads(pickle.dumps(hand))
    ps2 = pickle.loads(pickle.dumps(ps))
    np.testing.assert_array_equal(again.particles(ps2, q), hand.particles(ps, q))
    # A URDF hand pickles as its absolute paths.
    urdf = tmp_path / "two.urdf"
    urdf.write_text(
        """<robot name="two"><link name="base"><visual><geometry><box size="0.02 0.02 0.02"/></geometry></visual></link>
        <link name="tip"><visual><geometry><sphere radius="0.01"/></geometry></visual></link>
        <joint name="j" type="revolute"><parent link="base"/><child link="tip"/><origin xyz="0 0 0.05"/>
        <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""
    )
    u = dexwm_py.Hand(urdf=urdf)
    u2 = pickle.loads(pickle.dumps(u))
    np.testing.assert_array_equal(u2.link_poses(u.rest_q()), u.link_poses(u.rest_q()))
    # Models pickle as their safetensors bytes.
    model = dexwm_py.WorldModel(Path(__file__).resolve().parents[2] / "models" / "reshaping.safetensors")
    m2 = pickle.loads(pickle.dumps(model))
    rng = np.random.default_rng(0)
    obj, hp = rng.normal(0, 0.02, (60, 3)).astype(np.float32), rng.normal(0, 0.02, (30, 3)).astype(np.float32)
    act = rng.normal(0, 0.002, (30, 3)).astype(np.float32)
    np.testing.assert_array_equal(m2.step(obj, hp, act), model.step(obj, hp, act))
    with pytest.raises(ValueError, match="either"):
        dexwm_py.Hand()
    with pytest.raises(ValueError, match="either"):
        dexwm_py.WorldModel()
    with pytest.raises(dexwm_py.ModelError, match="safetensors"):
        dexwm_py.WorldModel(data=b"not a model")
    with pytest.raises(ValueError, match="match links"):
        dexwm_py.ParticleSet([0, 1], [[0.0, 0.0, 0.0]])


def test_ctrl_c_stops_a_long_collection_and_keeps_the_finished_episodes(tmp_path: Path) -> None:
    out = tmp_path / "long.mcap"
    config = {"reshaping": SMALL_CLAY, "reshape_sampler": {"steps": 4}}
    # A process started in the background ignores SIGINT, and then interrupt_main does
    # nothing: install Python's handler for the test.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(3.0, _thread.interrupt_main)
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            dexwm_py.collect("ability", "reshaping", 400, out, config=config)
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    ds = dexwm_py.Dataset(out)
    assert 0 < len(ds) < 400
    assert ds.recovery is None
    assert ds.episode(len(ds) - 1)["object"].shape[1:] == (100, 3)


def test_skill_targets_follow_the_primitive() -> None:
    hand = dexwm_py.Hand("ability")
    q0 = hand.rest_q()
    names = hand.joint_names
    press = hand.skill_targets(q0, "palm_press", depth=0.02, yaw=0.3, steps=4)
    assert press.shape == (4, hand.dof)
    iz, iyaw = names.index("mount_z"), names.index("mount_yaw")
    np.testing.assert_allclose(press[:, iz], q0[iz] - 0.02 * np.arange(1, 5) / 4)
    np.testing.assert_allclose(press[-1, iyaw], q0[iyaw] + 0.3)
    pinch = hand.skill_targets(q0, "fingers_pinch", close=1.0)
    moved = {names[i] for i in np.flatnonzero(np.abs(pinch[-1] - q0) > 1e-9)}
    assert "index_q1" in moved and any(n.startswith("thumb") for n in moved), moved
    assert not moved & {"ring_q1", "pinky_q1", "mount_z"}, moved
    assert np.all(pinch >= hand.lower) and np.all(pinch <= hand.upper)
    stroke = hand.skill_targets(q0, "finger_stroke", depth=0.01, travel=0.03, steps=8)
    ix, iy = names.index("mount_x"), names.index("mount_y")
    np.testing.assert_allclose(stroke[1:, iz], q0[iz] - 0.01)  # down over the first quarter
    walked = np.hypot(stroke[-1, ix] - q0[ix], stroke[-1, iy] - q0[iy])
    np.testing.assert_allclose(walked, 0.03, atol=1e-12)
    m = hand.mount_dof
    np.testing.assert_array_equal(stroke[:, m:], np.broadcast_to(q0[m:], stroke[:, m:].shape))  # fingers hold
    with pytest.raises(ValueError, match="skill: unknown"):
        hand.skill_targets(q0, "wave")
    with pytest.raises(dexwm_py.KinematicsError, match="finite"):
        hand.skill_targets(q0, "palm_press", depth=float("nan"))


def test_a_pushing_planner_moves_the_box_toward_a_target_pose() -> None:
    scene = dexwm_py.PushingScene("ability")
    target = scene.target_at(0.3, (0.06, -0.02))
    assert target.shape == (100, 3)
    (xy, yaw) = scene.fitted_box_pose()
    assert abs(xy[0]) < 1e-4 and abs(yaw) < 1e-4
    start = dexwm_py.chamfer(scene.object_particles(), target) + dexwm_py.emd(scene.object_particles(), target)[0]
    planner = dexwm_py.Planner(task="pushing", dynamics="simulator", samples=16, iterations=3, seed=1)
    assert planner.task == "pushing"
    # Pushing's quick preset plans pairs of pushes and carries out both.
    assert (planner.config["horizon"], planner.config["execute"]) == (2, 2)
    update = planner.plan(scene, target)
    assert update["current_cost"] == pytest.approx(start, rel=1e-5)
    assert update["cost"] < update["current_cost"]
    scene.execute_push(update["placements"][0])
    end = dexwm_py.chamfer(scene.object_particles(), target) + dexwm_py.emd(scene.object_particles(), target)[0]
    assert end < 0.8 * start, (start, end)
    # The embedded pushing model plans too; the wrong scene type is refused.
    assert dexwm_py.Planner(task="pushing", samples=4, iterations=1).plan(scene, target)["cost"] > 0
    with pytest.raises(TypeError, match="PushingScene"):
        planner.plan(dexwm_py.ReshapingScene("ability"), target)
    with pytest.raises(ValueError, match="placement"):
        scene.execute_push({"direction": 0.0})
    with pytest.raises(ValueError, match="unknown task|pushing"):
        dexwm_py.Planner(task="stacking")
