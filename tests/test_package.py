"""The package's public surface: every name each subpackage lists resolves, lazily, to what it says."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

import fastobstacle as fo

SUBPACKAGES = ["fastobstacle", "fastobstacle.geometry", "fastobstacle.obstacles", "fastobstacle.depth",
               "fastobstacle.detection", "fastobstacle.detection.darknet", "fastobstacle.io", "fastobstacle.viz",
               "fastobstacle.eval", "fastobstacle.runtime", "fastobstacle.runtime.pipeline", "fastobstacle.runtime.tello",
               "fastobstacle.runtime.fake_tello", "fastobstacle.sim"]


@pytest.mark.parametrize("name", SUBPACKAGES)
def test_every_listed_name_resolves(name):
    pkg = importlib.import_module(name)
    assert pkg.__all__, name
    for attr in pkg.__all__:
        value = getattr(pkg, attr)   # AttributeError / ImportError here names a broken export
        assert value is not None, (name, attr)
        assert attr in dir(pkg)


def test_an_unknown_name_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'no_such_thing'"):
        fo.no_such_thing  # noqa: B018


def test_top_level_names_are_the_subpackages_objects():
    from fastobstacle.obstacles.algorithm1 import ObstacleDetector
    from fastobstacle.runtime.tello.link import TelloLink

    assert fo.ObstacleDetector is ObstacleDetector and fo.obstacles.ObstacleDetector is ObstacleDetector
    assert fo.runtime.tello.TelloLink is TelloLink
    assert fo.InvalidInputError is fo.errors.InvalidInputError and issubclass(fo.TelloLinkError, fo.FastObstacleError)


def test_import_is_cheap():
    code = "import sys, fastobstacle; print(sorted(m for m in ('cv2', 'onnxruntime', 'mujoco', 'numpy') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True).stdout
    assert out.strip() == "[]", out
