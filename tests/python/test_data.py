"""dexwm_py's dataset and PLY API, and interoperability with the official
`mcap` reader and its protobuf decoder."""

from __future__ import annotations

from pathlib import Path

import dexwm_py
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

KEYS = ("hand", "object", "q", "u", "particle_action")


def test_episodes_round_trip_bit_exactly(dataset: tuple[Path, list[dict[str, np.ndarray]]]) -> None:
    path, episodes = dataset
    ds = dexwm_py.Dataset(path)
    assert len(ds) == 3 and ds.recovery is None
    headers = ds.episodes
    assert [h["hand"] for h in headers] == ["leap", "ability", "leap"]
    assert headers[1]["task"] == "reshaping" and headers[1]["steps"] == 5
    assert headers[2]["params"] == {"episode": 2, "box": [0.1, 0.1, 0.1]}
    assert [ds.header(e) for e in range(3)] == headers
    assert ds.attachments == {"hands/leap/hand.urdf": b"<robot name='leap'/>"}
    for e, expected in enumerate(episodes):
        got = ds.episode(e)
        for k in KEYS:
            assert got[k].dtype == np.float32
            np.testing.assert_array_equal(got[k], expected[k])
    part = ds.steps(2, 1, 4)
    np.testing.assert_array_equal(part["object"], episodes[2]["object"][1:4])
    assert part["q"].shape == (3, 16)


def test_official_mcap_reader_decodes_every_message(dataset: tuple[Path, list[dict[str, np.ndarray]]]) -> None:
    path, episodes = dataset
    counts: dict[str, int] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.name for s in summary.schemas.values()}
        assert schemas == {
            "foxglove.PointCloud",
            "foxglove.PoseInFrame",
            "dexwm.JointState",
            "dexwm.JointAction",
            "dexwm.ParticleAction",
        }
        headers = [m for m in reader.iter_metadata() if m.name == "dexwm.episode"]
        assert [int(m.metadata["steps"]) for m in headers] == [4, 5, 6]
        starts = [int(m.metadata["start_time_ns"]) for m in headers]
        step_ns = [int(m.metadata["step_time_ns"]) for m in headers]
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            e = max(i for i, s in enumerate(starts) if s <= message.log_time)
            t = (message.log_time - starts[e]) // step_ns[e]
            assert t == message.sequence
            if schema.name == "foxglove.PointCloud":
                assert decoded.frame_id == "world" and decoded.point_stride == 12
                assert [(f.name, f.offset, f.type) for f in decoded.fields] == [("x", 0, 7), ("y", 4, 7), ("z", 8, 7)]
                assert decoded.pose.orientation.w == 1.0
                points = np.frombuffer(decoded.data, "<f4").reshape(-1, 3)
                key = "hand" if channel.topic == "/hand/particles" else "object"
                np.testing.assert_array_equal(points, episodes[e][key][t])
            else:
                assert (decoded.episode, decoded.step) == (e, t)
                values = {
                    "dexwm.JointState": "position",
                    "dexwm.JointAction": "delta",
                    "dexwm.ParticleAction": "displacement",
                }
                key = {"dexwm.JointState": "q", "dexwm.JointAction": "u", "dexwm.ParticleAction": "particle_action"}
                got = np.asarray(getattr(decoded, values[schema.name]), dtype=np.float32)
                np.testing.assert_array_equal(got, episodes[e][key[schema.name]][t].ravel())
        attachments = [a.name for a in reader.iter_attachments()]
        assert attachments == ["hands/leap/hand.urdf"]
    assert counts == {
        t: 15
        for t in [
            "/hand/particles",
            "/object/particles",
            "/hand/joint_state",
            "/hand/joint_action",
            "/hand/particle_action",
        ]
    }


def test_truncated_dataset_keeps_completed_episodes(
    dataset: tuple[Path, list[dict[str, np.ndarray]]], tmp_path: Path
) -> None:
    path, episodes = dataset
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    # Drop the summary and the last episode's header record and part of its data.
    cut.write_bytes(data[: int(len(data) * 0.8)])
    ds = dexwm_py.Dataset(cut)
    assert ds.recovery is not None and "did not finish" in ds.recovery
    assert 1 <= len(ds) < 3
    np.testing.assert_array_equal(ds.episode(0)["hand"], episodes[0]["hand"])


def test_writer_checks_shapes_dtypes_and_values(tmp_path: Path) -> None:
    w = dexwm_py.DatasetWriter(tmp_path / "w.mcap")
    w.begin_episode(
        hand="leap",
        task="pushing",
        domain="sim",
        joint_names=["a", "b"],
        n_hand=2,
        n_object=3,
        object_correspondence=True,
        step_dt=0.05,
    )
    good = [np.zeros((2, 3)), np.zeros((3, 3)), np.zeros(2), np.zeros(2), np.zeros((2, 3))]
    with pytest.raises(ValueError, match=r"hand: expected shape \(N, 3\), got \[2, 4\]"):
        w.write_step(np.zeros((2, 4)), *good[1:])
    with pytest.raises(TypeError, match="float32 or float64"):
        w.write_step(np.zeros((2, 3), dtype=np.int64), *good[1:])
    with pytest.raises(dexwm_py.DataError, match="object particles: expected 9 values, found 12"):
        w.write_step(good[0], np.zeros((4, 3)), *good[2:])
    bad_q = np.array([0.0, np.nan])
    with pytest.raises(dexwm_py.DataError, match=r"q\[1\] is not finite"):
        w.write_step(*good[:2], bad_q, *good[3:])
    with pytest.raises(ValueError, match="unknown Task"):
        w.begin_episode(
            hand="x",
            task="pouring",
            domain="sim",
            joint_names=[],
            n_hand=0,
            n_object=0,
            object_correspondence=True,
            step_dt=0.1,
        )
    w.write_step(*good)  # f64 accepted
    w.end_episode()
    assert w.finish() == 1
    with pytest.raises(dexwm_py.DataError, match="finished"):
        w.finish()
    assert issubclass(dexwm_py.DataError, dexwm_py.DexwmError)


def test_reader_errors_map_to_python_exceptions(
    tmp_path: Path, dataset: tuple[Path, list[dict[str, np.ndarray]]]
) -> None:
    with pytest.raises(FileNotFoundError, match="missing.mcap"):
        dexwm_py.Dataset(tmp_path / "missing.mcap")
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(dexwm_py.DataError, match="junk.mcap: not a readable dexwm dataset: not an MCAP file"):
        dexwm_py.Dataset(junk)
    ds = dexwm_py.Dataset(dataset[0])
    with pytest.raises(IndexError, match="no episode 7"):
        ds.episode(7)
    with pytest.raises(IndexError, match=r"no episode 3 \(the file holds 3\)"):
        ds.header(3)
    with pytest.raises(IndexError, match="no step"):
        ds.steps(0, 2, 99)


def test_ply_round_trip_and_errors(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    pts = rng.standard_normal((300, 3)).astype(np.float32)
    ids = np.arange(300, dtype=np.float32)
    for ascii in (False, True):
        path = tmp_path / f"c{ascii}.ply"
        dexwm_py.write_ply(path, pts, {"id": ids}, ascii=ascii)
        back, props = dexwm_py.read_ply(path)
        np.testing.assert_array_equal(back, pts)
        np.testing.assert_array_equal(props["id"], ids)
    with pytest.raises(ValueError, match=r"properties\[\"id\"\]: expected shape \(300\)"):
        dexwm_py.write_ply(tmp_path / "x.ply", pts, {"id": ids[:5]})
    bad = pts.copy()
    bad[7, 1] = np.inf
    with pytest.raises(dexwm_py.DataError, match="vertex 7"):
        dexwm_py.write_ply(tmp_path / "x.ply", bad)
    short = tmp_path / "short.ply"
    short.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n"
    )
    with pytest.raises(dexwm_py.DataError, match="short.ply: PLY vertex 1"):
        dexwm_py.read_ply(short)


def test_read_only_inputs_are_accepted(tmp_path: Path) -> None:
    pts = np.zeros((4, 3), dtype=np.float32)
    pts.setflags(write=False)
    dexwm_py.write_ply(tmp_path / "ro.ply", pts)
    assert dexwm_py.read_ply(tmp_path / "ro.ply")[0].shape == (4, 3)


def test_object_poses_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "pose.mcap"
    poses = np.array([[0.1 * t, 0, 0.05, 0, 0, np.sin(t / 10), np.cos(t / 10)] for t in range(3)], dtype=np.float32)
    with dexwm_py.DatasetWriter(path) as w:
        w.begin_episode(
            hand="leap",
            task="pushing",
            domain="sim",
            joint_names=["a"],
            n_hand=1,
            n_object=1,
            object_correspondence=True,
            step_dt=0.1,
        )
        for t in range(3):
            w.write_step(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1), np.zeros(1), np.zeros((1, 3)), poses[t])
        w.end_episode()
        w.begin_episode(
            hand="leap",
            task="pushing",
            domain="sim",
            joint_names=["a"],
            n_hand=1,
            n_object=1,
            object_correspondence=True,
            step_dt=0.1,
        )
        w.write_step(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1), np.zeros(1), np.zeros((1, 3)))
        with pytest.raises(dexwm_py.DataError, match="at every step or at none"):
            w.write_step(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1), np.zeros(1), np.zeros((1, 3)), poses[0])
        w.end_episode()
    ds = dexwm_py.Dataset(path)
    np.testing.assert_array_equal(ds.episode(0)["object_pose"], poses)
    assert "object_pose" not in ds.episode(1)
    with pytest.raises(ValueError, match=r"object_pose: expected shape \(7\)"):
        dexwm_py.DatasetWriter(tmp_path / "x.mcap").write_step(
            np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1), np.zeros(1), np.zeros((1, 3)), np.zeros(6)
        )


def test_a_ply_header_claiming_more_vertices_than_the_file_holds_raises(tmp_path: Path) -> None:
    # It once took the interpreter down with a failed allocation of 4 * 10^17 bytes.
    path = tmp_path / "huge.ply"
    claim = "element vertex 99999999999999999\nproperty float x\nproperty float y\nproperty float z"
    path.write_text(f"ply\nformat ascii 1.0\n{claim}\nend_header\n0 0 0\n")
    with pytest.raises(dexwm_py.DataError, match="fewer elements than the header says"):
        dexwm_py.read_ply(path)
