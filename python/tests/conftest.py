"""Shared fixtures: the repository's sample frame, the CLI binary, one loaded Predictor."""

import os
import pathlib
import subprocess

import pytest

import mmgrasp

REPO = pathlib.Path(__file__).resolve().parents[2]
SAMPLE = REPO / "docs" / "sample"


def mmgrasp_bin():
    """The `mmgrasp` binary the Python results are compared with (scripts/test.sh builds it)."""
    path = pathlib.Path(os.environ.get("MMGRASP_BIN", REPO / "target" / "debug" / "mmgrasp"))
    assert path.exists(), f"{path} is missing: build it (cargo build --profile test --bin mmgrasp) or set MMGRASP_BIN"
    return path


def run_cli(*args, check=True):
    return subprocess.run([str(mmgrasp_bin()), *map(str, args)], capture_output=True, text=True, check=check)


@pytest.fixture(scope="session")
def predictor():
    return mmgrasp.Predictor()


@pytest.fixture(scope="session")
def sample():
    """The sample frame as arrays: depth (uint16 mm), rgb, and the camera file's fields."""
    cam = mmgrasp.read_camera(SAMPLE / "camera.toml")
    return {
        "depth": mmgrasp.read_depth(SAMPLE / "depth.png"),
        "rgb": mmgrasp.read_rgb(SAMPLE / "rgb.png"),
        "camera": cam,
    }


@pytest.fixture(scope="session")
def sample_result(predictor, sample):
    c = sample["camera"]
    return predictor.predict_rgbd(sample["depth"], c["K"], sample["rgb"], depth_scale=c["depth_scale"])
