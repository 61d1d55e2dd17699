"""Bad input is refused with the CLI's messages: ValueError naming the argument, FileNotFoundError."""

import numpy as np
import pytest

import mmgrasp
from conftest import run_cli


@pytest.fixture()
def cloud():
    rng = np.random.default_rng(0)
    return rng.uniform([-0.2, -0.2, 0.5], [0.2, 0.2, 0.7], size=(2000, 3))


def test_nan_points_are_refused_with_the_cli_message(predictor, cloud, tmp_path):
    bad = cloud.copy()
    bad[7] = np.nan
    with pytest.raises(ValueError) as e:
        predictor.predict(bad)
    assert "NaN" in str(e.value) or "non-finite" in str(e.value)
    np.save(tmp_path / "bad.npy", bad)
    cli = run_cli("predict", "--cloud", tmp_path / "bad.npy", check=False)
    assert cli.returncode != 0
    assert str(e.value) in cli.stderr, (str(e.value), cli.stderr)
    # Dropping them instead works and says so.
    r = predictor.predict(bad, drop_non_finite=True)
    assert any("NaN" in w for w in r.warnings)


@pytest.mark.parametrize(
    "points, words",
    [
        (np.zeros((0, 3)), "no points"),
        (np.zeros((10, 2)), "(N, 3)"),
        (np.zeros((10, 3), dtype=np.int32), "float"),
        ("not an array", "points"),
    ],
)
def test_bad_point_arrays(predictor, points, words):
    with pytest.raises(ValueError) as e:
        predictor.predict(points)
    assert words in str(e.value) and str(e.value).startswith(("points", "cloud")), str(e.value)


def test_bad_colors_and_options(predictor, cloud):
    with pytest.raises(ValueError, match="colors"):
        predictor.predict(cloud, np.zeros((5, 3), np.uint8))
    with pytest.raises(ValueError, match="0-1"):
        predictor.predict(cloud, np.full((len(cloud), 3), 2.0))
    with pytest.raises(ValueError, match="frame"):
        predictor.predict(cloud, frame="world")
    with pytest.raises(ValueError, match="base_from_camera"):
        predictor.predict(cloud, base_from_camera=np.zeros((4, 4)))
    with pytest.raises(ValueError, match="workspace"):
        predictor.predict(cloud, workspace=[0, 0, 0])
    with pytest.raises(ValueError, match="top_k"):
        predictor.predict(cloud, top=0)


def test_bad_images(predictor, sample):
    d, c = sample["depth"], sample["camera"]
    with pytest.raises(ValueError, match="registered"):
        predictor.predict_rgbd(d, c["K"], sample["rgb"][:100])
    with pytest.raises(ValueError, match="pinhole"):
        predictor.predict_rgbd(d, c["K"] + np.eye(3)[::-1])
    with pytest.raises(ValueError, match="no pixel"):
        predictor.predict_rgbd(np.zeros_like(d), c["K"])
    with pytest.raises(ValueError, match="depth_scale"):
        predictor.predict_rgbd(d.astype(np.float32) * 0.001, c["K"], depth_scale=0.001)
    with pytest.raises(ValueError, match="plausible"):
        predictor.predict_rgbd(d, c["K"], depth_scale=1.0)
    with pytest.raises(ValueError, match="uint16"):
        predictor.predict_rgbd(d.astype(np.int64), c["K"])
    # Float metres are taken as they are.
    r = predictor.predict_rgbd(d.astype(np.float64) * c["depth_scale"], c["K"])
    assert len(r) > 0


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        mmgrasp.read_depth(tmp_path / "nope.png")
    with pytest.raises(FileNotFoundError):
        mmgrasp.Predictor(model=tmp_path / "no-model")
    (tmp_path / "bad.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    with pytest.raises(ValueError, match="bad.png"):
        mmgrasp.read_depth(tmp_path / "bad.png")
    (tmp_path / "cam.toml").write_text("width = 640\n")
    with pytest.raises(ValueError, match="cam.toml"):
        mmgrasp.read_camera(tmp_path / "cam.toml")


def test_gripper_argument(tmp_path):
    with pytest.raises(ValueError, match="max_width_m"):
        mmgrasp.Predictor(gripper={"max_width_m": -1.0})
    with pytest.raises(ValueError, match="unknown field"):
        mmgrasp.Predictor(gripper={"max_width": 0.08})
    p = mmgrasp.Predictor(gripper={"max_width_m": 0.05})
    rng = np.random.default_rng(1)
    pts = rng.uniform([-0.1, -0.1, 0.55], [0.1, 0.1, 0.6], size=(3000, 3))
    assert all(w <= 0.05 for w in p.predict(pts).widths)
