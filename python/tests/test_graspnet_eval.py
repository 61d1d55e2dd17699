"""GraspNetEval on the official evaluator's two-box case (../shared/oracle/graspnetapi-box): the same
precision matrix, kept grasps and scores as graspnetAPI 1.2.11 produced. The dataset is written here
in the GraspNet layout with numpy only, as a third-party tool would write it."""

import os
import pathlib
import shutil

import numpy as np
import pytest

import mmgrasp
from conftest import REPO

ORACLE = pathlib.Path(os.environ.get("MMGRASP_ORACLE_DIR", REPO.parent / "shared" / "oracle" / "graspnetapi-box"))
# The oracle's camera, 0.6 m above the table looking straight down (its README).
CAM_TO_TABLE = np.array([[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 0.6], [0, 0, 0, 1.0]])
K = np.array([[631.5, 0, 638.4], [0, 631.2, 366.5], [0, 0, 1.0]])


def quaternion_wxyz(r):
    """Rotation matrix → unit quaternion (w, x, y, z), the annotation files' order (Shepperd: from
    the largest of w, x, y, z, so that half-turns, trace -1, come out right)."""
    t = np.trace(r)
    i = int(np.argmax([t, r[0, 0], r[1, 1], r[2, 2]]))
    if i == 0:
        w = np.sqrt(1 + t) / 2
        q = [w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w), (r[1, 0] - r[0, 1]) / (4 * w)]
    else:
        a, b, c = [(0, 1, 2), (1, 2, 0), (2, 0, 1)][i - 1]
        s = np.sqrt(1 + r[a, a] - r[b, b] - r[c, c]) * 2
        v = np.zeros(3)
        v[a], v[b], v[c] = s / 4, (r[b, a] + r[a, b]) / s, (r[c, a] + r[a, c]) / s
        q = [(r[c, b] - r[b, c]) / s, *v]
    q = np.array(q)
    return q if q[0] >= 0 else -q


def write_ply(path, pts):
    header = "ply\nformat binary_little_endian 1.0\nelement vertex %d\nproperty double x\nproperty double y\nproperty double z\nend_header\n"
    path.write_bytes((header % len(pts)).encode() + np.ascontiguousarray(pts, "<f8").tobytes())


def annotation(poses):
    objs = "".join(
        "<obj><obj_id>%d</obj_id><obj_name>%03d.ply</obj_name><obj_path>models/%03d/%03d.ply</obj_path>"
        "<pos_in_world>%.9f %.9f %.9f</pos_in_world><ori_in_world>%.9f %.9f %.9f %.9f</ori_in_world></obj>"
        % (i, i, i, i, *p[:3, 3], *quaternion_wxyz(p[:3, :3]))
        for i, p in enumerate(poses)
    )
    return '<?xml version="1.0" ?>\n<scene>' + objs + "</scene>\n"


@pytest.fixture(scope="module")
def oracle():
    assert ORACLE.exists(), f"{ORACLE} is missing (the official evaluator's outputs; set MMGRASP_ORACLE_DIR)"
    return dict(np.load(ORACLE / "golden_eval_grasp.npz"))


@pytest.fixture(scope="module")
def dataset(oracle, tmp_path_factory):
    """Scene 100 with two frames (the oracle's and a copy); predictions only for frame 0."""
    tmp = tmp_path_factory.mktemp("graspnet")
    root, dump = tmp / "root", tmp / "dump"
    for i in (0, 1):
        m = root / "models" / ("%03d" % i)
        m.mkdir(parents=True)
        shutil.copy(ORACLE / "textured.obj", m / "textured.obj")
        shutil.copy(ORACLE / "textured.sdf", m / "textured.sdf")
        write_ply(m / "nontextured.ply", oracle["model_pts"])
    scene = root / "scenes" / "scene_0100"
    cam = scene / "realsense"
    (cam / "annotations").mkdir(parents=True)
    (scene / "object_id_list.txt").write_text("0\n1\n")
    np.save(cam / "camK.npy", K)
    np.save(cam / "cam0_wrt_table.npy", CAM_TO_TABLE)
    np.save(cam / "camera_poses.npy", np.stack([np.eye(4), np.eye(4)]))
    for f in (0, 1):
        (cam / "annotations" / ("%04d.xml" % f)).write_text(annotation(oracle["poses_cam"]))
    (dump / "scene_0100" / "realsense").mkdir(parents=True)
    np.save(dump / "scene_0100" / "realsense" / "0000.npy", oracle["grasps_in"])
    return root, dump


def test_eval_scene_is_the_official_precision(oracle, dataset):
    root, dump = dataset
    ge = mmgrasp.GraspNetEval(str(root), "realsense", split="test")
    with pytest.warns(UserWarning, match="1 frames have no prediction file"):
        acc, grasps, scores, collisions = ge.eval_scene(100, str(dump), return_list=True)
    assert len(acc) == 2 and acc[0].shape == (50, 6)
    np.testing.assert_allclose(acc[0], oracle["acc"], rtol=0, atol=1e-12)
    assert round(100 * float(np.mean(acc[0])), 3) == 24.521
    assert round(100 * float(np.mean(acc[0][:, 3])), 2) == 30.63
    assert not acc[1].any() and grasps[1] == [] and scores[1] == []
    assert grasps[0].shape == (12, 17)
    np.testing.assert_allclose(grasps[0], oracle["grasps_kept"], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(scores[0], oracle["scores"])
    assert collisions[0].dtype == bool and collisions[0].shape == (12,)
    assert np.all(scores[0][collisions[0]] == -1), "a grasp that collides or is empty scores -1"


def test_parallel_eval_and_shapes(dataset):
    root, dump = dataset
    ge = mmgrasp.GraspNetEval(str(root), "realsense")
    with pytest.warns(UserWarning):
        res = np.array(ge.parallel_eval_scenes([100], str(dump), proc=2))
    assert res.shape == (1, 2, 50, 6)


def test_bad_arguments(dataset, tmp_path):
    root, dump = dataset
    with pytest.raises(ValueError, match="camera"):
        mmgrasp.GraspNetEval(str(root), "webcam")
    with pytest.raises(FileNotFoundError):
        mmgrasp.GraspNetEval(str(tmp_path / "nothing"), "realsense")
    ge = mmgrasp.GraspNetEval(str(root), "realsense")
    with pytest.raises(ValueError, match="TOP_K"):
        ge.eval_scene(100, str(dump), TOP_K=10)
    with pytest.raises(FileNotFoundError):
        ge.eval_scene(100, str(tmp_path / "no-dump"))
    with pytest.raises((ValueError, FileNotFoundError), match="scene_0101|101"):
        ge.eval_scene(101, str(dump))
