"""Predictor: shapes and dtypes, the 17-column layout, the same grasps as `mmgrasp predict`."""

import json

import numpy as np
import pytest

import mmgrasp
from conftest import SAMPLE, run_cli


def test_shapes_and_dtypes(sample_result):
    r = sample_result
    n = len(r)
    assert 0 < n <= mmgrasp.DEFAULT_TOP_K
    assert r.array.shape == (n, 17) and r.array.dtype == np.float64
    for name in ("poses", "tcp_poses"):
        a = getattr(r, name)
        assert a.shape == (n, 4, 4) and a.dtype == np.float64, name
    for name in ("widths", "depths", "scores"):
        a = getattr(r, name)
        assert a.shape == (n,) and a.dtype == np.float64, name
    assert r.frame == "camera"
    assert r.probabilities is None and r.objects is None and r.found is None
    assert np.all(np.diff(r.scores) <= 0), "ranked best first"
    assert r.picture().shape == (480, 640, 3) and r.picture().dtype == np.uint8


def test_seventeen_columns_agree_with_the_poses(sample_result, tmp_path):
    r = sample_result
    a = r.array
    np.testing.assert_array_equal(a[:, 0], r.scores)
    np.testing.assert_array_equal(a[:, 1], r.widths)
    np.testing.assert_array_equal(a[:, 3], r.depths)
    np.testing.assert_allclose(a[:, 4:13].reshape(-1, 3, 3), r.poses[:, :3, :3], atol=1e-9)
    np.testing.assert_array_equal(a[:, 13:16], r.poses[:, :3, 3])
    np.testing.assert_array_equal(r.poses[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (len(r), 1)))
    # The round trip through a .npy file (what graspnetAPI's GraspGroup().from_npy reads).
    np.save(tmp_path / "g.npy", a)
    assert np.load(tmp_path / "g.npy").tobytes() == a.tobytes()
    # Rotations are proper: R^T R = I, det +1.
    rot = r.poses[:, :3, :3]
    np.testing.assert_allclose(rot.transpose(0, 2, 1) @ rot, np.tile(np.eye(3), (len(r), 1, 1)), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-9)


@pytest.mark.parametrize("instruction", [None, "pick up the red mug"])
def test_same_grasps_as_the_cli(predictor, sample, tmp_path, instruction):
    if instruction and predictor.instruction_models == "missing":
        pytest.fail("the encoders are missing: run bash scripts/setup.sh")
    c = sample["camera"]
    args = ["predict", "--depth", SAMPLE / "depth.png", "--rgb", SAMPLE / "rgb.png", "--camera", SAMPLE / "camera.toml",
            "--frame", "base", "--out", tmp_path / "cli.npy", "--json", tmp_path / "cli.json"]
    if instruction:
        args += ["--text", instruction]
    run_cli(*args)
    r = predictor.predict_rgbd(sample["depth"], c["K"], sample["rgb"], depth_scale=c["depth_scale"],
                               base_from_camera=c["base_from_camera"], frame="base", instruction=instruction)
    cli = np.load(tmp_path / "cli.npy")
    assert cli.shape == r.array.shape
    assert cli.tobytes() == r.array.tobytes(), "the same grasps, to the bit"
    report = json.loads(r.to_json())
    expected = json.loads((tmp_path / "cli.json").read_text())
    for key in ("elapsed_ms",):
        report.pop(key), expected.pop(key)
    assert report == expected
    if instruction:
        assert r.found in (True, False)
        assert r.probabilities is not None and r.objects is not None
        # Renormalised over the grasps returned.
        assert r.probabilities.sum() == pytest.approx(1.0, abs=1e-9)


def test_a_cloud_gives_the_cli_grasps(predictor, sample, tmp_path):
    # The sample's depth back-projected here, saved as a .npy cloud for the CLI.
    c, d = sample["camera"], sample["depth"].astype(np.float64) * sample["camera"]["depth_scale"]
    v, u = np.nonzero(d > 0)
    z = d[v, u]
    k = c["K"]
    pts = np.stack([(u - k[0, 2]) * z / k[0, 0], (v - k[1, 2]) * z / k[1, 1], z], axis=1)
    np.save(tmp_path / "cloud.npy", pts)
    run_cli("predict", "--cloud", tmp_path / "cloud.npy", "--out", tmp_path / "cli.npy", "--top", 20, "--seed", 3)
    points, colors = mmgrasp.read_cloud(tmp_path / "cloud.npy")
    assert colors is None and points.tobytes() == pts.tobytes()
    for cloud in (pts, pts.astype(np.float32).astype(np.float64)):
        r = predictor.predict(cloud, top=20, seed=3)
        if cloud is pts:
            assert np.load(tmp_path / "cli.npy").tobytes() == r.array.tobytes()
        assert 0 < len(r) <= 20


def test_gripper_meshes(sample_result):
    r = sample_result
    v, t = r.gripper_mesh(0)
    assert v.shape == (32, 3) and t.shape == (48, 3) and t.dtype == np.uint32
    assert t.max() < len(v)
    # Every vertex within the gripper's reach of the grasp point.
    assert np.linalg.norm(v - r.poses[0, :3, 3], axis=1).max() < 0.15
    va, ta = r.gripper_meshes(top=3)
    assert va.shape == (96, 3) and ta.shape == (144, 3) and ta.max() == 95
    with pytest.raises(IndexError):
        r.gripper_mesh(len(r))


def test_per_object_grasps_from_a_segmentation(predictor, sample, sample_result):
    # Two "objects": the left and the right half of the image.
    h, w = sample["depth"].shape
    labels = np.where(np.arange(w)[None, :] < w // 2, 1, 2).repeat(h, axis=0).astype(np.uint8)
    c = sample["camera"]
    r = predictor.predict_rgbd(sample["depth"], c["K"], depth_scale=c["depth_scale"],
                               segmentation=labels, per_object=2)
    assert r.segments is not None and set(r.segments.tolist()) == {1, 2}
    assert all((r.segments == s).sum() <= 2 for s in (1, 2))
    assert sample_result.segments is None
    with pytest.raises(ValueError, match="segmentation map"):
        predictor.predict_rgbd(sample["depth"], c["K"], depth_scale=c["depth_scale"], per_object=2)
    with pytest.raises(ValueError, match="outside 0-255"):
        predictor.predict_rgbd(sample["depth"], c["K"], segmentation=labels.astype(np.int32) * 200)



def test_not_found_is_an_answer_without_grasps(predictor, sample, tmp_path):
    if predictor.instruction_models == "missing":
        pytest.fail("the encoders are missing: run bash scripts/setup.sh")
    import shutil
    # The shipped model refuses at its calibrated threshold (chosen on the validation scenes);
    # with the threshold null it reports p(none) and refuses nothing.
    models = SAMPLE.parent.parent / "models" / "semantic"
    config = json.loads((models / "config.json").read_text())
    threshold = config["model"]["not_found_threshold"]
    assert 0.0 < threshold < 1.0
    config["model"]["not_found_threshold"] = None
    (tmp_path / "config.json").write_text(json.dumps(config))
    shutil.copy(models / "model.safetensors", tmp_path / "model.safetensors")
    answering = mmgrasp.Predictor(policy=str(tmp_path))
    c = sample["camera"]
    ask = lambda p, text: p.predict_rgbd(sample["depth"], c["K"], sample["rgb"], depth_scale=c["depth_scale"],
                                         base_from_camera=c["base_from_camera"], instruction=text)
    # docs/sample holds no banana (docs/sample/objects.json) and an orange mug.
    absent = ask(predictor, "give me the banana")
    assert absent.not_found is True and len(absent) == 0 and absent.found is False
    assert absent.none_probability >= threshold
    assert any("not found" in w for w in absent.warnings)
    present = ask(predictor, "grasp the orange mug")
    assert present.not_found is False and len(present) > 0
    assert present.none_probability < threshold
    unrefused = ask(answering, "give me the banana")
    assert unrefused.not_found is False and len(unrefused) > 0
    assert unrefused.none_probability == pytest.approx(absent.none_probability)
    # The blue plate lies flat under the pink can: found, but no grasp on it, and none elsewhere.
    plate = ask(predictor, "give me the blue plate")
    assert plate.ungraspable is True and len(plate) == 0 and plate.found is False
    assert plate.chosen_object is not None
    assert any("no grasp returned" in w for w in plate.warnings)
    assert present.ungraspable is False
    # Without an instruction there is nothing to find.
    plain = ask(predictor, None)
    assert plain.not_found is None and plain.none_probability is None and plain.ungraspable is None
