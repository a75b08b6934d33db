"""`visnav evaluate --mcap DIR`: one MCAP file per episode with ROS 2 schemas, every topic, the right counts."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
from rosbags.typesys import Stores, get_typestore

from tests.ros2.conftest import TOPICS, read_mcap
from visnav.cli import main


def test_evaluate_writes_one_readable_mcap_per_episode(tmp_path: Path, capsys) -> None:
    out = tmp_path / "mcap"
    records = tmp_path / "records.jsonl"
    assert main(["evaluate", "--pretrained", "--suite", "sim", "--split", "test", "--episodes", "2",
                 "--records", str(records), "--mcap", str(out), "--json"]) == 0
    traces = [json.loads(line) for line in records.read_text().splitlines()]
    files = sorted(out.glob("*.mcap"))
    assert [f.stem for f in files] == [t["scenario_id"] for t in traces]
    assert not list(out.glob(".*"))  # no temporaries left
    for path, trace in zip(files, traces, strict=True):
        counts: Counter = Counter()
        first_rgb = first_odom = outcome = None
        for schema, channel, _, msg in read_mcap(path):
            counts[channel.topic] += 1
            if channel.topic == "/camera/color/image_raw" and first_rgb is None:
                first_rgb = msg
                assert schema.name == "sensor_msgs/msg/Image" and channel.message_encoding == "cdr"
            if channel.topic == "/odom" and first_odom is None:
                first_odom = msg
            if channel.topic == "/visnav/outcome":
                outcome = json.loads(msg.data)
        steps = len(trace["time"])
        assert {topic: counts[topic] for topic in TOPICS} == dict.fromkeys(TOPICS, steps)
        assert counts["/plan"] == 1 and counts["/visnav/outcome"] == 1
        assert (first_rgb.width, first_rgb.height, first_rgb.encoding) == (64, 64, "rgb8")
        assert first_odom.child_frame_id == "base_link"
        assert outcome["end"] == trace["extra"]["end"] and outcome["scenario_id"] == trace["scenario_id"]
        assert outcome["decisions"] == steps


def test_the_files_read_with_rosbags_too(tmp_path: Path) -> None:
    """A second reader, rosbags, decodes the raw CDR of every message with its own ROS 2 type store."""
    from mcap.reader import make_reader

    out = tmp_path / "mcap"
    assert main(["evaluate", "--pretrained", "--suite", "sim", "--split", "test", "--episodes", "1", "--mcap",
                 str(out), "--json"]) == 0
    store = get_typestore(Stores.ROS2_HUMBLE)
    with next(out.glob("*.mcap")).open("rb") as f:
        reader = make_reader(f)
        seen = set()
        for schema, channel, message in reader.iter_messages():
            decoded = store.deserialize_cdr(message.data, schema.name)
            seen.add(channel.topic)
            if channel.topic == "/camera/depth/image_raw":
                depth = np.frombuffer(bytes(decoded.data), "<f4")
                assert decoded.encoding == "32FC1" and depth.size == 64 * 64
                assert np.nanmax(depth[np.isfinite(depth)]) <= 20.0
    assert seen == {*TOPICS, "/plan", "/visnav/outcome"}
