"""MCAP recordings (``lrmpc demo --mcap``, ``lrmpc benchmark --mcap-episodes``) read back with the
``mcap`` library: topics, message counts, time base and decoded poses against the episode."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mcap_ros2")
from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

from lrmpc.cli.main import main  # noqa: E402
from lrmpc.eval.recording import TOPICS, message_definition, recording_path  # noqa: E402
from lrmpc.sim.scenario import builtin_scenario  # noqa: E402

STATE_TOPICS = {"/clock", "/tf", "/robot/pose", "/robot/velocity", "/robot/markers", "/humans", "/obstacles"}


@pytest.fixture(scope="module")
def short_file(tmp_path_factory):
    """The paper's obstacle-aware scenario cut to 4 s (16 decisions), so the global guide is active."""
    path = tmp_path_factory.mktemp("sc") / "short.json"
    path.write_text(json.dumps(builtin_scenario("obstacle-aware").replace(name="short", time_limit=4.0).to_dict()))
    return path


def read_mcap(path):
    """``{topic: [(log_time_ns, decoded message), ...]}``, the schema names and the metadata."""
    messages, types = {}, {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            messages.setdefault(channel.topic, []).append((message.log_time, decoded))
            types[channel.topic] = schema.name
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    return messages, types, metadata


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory, short_file):
    out = tmp_path_factory.mktemp("demo")
    args = [
        "demo",
        "--method",
        "lr-mpc",
        "--scenario",
        str(short_file),
        "--out",
        str(out),
        "--mcap",
        "--max-frames",
        "5",
    ]
    assert main(args) == 0
    return out, json.loads((out / "metrics.json").read_text())


def test_demo_mcap_has_every_topic_with_one_message_per_instant_or_decision(demo_run):
    out, metrics = demo_run
    messages, types, metadata = read_mcap(out / "episode.mcap")
    assert set(messages) == set(TOPICS)  # lr-mpc explains everything
    assert types == TOPICS
    n_decisions = round(metrics["time_s"] / 0.25)
    assert n_decisions == 16 or metrics["outcome"] != "timeout"
    for topic, items in messages.items():
        assert len(items) == (n_decisions + 1 if topic in STATE_TOPICS else n_decisions), topic
    # /clock is the time base: k * dt, and every message is logged at its own header stamp
    clock = [(t, m.clock.sec * 10**9 + m.clock.nanosec) for t, m in messages["/clock"]]
    assert [c for _, c in clock] == [k * 250_000_000 for k in range(n_decisions + 1)]
    assert all(t == c for t, c in clock)
    for t, pose in messages["/robot/pose"]:
        assert pose.header.stamp.sec * 10**9 + pose.header.stamp.nanosec == t and pose.header.frame_id == "map"
    assert metadata["lrmpc_episode"]["outcome"] == metrics["outcome"]
    assert metadata["lrmpc_episode"]["method"] == "lr-mpc"


def test_decoded_poses_are_the_episode(demo_run):
    out, metrics = demo_run
    messages, _, _ = read_mcap(out / "episode.mcap")
    xy = np.array([[m.pose.position.x, m.pose.position.y] for _, m in messages["/robot/pose"]])
    np.testing.assert_allclose(xy[0], builtin_scenario("obstacle-aware").robot.start)
    # the path length the demo computed from its trace, recomputed from the decoded poses
    assert np.linalg.norm(np.diff(xy, axis=0), axis=1).sum() == pytest.approx(metrics["path_length_m"], rel=1e-9)
    tf = np.array(
        [[m.transforms[0].transform.translation.x, m.transforms[0].transform.translation.y] for _, m in messages["/tf"]]
    )
    np.testing.assert_array_equal(tf, xy)
    # velocity = displacement / dt (single integrator, speed within v_max)
    v = np.array([[m.twist.linear.x, m.twist.linear.y] for _, m in messages["/robot/velocity"]])
    np.testing.assert_allclose(v[1:] * 0.25, np.diff(xy, axis=0), atol=1e-9)


def test_candidates_carry_risk_colours_and_filter_verdicts(demo_run):
    out, _ = demo_run
    messages, _, _ = read_mcap(out / "episode.mcap")
    statuses = [json.loads(m.data) for _, m in messages["/planner/status"]]
    for (_, array), status in zip(messages["/planner/candidates"], statuses):
        by_ns = {m.ns: m for m in array.markers}
        assert set(by_ns) == {"candidates", "rejected/epistemic", "rejected/aleatoric", "chosen"}
        cand = {(round(p.x, 9), round(p.y, 9)) for p in by_ns["candidates"].points}
        assert len(by_ns["candidates"].colors) == len(by_ns["candidates"].points) == status["n_candidates"]
        for ns in ("rejected/epistemic", "rejected/aleatoric"):
            assert {(round(p.x, 9), round(p.y, 9)) for p in by_ns[ns].points} <= cand
        chosen = by_ns["chosen"].pose.position
        assert (round(chosen.x, 9), round(chosen.y, 9)) in cand
    horizon = {len(m.poses) for _, m in messages["/planner/predicted_trajectory"]}
    assert min(horizon) >= 2
    assert all(len(m.poses) >= 2 for _, m in messages["/planner/global_path"])


def test_message_definitions_list_each_dependency_once():
    text = message_definition("visualization_msgs/msg/MarkerArray")
    names = [line[5:] for line in text.splitlines() if line.startswith("MSG: ")]
    assert len(names) == len(set(names))
    assert {"visualization_msgs/Marker", "std_msgs/Header", "geometry_msgs/Pose", "builtin_interfaces/Time"} <= set(
        names
    )


def test_benchmark_mcap_episodes_records_the_first_k_of_each_cell(tmp_path, short_file, capsys):
    out = tmp_path / "bench"
    args = ["benchmark", "--methods", "orca", "--scenarios", str(short_file), "--episodes", "3", "--workers", "1"]
    assert main([*args, "--out", str(out), "--mcap-episodes", "2"]) == 0
    files = sorted(p.relative_to(out) for p in (out / "recordings").rglob("*.mcap"))
    assert files == [recording_path("", "orca", "short", k) for k in (0, 1)]
    records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    for k in (0, 1):
        messages, _, metadata = read_mcap(recording_path(out, "orca", "short", k))
        record = next(r for r in records if r["episode"] == k)
        assert metadata["lrmpc_episode"]["outcome"] == record["outcome"]
        assert {"/planner/candidates", "/planner/global_path"}.isdisjoint(messages)  # orca explains none of these
    assert "recorded 2 episode(s)" in capsys.readouterr().out


def test_negative_mcap_episodes_exits_2(tmp_path, short_file, capsys):
    out = tmp_path / "bench"
    assert (
        main(
            [
                "benchmark",
                "--methods",
                "orca",
                "--scenarios",
                str(short_file),
                "--out",
                str(out),
                "--mcap-episodes",
                "-1",
            ]
        )
        == 2
    )
    assert "--mcap-episodes" in capsys.readouterr().err and not out.exists()
