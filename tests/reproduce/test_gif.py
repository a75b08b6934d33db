"""Episode GIFs: the captions and the choice of an episode that shows the task."""

from __future__ import annotations

import numpy as np
import pytest

from tests.eval.conftest import build_trace
from visnav.reproduce.gif import CAPTION_HEIGHT, caption_frames, outcome, showcase
from visnav.sim.suite import find_instance

NIGHT_EMPTY_ROAD, DAY_DENSE = "sim-0240", "sim-0991"


def test_the_instances_are_what_the_tests_assume():
    night, day = find_instance(NIGHT_EMPTY_ROAD), find_instance(DAY_DENSE)
    assert (night.obstacle_type, night.lighting) == ("none", "night")
    assert (day.layout_kind, day.obstacle_type, day.lighting, day.weather) == ("dense", "mixed", "day", "sunny")


def test_showcase_prefers_a_success_among_obstacles_in_daylight():
    crash = build_trace(scenario_id=DAY_DENSE, success=False, collision=True, collision_kind="static")
    empty = build_trace(scenario_id=NIGHT_EMPTY_ROAD)
    far = build_trace(scenario_id=DAY_DENSE, clearance=np.full(10, 3.0))
    close = build_trace(scenario_id=DAY_DENSE, clearance=np.array([3.0, 0.8, 0.6, 0.7, 2.0, 3, 3, 3, 3, 3]))
    assert showcase([crash, empty, far, close]) == 3  # the closest pass that ended well
    assert showcase([crash, empty, far]) == 2
    assert showcase([crash, empty]) == 1  # a success before a crash, even on an empty road
    assert showcase([crash]) == 0
    with pytest.raises(ValueError):
        showcase([])


def test_outcome_words():
    assert outcome(build_trace()) == "success"
    assert outcome(build_trace(success=False, collision=True, collision_kind="pedestrian")) == "collision (pedestrian)"
    assert outcome(build_trace(success=False, timeout=True)) == "timeout"


def test_captions_sit_below_each_frame_and_follow_the_steps():
    trace = build_trace(scenario_id=DAY_DENSE, action=[0, 1, 5])
    frames = [np.full((40, 300, 3), 90 + 40 * k, dtype=np.uint8) for k in range(3)]
    out = caption_frames(frames, trace)
    assert len(out) == 3
    for k, (frame, captioned) in enumerate(zip(frames, out, strict=True)):
        assert captioned.shape == (40 + CAPTION_HEIGHT, 300, 3) and captioned.dtype == np.uint8
        assert np.array_equal(captioned[:40], frame)  # the scene itself is untouched
        strip = captioned[40:]
        assert (strip > 128).any(), k  # white text on the black strip
    # different step and action: different caption text
    assert not np.array_equal(out[0][40:], out[1][40:]) and not np.array_equal(out[1][40:], out[2][40:])
