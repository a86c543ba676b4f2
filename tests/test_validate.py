"""fastobstacle._validate: one set of validators — TypeError for a wrong type, InvalidInputError (a ValueError)
for a bad value, the argument named in both."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fastobstacle import InvalidInputError
from fastobstacle._validate import check_bool, check_callable, check_instance, check_int, check_number, check_probability


def test_check_int():
    assert check_int(3, "n") == 3 and type(check_int(np.int64(3), "n")) is int
    assert check_int(1, "n", min=1) == 1 and check_int(100, "n", min=1, max=100) == 100
    for bad in (True, 3.0, "3", None):
        with pytest.raises(TypeError, match="^n: expected an integer"):
            check_int(bad, "n")
    with pytest.raises(InvalidInputError, match=r"^n: expected an integer ≥ 1, got 0"):
        check_int(0, "n", min=1)
    with pytest.raises(InvalidInputError, match=r"^speed: expected an integer in 1\.\.100, got 101"):
        check_int(101, "speed", min=1, max=100)
    with pytest.raises(InvalidInputError, match=r"^k: expected an integer ≤ 5"):
        check_int(6, "k", max=5)


def test_check_number():
    assert check_number(2, "x") == 2.0 and type(check_number(np.float32(0.5), "x")) is float
    assert check_number(0, "x", min=0) == 0.0 and check_number(1, "x", max=1) == 1.0
    assert check_number(math.inf, "x", allow_inf=True) == math.inf
    for bad in (True, "1", None, [1.0]):
        with pytest.raises(TypeError, match="^x: expected a number"):
            check_number(bad, "x")
    with pytest.raises(InvalidInputError, match=r"^x: must be a finite number > 0, got 0"):
        check_number(0, "x", min=0, min_open=True)
    with pytest.raises(InvalidInputError, match=r"^x: must be a finite number ≥ 0 and < 1"):
        check_number(1.0, "x", min=0, max=1, max_open=True)
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(InvalidInputError, match="^x: must be a finite number"):
            check_number(bad, "x")
    with pytest.raises(InvalidInputError, match="^x: must be a number"):
        check_number(math.nan, "x", allow_inf=True)   # NaN never


def test_check_probability_bool_callable_instance():
    assert check_probability(0, "p") == 0.0 and check_probability(1, "p") == 1.0
    with pytest.raises(TypeError, match="^p:"):
        check_probability(False, "p")
    for bad in (-0.1, 1.5, math.nan):
        with pytest.raises(InvalidInputError, match=r"^p: expected a probability in \[0, 1\]"):
            check_probability(bad, "p")
    assert check_bool(np.bool_(True), "b") is True
    with pytest.raises(TypeError, match="^b: expected a bool"):
        check_bool(1, "b")
    check_callable(len, "f", "a callable")
    with pytest.raises(TypeError, match="^f: expected a callable t -> rc, got int"):
        check_callable(3, "f", "a callable t -> rc")
    check_instance(1.0, "c", float)
    with pytest.raises(TypeError, match="^c: expected a float, got str"):
        check_instance("1", "c", float)


def test_invalid_input_error_is_a_value_error_and_a_fastobstacle_error():
    from fastobstacle.errors import FastObstacleError

    assert issubclass(InvalidInputError, ValueError) and issubclass(InvalidInputError, FastObstacleError)


def test_runtime_configs_tell_wrong_types_from_bad_values():
    from fastobstacle.obstacles.debounce import DebounceConfig
    from fastobstacle.runtime.fake_tello.config import FakeTelloConfig, Faults
    from fastobstacle.runtime.pipeline.safety import SafetyConfig
    from fastobstacle.runtime.pipeline.sources import TelloSource

    cases = [
        (lambda: SafetyConfig(video_timeout_s="1"), TypeError, "video_timeout_s"),
        (lambda: SafetyConfig(video_timeout_s=-1), InvalidInputError, "video_timeout_s"),
        (lambda: SafetyConfig(back_off_speed=30.0), TypeError, "back_off_speed"),
        (lambda: SafetyConfig(enabled="yes"), TypeError, "enabled"),
        (lambda: DebounceConfig(on_after_s=None), TypeError, "on_after_s"),
        (lambda: DebounceConfig(off_after_s=math.inf), InvalidInputError, "off_after_s"),
        (lambda: Faults(state_loss="0.1"), TypeError, "state_loss"),
        (lambda: Faults(state_loss=2), InvalidInputError, "state_loss"),
        (lambda: FakeTelloConfig(video_size=(320.0, 240)), TypeError, "video_size"),
        (lambda: FakeTelloConfig(keyframe_interval=0), InvalidInputError, "keyframe_interval"),
        (lambda: FakeTelloConfig(battery_start=150), InvalidInputError, "battery_start"),
        (lambda: TelloSource(object()), TypeError, "link"),
    ]
    for make, exc, name in cases:
        with pytest.raises(exc, match=name):
            make()
