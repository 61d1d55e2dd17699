#!/usr/bin/env python3
"""Differential test of `mmgrasp eval` against the official graspnetAPI 1.2.11, grasp by grasp.

    bash scripts/reference/differential.sh [FRAMES] [OUT]      (installs the official tool, runs all)

or step by step, with the reference venv's python (numpy, open3d, graspnetAPI; see
../shared/specs/graspnet-ap.md, "Installing the reference tool"):

    differential.py make --out D --frames 200 --seed 0 [--bench ROOT --bench-frames 50]
    differential.py official --out D            # graspnetAPI scores every case (resumable)
    differential.py official --out D --reseed 1 # again where dex-net's random draw was read
    mmgrasp eval --root D/root --dump D/dump --scenes 0-N --no-cache --grasps D/each.jsonl --each-grasp
    mmgrasp eval --root D/root --dump D/dump --scenes 0-N --no-cache --grasps D/protocol.jsonl --json D/protocol.json
    differential.py compare --out D             # every per-grasp disagreement, with its cause
    differential.py fixtures --out D --to crates/eval/tests/fixtures/differential

`make` writes random frames in the GraspNet layout (D/root) and a dump of grasps aimed at the
protocol's boundaries (D/dump, D/cases): fingers a few mm from the table or from a neighbour,
widths near the object's size, depths 0.01-0.04, grasp points lifted off the surface until the
inner region holds about 10 points, duplicates at the NMS thresholds, tied scores, widths outside
[0, 0.1]. The objects are analytic shapes (spheres, capsules, thin plates, boxes and cylinders,
standing, lying or rolled onto an edge) with exact SDFs, and, with --bench, frames of the synthetic
benchmark with its library objects. Every random draw comes from --seed.

`official` scores each grasp on its own with graspnetAPI's own functions (object assignment,
`collision_detection`, `get_grasp_score`, as `eval_grasp` applies them after its top-K) and each
frame with `eval_grasp` itself (NMS, assignment, top-K, then the precision loop of `eval_scene`).
dex-net's out-of-grid SDF lookups use an unseeded random draw of surface voxels; the harness seeds
numpy before loading each model and records which grasps touched the outside of a grid; `--reseed`
scores those again with another seed, and `compare` counts a grasp as comparable when it stayed
inside every grid or when the second seed gave the official tool the same result.
"""

import argparse
import json
import os
import shutil
import sys
import xml.etree.ElementTree as ET

import numpy as np

CAMERA = "realsense"
# Object ids of benchmark objects in the harness root: their id + BENCH_ID_OFFSET.
BENCH_ID_OFFSET = 100
SDF_RESOLUTION_M = 0.0025
SDF_MARGIN_M = 0.025
# Gaussian noise on the analytic SDFs, m: keeps dex-net from rejecting contacts on exactly planar
# fields (the quirk), except on the objects marked `exact` that test it.
SDF_NOISE_M = 1e-6
MODEL_POINTS = 6000
FINGER_WIDTH_M = 0.01
GRIPPER_HEIGHT_M = 0.02
NMS_TRANSLATION_M = 0.03
NMS_ROTATION_DEG = 30.0


# ----------------------------------------------------------------------------------------------
# Analytic objects


def object_specs():
    """The analytic object set: (kind, params, exact) with sizes in metres."""
    specs = []
    for r in (0.015, 0.02, 0.03):
        specs.append(("sphere", {"r": r}, False))
    for r, h in ((0.012, 0.03), (0.018, 0.045)):
        specs.append(("capsule", {"r": r, "half": h}, False))
    for t in (0.004, 0.008, 0.012):
        specs.append(("box", {"half": [0.04, 0.03, t / 2]}, False))
    for half in ([0.015, 0.015, 0.015], [0.03, 0.02, 0.05], [0.045, 0.02, 0.025]):
        specs.append(("box", {"half": half}, False))
    specs.append(("box", {"half": [0.025, 0.02, 0.035]}, True))
    for r, h in ((0.02, 0.04), (0.035, 0.06)):
        specs.append(("cylinder", {"r": r, "half": h}, False))
    return specs


def sdf_of(kind, p, x):
    """Exact signed distance of shape `kind` (params `p`) at points x (..., 3), negative inside."""
    if kind == "sphere":
        return np.linalg.norm(x, axis=-1) - p["r"]
    if kind == "capsule":
        q = x.copy()
        q[..., 2] = x[..., 2] - np.clip(x[..., 2], -p["half"], p["half"])
        return np.linalg.norm(q, axis=-1) - p["r"]
    if kind == "box":
        d = np.abs(x) - np.array(p["half"])
        outside = np.linalg.norm(np.maximum(d, 0.0), axis=-1)
        inside = np.minimum(np.max(d, axis=-1), 0.0)
        return outside + inside
    if kind == "cylinder":
        d = np.stack(
            [np.linalg.norm(x[..., :2], axis=-1) - p["r"], np.abs(x[..., 2]) - p["half"]], axis=-1
        )
        return np.minimum(np.max(d, axis=-1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=-1)
    raise ValueError(kind)


def half_extents(kind, p):
    if kind == "sphere":
        return np.array([p["r"]] * 3)
    if kind == "capsule":
        return np.array([p["r"], p["r"], p["half"] + p["r"]])
    if kind == "box":
        return np.array(p["half"])
    if kind == "cylinder":
        return np.array([p["r"], p["r"], p["half"]])
    raise ValueError(kind)


def surface_samples(kind, p, n, rng):
    """n points on the surface: random points pushed onto the zero level set by Newton steps."""
    h = half_extents(kind, p)
    x = rng.uniform(-1.2, 1.2, size=(4 * n, 3)) * h
    for _ in range(40):
        d = sdf_of(kind, p, x)
        e = 1e-6
        g = np.stack(
            [(sdf_of(kind, p, x + e * np.eye(3)[a]) - sdf_of(kind, p, x - e * np.eye(3)[a])) / (2 * e) for a in range(3)],
            axis=-1,
        )
        g /= np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-12)
        x = x - d[:, None] * g
    ok = np.abs(sdf_of(kind, p, x)) < 1e-7
    x = x[ok]
    return x[rng.choice(len(x), size=n, replace=False)]


def box_mesh(h):
    v = np.array([[sx * h[0], sy * h[1], sz * h[2]] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)])
    f = [[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4], [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]]
    return v, np.array(f)


def write_obj(path, v, f):
    with open(path, "w") as fh:
        for x in v:
            fh.write("v %.8f %.8f %.8f\n" % tuple(x))
        for t in f:
            fh.write("f %d %d %d\n" % tuple(t + 1))


def write_ply(path, pts):
    with open(path, "wb") as fh:
        header = (
            "ply\nformat binary_little_endian 1.0\nelement vertex %d\n"
            "property double x\nproperty double y\nproperty double z\nend_header\n" % len(pts)
        )
        fh.write(header.encode())
        fh.write(np.ascontiguousarray(pts, dtype="<f8").tobytes())


def write_sdf(path, kind, p, exact, rng):
    h = half_extents(kind, p) + SDF_MARGIN_M
    dims = np.ceil(2 * h / SDF_RESOLUTION_M).astype(int) + 1
    origin = -h
    i, j, k = np.meshgrid(*[np.arange(n) for n in dims], indexing="ij")
    x = origin + SDF_RESOLUTION_M * np.stack([i, j, k], axis=-1)
    d = sdf_of(kind, p, x)
    if not exact:
        d = d + rng.normal(0.0, SDF_NOISE_M, size=d.shape)
    with open(path, "w") as fh:
        fh.write("%d %d %d\n" % tuple(dims))
        fh.write("%.6f %.6f %.6f\n" % tuple(origin))
        fh.write("%.6f\n" % SDF_RESOLUTION_M)
        # k outermost, i innermost.
        fh.write("\n".join("%.9f" % v for v in d.transpose(2, 1, 0).ravel()))
        fh.write("\n")


def write_objects(models_dir, rng):
    specs = object_specs()
    for oid, (kind, p, exact) in enumerate(specs):
        d = os.path.join(models_dir, "%03d" % oid)
        os.makedirs(d, exist_ok=True)
        pts = surface_samples(kind, p, MODEL_POINTS, rng)
        write_ply(os.path.join(d, "nontextured.ply"), pts)
        if kind == "box":
            v, f = box_mesh(np.array(p["half"]))
        else:
            # The mesh is not used by the evaluator's checks; a convex hull of samples stands in.
            import scipy.spatial

            hull = scipy.spatial.ConvexHull(pts[:800])
            v, f = pts[:800], hull.simplices
        write_obj(os.path.join(d, "textured.obj"), v, f)
        write_sdf(os.path.join(d, "textured.sdf"), kind, p, exact, rng)
    return specs


# ----------------------------------------------------------------------------------------------
# Frames


def rot(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


def random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return quat_to_mat(q)


def quat_to_mat(q):
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def mat_to_quat(r):
    import transforms3d.quaternions as tq

    return tq.mat2quat(r)


def resting_rotation(kind, rng):
    """A resting orientation: upright, lying, or rolled onto an edge; then a random yaw."""
    mode = rng.choice(["upright", "lying", "edge", "random"], p=[0.3, 0.3, 0.3, 0.1])
    if kind == "sphere" or mode == "random":
        r = random_rotation(rng)
    elif mode == "upright":
        r = np.eye(3)
    elif mode == "lying":
        r = rot([1, 0, 0], np.pi / 2)
    else:
        r = rot([1, 0, 0], rng.uniform(0.5, 1.0) * np.pi / 4 + np.pi / 8) @ rot([0, 1, 0], rng.uniform(-0.3, 0.3))
    return rot([0, 0, 1], rng.uniform(0, 2 * np.pi)) @ r


def look_at_camera(rng, target):
    """Camera → table pose (OpenCV: z forward, y down) on a hemisphere around target."""
    dist = rng.uniform(0.45, 0.8)
    elev = np.radians(rng.uniform(35, 85))
    azim = rng.uniform(0, 2 * np.pi)
    eye = target + dist * np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)])
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0, 0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    t = np.eye(4)
    t[:3, :3] = np.stack([x, y, z], axis=1)
    t[:3, 3] = eye
    return t


def annotation_xml(objects):
    """objects: [(id, 4x4 pose in camera)] → the annotation text (9 decimals, as the generator)."""
    lines = ['<?xml version="1.0" ?>', "<scene>"]
    for oid, pose in objects:
        q = mat_to_quat(pose[:3, :3])
        lines += [
            "    <obj>",
            "        <obj_id>%d</obj_id>" % oid,
            "        <obj_name>%03d.ply</obj_name>" % oid,
            "        <obj_path>models/%03d/%03d.ply</obj_path>" % (oid, oid),
            "        <pos_in_world>%.9f %.9f %.9f</pos_in_world>" % tuple(pose[:3, 3]),
            "        <ori_in_world>%.9f %.9f %.9f %.9f</ori_in_world>" % tuple(q),
            "    </obj>",
        ]
    lines.append("</scene>")
    return "\n".join(lines) + "\n"


def parse_annotation(path):
    """[(id, pose)] with the pose rebuilt from the text as graspnetAPI does (transforms3d)."""
    from transforms3d.quaternions import quat2mat

    out = []
    for obj in ET.parse(path).getroot().findall("obj"):
        oid = int(obj.find("obj_id").text)
        t = np.array([float(v) for v in obj.find("pos_in_world").text.split()])
        q = np.array([float(v) for v in obj.find("ori_in_world").text.split()])
        pose = np.eye(4)
        pose[:3, :3] = quat2mat(q)
        pose[:3, 3] = t
        out.append((oid, pose))
    return out


def write_scene(root, scene, objects_xml, cam0_wrt_table, camera_pose, ids):
    d = os.path.join(root, "scenes", "scene_%04d" % scene)
    os.makedirs(os.path.join(d, CAMERA, "annotations"), exist_ok=True)
    with open(os.path.join(d, "object_id_list.txt"), "w") as fh:
        fh.write("".join("%d\n" % i for i in ids))
    with open(os.path.join(d, CAMERA, "annotations", "0000.xml"), "w") as fh:
        fh.write(objects_xml)
    np.save(os.path.join(d, CAMERA, "cam0_wrt_table.npy"), cam0_wrt_table)
    np.save(os.path.join(d, CAMERA, "camera_poses.npy"), camera_pose[None])


def analytic_frame(rng, specs, models):
    """Objects placed on the table, some close together; returns (cam→table, [(id, pose_cam)])."""
    n = int(rng.integers(3, 7))
    ids = rng.choice(len(specs), size=n, replace=False)
    placed = []  # (id, pose in table, radius)
    for oid in ids:
        kind = specs[oid][0]
        r = resting_rotation(kind, rng)
        pts = models[oid] @ r.T
        radius = np.max(np.linalg.norm(pts[:, :2], axis=1))
        for _ in range(200):
            if placed and rng.uniform() < 0.6:
                # Next to an earlier object with a gap of 1-15 mm along a random direction.
                _, other, orad = placed[int(rng.integers(len(placed)))]
                ang = rng.uniform(0, 2 * np.pi)
                gap = rng.uniform(0.001, 0.015)
                xy = other[:2, 3] + (orad + radius + gap) * np.array([np.cos(ang), np.sin(ang)])
            else:
                xy = rng.uniform(-0.15, 0.15, size=2)
            if all(np.linalg.norm(xy - p[:2, 3]) > radius + q for _, p, q in placed):
                break
        pose = np.eye(4)
        pose[:3, :3] = r
        pose[:2, 3] = xy
        pose[2, 3] = -pts[:, 2].min() + rng.choice([0.0, 0.0005])
        placed.append((oid, pose, radius))
    cam = look_at_camera(rng, np.array([0.0, 0.0, 0.03]))
    inv = np.linalg.inv(cam)
    return cam, [(int(oid), inv @ pose) for oid, pose, _ in placed]


# ----------------------------------------------------------------------------------------------
# Grasp cases


def gripper_rotation(approach, closing):
    """R = [approach, closing, approach × closing] after orthonormalising the closing axis."""
    a = approach / np.linalg.norm(approach)
    c = closing - a * np.dot(closing, a)
    c /= np.linalg.norm(c)
    return np.stack([a, c, np.cross(a, c)], axis=1)


def perpendicular(a, rng):
    v = rng.normal(size=3)
    v -= a * np.dot(v, a)
    return v / np.linalg.norm(v)


def extent_along(pts, centre, axis):
    """Width of the object's points along `axis` through `centre` (points within 1 cm of the line)."""
    rel = pts - centre
    along = rel @ axis
    off = np.linalg.norm(rel - along[:, None] * axis, axis=1)
    near = along[off < 0.01]
    if len(near) == 0:
        return 0.04
    return float(near.max() - near.min())


def cases_for_frame(rng, objects_table, table_z=0.0, per_frame=100):
    """Grasps in the table frame aimed at the boundaries; returns [(kind, R, t, width, depth)]."""
    out = []
    centroids = [p.mean(axis=0) for _, p in objects_table]
    kinds = ["surface", "table", "topdown", "neighbour", "empty", "random", "width"]
    weights = np.array([0.3, 0.15, 0.1, 0.15, 0.15, 0.05, 0.1])
    while len(out) < per_frame:
        k = rng.choice(kinds, p=weights / weights.sum())
        i = int(rng.integers(len(objects_table)))
        pts = objects_table[i][1]
        c = centroids[i]
        p = pts[int(rng.integers(len(pts)))]
        depth = float(rng.choice([0.01, 0.02, 0.03, 0.04, rng.uniform(0.01, 0.04)]))
        if k in ("surface", "empty", "width", "random"):
            a = c - p
            a /= max(np.linalg.norm(a), 1e-9)
            a = rot(perpendicular(a, rng), rng.uniform(0, np.radians(30))) @ a
            if a[2] > 0.5:  # not from below the table
                a[2] = -a[2]
            if k == "random":
                a = rng.normal(size=3)
                a /= np.linalg.norm(a)
            R = gripper_rotation(a, perpendicular(a, rng))
            t = p + rng.normal(0, 0.002, size=3)
            if k == "empty":
                t = t - a * rng.uniform(0.0, 0.03)
            w = extent_along(pts, t + depth * a, R[:, 1]) + rng.uniform(-0.005, 0.02)
            if k == "width":
                w = float(rng.choice([-0.01, 0.0, 0.1, 0.1 + 1e-9, 0.12, extent_along(pts, t + depth * a, R[:, 1]) + rng.uniform(-0.002, 0.002)]))
        elif k == "table":
            # Horizontal approach, height axis near vertical: finger bottoms a few mm from the top.
            if p[2] > 0.04:
                p = pts[np.argsort(pts[:, 2])[int(rng.integers(min(50, len(pts))))]]
            a = c - p
            a[2] = 0.0
            if np.linalg.norm(a) < 1e-6:
                a = np.array([1.0, 0, 0])
            a /= np.linalg.norm(a)
            closing = np.cross([0, 0, 1.0], a)
            R = gripper_rotation(a, closing)
            R = rot(a, rng.normal(0, np.radians(3))) @ R
            t = p.copy()
            t[2] = table_z + GRIPPER_HEIGHT_M / 2 + rng.uniform(-0.003, 0.003)
            w = extent_along(pts, t + depth * a, R[:, 1]) + rng.uniform(0.0, 0.015)
        elif k == "topdown":
            # From above: finger tips (x = depth) a few mm from the table.
            top = pts[np.argmax(pts[:, 2] - 0.3 * np.linalg.norm(pts[:, :2] - c[:2], axis=1))]
            a = np.array([0, 0, -1.0]) + rng.normal(0, 0.05, size=3)
            R = gripper_rotation(a, perpendicular(a / np.linalg.norm(a), rng))
            t = top + rng.normal(0, 0.002, size=3)
            depth = float(np.clip(t[2] - table_z + rng.uniform(-0.003, 0.003), 0.005, 0.045))
            w = extent_along(pts, t + depth * R[:, 0], R[:, 1]) + rng.uniform(0.0, 0.015)
        else:  # neighbour: closing axis toward the nearest other object, outer finger face at its surface
            others = [j for j in range(len(objects_table)) if j != i]
            if not others:
                continue
            j = min(others, key=lambda j: np.linalg.norm(centroids[j] - c))
            q = objects_table[j][1]
            a = np.array([0, 0, -1.0]) if rng.uniform() < 0.5 else perpendicular(c - centroids[j], rng)
            if a[2] > 0.5:
                a[2] = -a[2]
            t = c - a * (extent_along(pts, c, a) / 2) + rng.normal(0, 0.002, size=3)
            closing = centroids[j] - c
            R = gripper_rotation(a, closing)
            centre = t + depth * R[:, 0]
            gap = np.min(np.linalg.norm(q - centre, axis=1))
            w = 2 * (gap - FINGER_WIDTH_M + rng.uniform(-0.003, 0.003))
        out.append((k, R, t, float(w), depth))
    return out


def to_rows(cases, cam_from_table, rng):
    """(N,17) camera-frame grasps; some tied scores, then NMS pairs at the thresholds."""
    rows = []
    for k, R, t, w, d in cases:
        Rc = cam_from_table[:3, :3] @ R
        tc = cam_from_table[:3, :3] @ t + cam_from_table[:3, 3]
        row = np.zeros(17)
        row[0] = rng.uniform(0.05, 1.0)
        row[1] = w
        row[2] = 0.02
        row[3] = d
        row[4:13] = Rc.reshape(-1)
        row[13:16] = tc
        row[16] = -1
        rows.append(row)
    kinds = [c[0] for c in cases]
    # Duplicate scores: a tenth of the rows copy an earlier row's score.
    n = len(rows)
    for i in rng.choice(n, size=n // 10, replace=False):
        rows[i][0] = rows[int(rng.integers(n))][0]
    # NMS: near-copies just inside / outside 3 cm and 30 degrees.
    for i in rng.choice(n, size=max(1, n // 10), replace=False):
        base = rows[i].copy()
        copy = base.copy()
        if rng.uniform() < 0.5:
            direction = rng.normal(size=3)
            direction /= np.linalg.norm(direction)
            copy[13:16] += direction * (NMS_TRANSLATION_M + rng.choice([-1e-4, 1e-4, -1e-6, 1e-6]))
            copy[4:13] = (rot(rng.normal(size=3), np.radians(rng.uniform(0, 25))) @ base[4:13].reshape(3, 3)).reshape(-1)
        else:
            copy[13:16] += rng.normal(0, 0.005, size=3)
            angle = NMS_ROTATION_DEG + rng.choice([-0.01, 0.01, -1e-4, 1e-4])
            copy[4:13] = (rot(rng.normal(size=3), np.radians(angle)) @ base[4:13].reshape(3, 3)).reshape(-1)
        copy[0] = base[0] if rng.uniform() < 0.3 else base[0] * rng.uniform(0.9, 1.1)
        rows.append(copy)
        kinds.append("nms")
    return np.array(rows), kinds


# ----------------------------------------------------------------------------------------------
# Subcommands


def read_ply_points(path):
    with open(path, "rb") as fh:
        data = fh.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode()
    n = int([l for l in header.splitlines() if l.startswith("element vertex")][0].split()[-1])
    if "double" in header:
        return np.frombuffer(data[end:end + n * 24], dtype="<f8").reshape(n, 3).copy()
    return np.frombuffer(data[end:end + n * 12], dtype="<f4").reshape(n, 3).astype(float)


def cmd_make(args):
    rng = np.random.default_rng(args.seed)
    out = args.out
    root = os.path.join(out, "root")
    if os.path.exists(root):
        shutil.rmtree(root)
    for sub in ("dump", "cases", "official"):
        if os.path.exists(os.path.join(out, sub)):
            shutil.rmtree(os.path.join(out, sub))
    os.makedirs(os.path.join(root, "models"))
    specs = write_objects(os.path.join(root, "models"), rng)
    models = {i: read_ply_points(os.path.join(root, "models", "%03d" % i, "nontextured.ply")) for i in range(len(specs))}
    frames = []
    for s in range(args.frames):
        cam, objs = analytic_frame(rng, specs, models)
        frames.append(("analytic", cam, np.eye(4), annotation_xml(objs)))
    if args.bench:
        bench_scenes = sorted(os.listdir(os.path.join(args.bench, "scenes")))
        for _ in range(args.bench_frames):
            scene = bench_scenes[int(rng.integers(len(bench_scenes)))]
            sd = os.path.join(args.bench, "scenes", scene, CAMERA)
            poses = np.load(os.path.join(sd, "camera_poses.npy"))
            f = int(rng.integers(len(poses)))
            text = open(os.path.join(sd, "annotations", "%04d.xml" % f)).read()
            tree = ET.fromstring(text)
            for obj in tree.findall("obj"):
                oid = int(obj.find("obj_id").text) + BENCH_ID_OFFSET
                obj.find("obj_id").text = str(oid)
                link = os.path.join(root, "models", "%03d" % oid)
                if not os.path.exists(link):
                    os.symlink(os.path.abspath(os.path.join(args.bench, "models", "%03d" % (oid - BENCH_ID_OFFSET))), link)
            text = '<?xml version="1.0" ?>\n' + ET.tostring(tree, encoding="unicode") + "\n"
            frames.append(("bench:%s/%04d" % (scene, f), np.load(os.path.join(sd, "cam0_wrt_table.npy")), poses[f], text))
    total = 0
    for s, (source, cam0, camera_pose, text) in enumerate(frames):
        path = os.path.join(root, "scenes", "scene_%04d" % s)
        os.makedirs(path, exist_ok=True)
        ann_path = os.path.join(path, "ann.xml")
        with open(ann_path, "w") as fh:
            fh.write(text)
        objs = parse_annotation(ann_path)
        os.remove(ann_path)
        write_scene(root, s, text, cam0, camera_pose, [o for o, _ in objs])
        cam_in_table = cam0 @ camera_pose
        objects_table = []
        for oid, pose in objs:
            pts = read_ply_points(os.path.join(root, "models", "%03d" % oid, "nontextured.ply"))
            pts = pts[rng.choice(len(pts), size=min(3000, len(pts)), replace=False)]
            world = cam_in_table @ pose
            objects_table.append((oid, pts @ world[:3, :3].T + world[:3, 3]))
        cases = cases_for_frame(rng, objects_table, per_frame=args.grasps)
        rows, kinds = to_rows(cases, np.linalg.inv(cam_in_table), rng)
        dump = os.path.join(out, "dump", "scene_%04d" % s, CAMERA)
        os.makedirs(dump, exist_ok=True)
        np.save(os.path.join(dump, "0000.npy"), rows)
        os.makedirs(os.path.join(out, "cases"), exist_ok=True)
        with open(os.path.join(out, "cases", "scene_%04d.json" % s), "w") as fh:
            json.dump({"source": source, "kinds": kinds}, fh)
        total += len(rows)
    with open(os.path.join(out, "make.json"), "w") as fh:
        json.dump({"frames": len(frames), "grasps": total, "seed": args.seed}, fh)
    print("%d frames, %d grasps in %s" % (len(frames), total, out))


def load_official():
    import logging

    logging.disable(logging.WARNING)
    from graspnetAPI.utils.config import get_config
    from graspnetAPI.utils.dexnet.grasping.meshpy import sdf as dexsdf
    from graspnetAPI.utils import eval_utils

    flag = {"out_of_grid": False}
    original = dexsdf.Sdf3D._signed_distance

    def recording(self, coords):
        if self.is_out_of_bounds(coords):
            flag["out_of_grid"] = True
        return original(self, coords)

    dexsdf.Sdf3D._signed_distance = recording

    # The frame pass (eval_grasp) re-scores grasps the per-grasp pass already scored: memoise dex-net's
    # force-closure test on its exact inputs (deterministic given them) so it runs once per grasp.
    from graspnetAPI.utils.dexnet.grasping.quality import PointGraspMetrics3D

    quality = PointGraspMetrics3D.grasp_quality
    memo = {}

    def memoised(grasp, obj, params, contacts=None, vis=False):
        key = (grasp.configuration.tobytes(), id(obj), id(params))
        if key in memo:
            result, out_of_grid = memo[key]
            flag["out_of_grid"] = flag["out_of_grid"] or out_of_grid
            return result
        before, flag["out_of_grid"] = flag["out_of_grid"], False
        result = quality(grasp, obj, params, contacts, vis)
        memo[key] = (result, flag["out_of_grid"])
        flag["out_of_grid"] = before or flag["out_of_grid"]
        return result

    PointGraspMetrics3D.grasp_quality = staticmethod(memoised)

    # get_grasp_score tests μ = 1.2, 1.0, ... and each test finds the same two contacts again (the
    # jaw march, ~0.1 s in Python); they are a pure function of the grasp and the loaded object.
    from graspnetAPI.utils.dexnet.grasping.grasp import ParallelJawPtGrasp3D

    close = ParallelJawPtGrasp3D.close_fingers
    contacts_memo = {}

    def close_once(self, obj, vis=False, check_approach=True, approach_dist=1.0):
        key = (self.configuration.tobytes(), id(obj), vis, check_approach, approach_dist)
        if key not in contacts_memo:
            before, flag["out_of_grid"] = flag["out_of_grid"], False
            found = close(self, obj, vis=vis, check_approach=check_approach, approach_dist=approach_dist)
            contacts_memo[key] = (found, flag["out_of_grid"])
            flag["out_of_grid"] = before or flag["out_of_grid"]
        found, out_of_grid = contacts_memo[key]
        flag["out_of_grid"] = flag["out_of_grid"] or out_of_grid
        return found

    ParallelJawPtGrasp3D.close_fingers = close_once
    return eval_utils, get_config, flag


def cmd_official(args):
    import open3d as o3d
    from graspnetAPI.grasp import GraspGroup
    from graspnetAPI.utils.dexnet.grasping.quality import PointGraspMetrics3D
    from graspnetAPI.utils.dexnet.grasping.grasp_quality_config import GraspQualityConfigFactory

    eu, get_config, flag = load_official()
    from graspnetAPI.utils.xmlhandler import xmlReader
    root = os.path.join(args.out, "root")
    os.makedirs(os.path.join(args.out, "official"), exist_ok=True)
    frames = json.load(open(os.path.join(args.out, "make.json")))["frames"]
    config = get_config()
    fc_list = np.array([1.2, 1.0, 0.8, 0.6, 0.4, 0.2])
    fc_config = {}
    for v in fc_list:
        v = round(v, 2)
        config["metrics"]["force_closure"]["friction_coef"] = v
        fc_config[v] = GraspQualityConfigFactory.create_config(config["metrics"]["force_closure"])
    table0 = eu.create_table_points(1.0, 1.0, 0.05, dx=-0.5, dy=-0.5, dz=-0.05, grid_size=0.008)
    dex_cache = {}
    # With --reseed K: the grasps whose official score read outside an SDF grid are scored again with
    # dex-net's random surface draw seeded differently, to show how much the official tool disagrees
    # with itself on them (official-reseed-K/).
    target = "official" if not args.reseed else "official-reseed-%d" % args.reseed
    os.makedirs(os.path.join(args.out, target), exist_ok=True)
    todo = [s for s in range(frames) if not os.path.exists(os.path.join(args.out, target, "scene_%04d.json" % s))]
    if args.reseed:
        todo = [s for s in todo if os.path.exists(os.path.join(args.out, "official", "scene_%04d.json" % s))]
    if args.shard is not None:
        k, n = args.shard
        todo = [s for s in todo if s % n == k]
    # A fixed shuffle, so a run stopped early has covered analytic and benchmark frames alike.
    todo = [todo[i] for i in np.random.default_rng(1).permutation(len(todo))]
    for count, s in enumerate(todo):
        sd = os.path.join(root, "scenes", "scene_%04d" % s, CAMERA)
        # graspnetAPI's own pose reader (GraspNetEval.get_model_poses): quaternion → Euler angles in
        # degrees → euler2mat, stored as float32.
        reader = xmlReader(os.path.join(sd, "annotations", "0000.xml"))
        objs = [eu.parse_posevector(v) for v in reader.getposevectorlist()]
        models, dexmodels, poses, ids = [], [], [], []
        for oid, pose in objs:
            pc = o3d.io.read_point_cloud(os.path.join(root, "models", "%03d" % oid, "nontextured.ply"))
            models.append(eu.voxel_sample_points(np.array(pc.points), 0.008))
            if oid not in dex_cache:
                np.random.seed(oid + 100_000 * args.reseed)  # dex-net's out-of-grid surface draw
                dex_cache[oid] = eu.load_dexnet_model(os.path.join(root, "models", "%03d" % oid, "textured"))
            dexmodels.append(dex_cache[oid])
            poses.append(pose)
            ids.append(oid)
        align = np.load(os.path.join(sd, "cam0_wrt_table.npy"))
        camera_pose = np.load(os.path.join(sd, "camera_poses.npy"))[0]
        table = eu.transform_points(table0, np.linalg.inv(np.matmul(align, camera_pose)))
        gg = GraspGroup().from_npy(os.path.join(args.out, "dump", "scene_%04d" % s, CAMERA, "0000.npy"))
        arr = gg.grasp_group_array
        arr[arr[:, 1] < 0, 1] = 0
        arr[arr[:, 1] > 0.1, 1] = 0.1
        gg.grasp_group_array = arr

        # Each grasp on its own: assignment, collision / emptiness, force closure.
        model_trans = [eu.transform_points(m, p) for m, p in zip(models, poses)]
        seg = np.concatenate([i * np.ones(len(m), dtype=np.int32) for i, m in enumerate(model_trans)])
        scene_pts = np.concatenate(model_trans, axis=0)
        owner = seg[eu.compute_closest_points(arr[:, 13:16], scene_pts)]
        scene_with_table = np.concatenate([scene_pts, table])
        each = [None] * len(arr)
        only = None
        if args.reseed:
            first = json.load(open(os.path.join(args.out, "official", "scene_%04d.json" % s)))["each"]
            only = {o["row"] for o in first if o and o["out_of_grid"]}
        for i in range(len(models)):
            rows = np.nonzero(owner == i)[0]
            if len(rows) == 0:
                continue
            grasp_list = [arr[rows] if j == i else np.zeros((0, 17)) for j in range(len(models))]
            coll, empty, dex = eu.collision_detection(grasp_list, model_trans, dexmodels, poses, scene_with_table, outlier=0.05, return_dexgrasps=True)
            hits = contacts_of(arr[rows], model_trans, i, table)
            for n, r in enumerate(rows):
                if only is not None and r not in only:
                    continue
                flag["out_of_grid"] = False
                contacts = None
                if coll[i][n] or dex[i][n] is None:
                    score = -1.0
                else:
                    # As grasp_quality closes them (memoised: no extra work).
                    found, _ = dex[i][n].close_fingers(dexmodels[i], check_approach=fc_config[1.2].check_approach)
                    contacts = bool(found)
                    score = float(eu.get_grasp_score(dex[i][n], dexmodels[i], fc_list, fc_config))
                each[r] = {
                    "row": int(r),
                    "object_id": int(ids[i]),
                    "score": score,
                    "collision": bool(coll[i][n]),
                    "empty": bool(empty[i][n]),
                    "contacts": contacts,
                    "out_of_grid": flag["out_of_grid"],
                    "collides_with": hits[n],
                }

        if args.reseed:
            tmp = os.path.join(args.out, target, "scene_%04d.json.tmp" % s)
            with open(tmp, "w") as fh:
                json.dump({"each": each}, fh)
            os.replace(tmp, tmp[:-4])
            print("frame %d (%d/%d): %d out-of-grid grasps rescored" % (s, count + 1, len(todo), len(only)), flush=True)
            continue
        # The frame as eval_scene scores it.
        np.random.seed(0)
        grasp_list, score_list, _ = eu.eval_grasp(gg, models, dexmodels, poses, config, table=table, voxel_size=0.008, TOP_K=50)
        kept = [g for g in grasp_list if len(g)]
        scores = [sc for sc in score_list if len(sc)]
        kept = np.concatenate(kept) if kept else np.zeros((0, 17))
        scores = np.concatenate(scores) if scores else np.zeros(0)
        # eval_scene's ranking and precision loop, verbatim in effect.
        acc = np.zeros((50, 6))
        if len(kept):
            ranked = scores[np.argsort(-kept[:, 0])]
            for m, mu in enumerate([0.2, 0.4, 0.6, 0.8, 1.0, 1.2]):
                for k in range(50):
                    top = ranked if k + 1 > len(ranked) else ranked[0 : k + 1]
                    acc[k, m] = np.sum(((top <= mu) & (top > 0)).astype(int)) / (k + 1)
        result = {
            "each": each,
            "protocol": {
                "kept": kept.tolist(),
                "scores": scores.tolist(),
                "ap": 100 * float(acc.mean()),
                "ap_0.8": 100 * float(acc[:, 3].mean()),
                "ap_0.4": 100 * float(acc[:, 1].mean()),
            },
        }
        tmp = os.path.join(args.out, target, "scene_%04d.json.tmp" % s)
        with open(tmp, "w") as fh:
            json.dump(result, fh)
        os.replace(tmp, tmp[:-4])
        print("frame %d (%d/%d): %d grasps, AP %.3f" % (s, count + 1, len(todo), len(arr), result["protocol"]["ap"]), flush=True)


def contacts_of(grasps, model_trans, target, table):
    """What each grasp's fingers or palm touch: 'table', object indices, as the official masks do."""
    sources = [("table", table)] + [("object %d" % j, m) for j, m in enumerate(model_trans)]
    model = model_trans[target]
    lo, hi = model.min(axis=0) - 0.05, model.max(axis=0) + 0.05
    out = [[] for _ in grasps]
    for name, pts in sources:
        pts = pts[np.all((pts > lo) & (pts < hi), axis=1)]
        if len(pts) == 0:
            continue
        for n, g in enumerate(grasps):
            R = g[4:13].reshape(3, 3)
            p = (pts - g[13:16]) @ R
            w, d = g[1], g[3]
            zin = (p[:, 2] > -0.01) & (p[:, 2] < 0.01)
            xin = (p[:, 0] > -0.02) & (p[:, 0] < d)
            left = zin & xin & (p[:, 1] > -(w / 2 + 0.01)) & (p[:, 1] < -w / 2)
            right = zin & xin & (p[:, 1] < w / 2 + 0.01) & (p[:, 1] > w / 2)
            palm = zin & (p[:, 0] > -0.03) & (p[:, 0] < -0.02) & (p[:, 1] > -(w / 2 + 0.01)) & (p[:, 1] < w / 2 + 0.01)
            if np.any(left | right | palm):
                out[n].append(name)
    return out


def cause(o, m):
    """Why mmgrasp's judgement m differs from the official o."""
    if o["object_id"] != m["object_id"]:
        return "assignment"
    if o["empty"] != m["empty"]:
        return "emptiness"
    if o["collision"] != m["collision"]:
        return "collision with " + (", ".join(o["collides_with"]) or "nothing (official)")
    if o["out_of_grid"]:
        return "out-of-grid SDF lookup"
    if (o["score"] < 0) != (m["score"] < 0) and o.get("contacts") is False:
        return "contact"
    return "force-closure angle"


def cmd_compare(args):
    out = args.out
    frames = json.load(open(os.path.join(out, "make.json")))["frames"]
    each = {}
    for line in open(os.path.join(out, "each.jsonl")):
        g = json.loads(line)
        each[(g["scene"], g["row"])] = g
    protocol = {}
    if os.path.exists(os.path.join(out, "protocol.jsonl")):
        for line in open(os.path.join(out, "protocol.jsonl")):
            g = json.loads(line)
            protocol.setdefault(g["scene"], []).append(g)
    frame_ap = {}
    if os.path.exists(os.path.join(out, "protocol.json")):
        for s in json.load(open(os.path.join(out, "protocol.json")))["scenes"]:
            frame_ap[s["scene"]] = s["frames"][0]
    n, bad, kinds_count, causes = 0, [], {}, {}
    oog = 0
    oog_rows, oog_differ, oog_self, oog_reseeded, oog_stable = set(), 0, 0, 0, 0
    reseeded = {}
    rdir = os.path.join(out, "official-reseed-1")
    if os.path.isdir(rdir):
        for name in os.listdir(rdir):
            if name.endswith(".json"):
                reseeded[int(name[6:10])] = json.load(open(os.path.join(rdir, name)))["each"]
    row_of = {}
    for (sc, row), g in each.items():
        row_of[(sc, tuple(g["grasp"]))] = row
    frame_bad, frame_oog = [], []
    compared_frames = 0
    for s in range(frames):
        path = os.path.join(out, "official", "scene_%04d.json" % s)
        if not os.path.exists(path):
            continue
        compared_frames += 1
        off = json.load(open(path))
        kinds = json.load(open(os.path.join(out, "cases", "scene_%04d.json" % s)))["kinds"]
        for o in off["each"]:
            if o is None:
                continue
            m = each.get((s, o["row"]))
            n += 1
            kind = kinds[o["row"]]
            kinds_count.setdefault(kind, [0, 0])
            kinds_count[kind][0] += 1
            if o["out_of_grid"]:
                oog += 1
            same = m is not None and m["object_id"] == o["object_id"] and m["score"] == o["score"] and m["collision"] == o["collision"] and m["empty"] == o["empty"]
            if o["out_of_grid"]:
                # Decided by dex-net's random surface draw only if another seed changes the result.
                again = reseeded.get(s, [None] * (o["row"] + 1))[o["row"]]
                if again is None:
                    oog_rows.add((s, o["row"]))
                    oog_differ += not same
                    continue
                oog_reseeded += 1
                if again["score"] != o["score"]:
                    oog_rows.add((s, o["row"]))
                    oog_self += 1
                    oog_differ += not same
                    continue
                oog_stable += 1
            if not same:
                c = "missing in mmgrasp" if m is None else cause(o, m)
                causes[c] = causes.get(c, 0) + 1
                kinds_count[kind][1] += 1
                bad.append({"scene": s, "row": o["row"], "kind": kind, "cause": c, "official": o, "mmgrasp": m})
        # The protocol: kept grasps (as a multiset of rows with scores) and frame AP.
        p = off["protocol"]
        ours = sorted((tuple(g["grasp"]), g["score"]) for g in protocol.get(s, []))
        theirs = sorted((tuple(k), sc) for k, sc in zip(p["kept"], p["scores"]))
        if protocol and ours != theirs:
            differing = {g for g, _ in set(ours) ^ set(theirs)}
            if all((s, row_of.get((s, g))) in oog_rows for g in differing):
                frame_oog.append(s)
            else:
                frame_bad.append({"scene": s, "why": "kept grasps or their scores differ", "official": len(theirs), "mmgrasp": len(ours)})
        elif s in frame_ap and any(abs(frame_ap[s][key] - p[key]) > 1e-9 for key in ("ap", "ap_0.8", "ap_0.4")):
            frame_bad.append({"scene": s, "why": "frame AP differs", "official": p["ap"], "mmgrasp": frame_ap[s]["ap"]})
    report = {
        "frames": compared_frames,
        "grasps": n,
        "disagreements": len(bad),
        "causes": causes,
        "per_kind": {k: {"grasps": v[0], "disagreements": v[1]} for k, v in sorted(kinds_count.items())},
        "out_of_grid": {
            "grasps": oog,
            "differ_from_mmgrasp": oog_differ,
            "rescored_with_another_seed": oog_reseeded,
            "official_differs_from_itself": oog_self,
            "official_stable_so_compared": oog_stable,
            "frames_differing_only_there": frame_oog,
        },
        "frame_disagreements": frame_bad,
        "details": bad,
    }
    with open(os.path.join(out, "report.json"), "w") as fh:
        json.dump(report, fh, indent=1)
    print("%d frames, %d grasps judged one by one; %d read an SDF outside its grid in the official tool," % (compared_frames, n, oog))
    print("  %d of them rescored with another seed of dex-net's draw: %d gave the same result (compared), %d another" % (oog_reseeded, oog_stable, oog_self))
    print("%d disagreements on the %d grasps whose official result does not hang on the draw" % (len(bad), n - len(oog_rows)))
    for c, k in sorted(causes.items(), key=lambda x: -x[1]):
        print("  %5d  %s" % (k, c))
    print("per kind:", ", ".join("%s %d/%d" % (k, v[1], v[0]) for k, v in sorted(kinds_count.items())))
    print("grasps left out (official result changes with the draw, or not rescored): %d, of which %d differ from mmgrasp" % (len(oog_rows), oog_differ))
    print("frames whose protocol result (kept grasps, scores, AP) differs: %d (and %d only through out-of-grid grasps)" % (len(frame_bad), len(frame_oog)))
    for b in bad[: args.show]:
        print(json.dumps(b))
    return 0 if not bad and not frame_bad else 1


def cmd_fixtures(args):
    """Copies frames of analytic objects with their official results into a small test fixture: the
    grasps whose official score did not depend on dex-net's random out-of-grid draw, and each frame's
    AP where none of its kept grasps did."""
    out, to = args.out, args.to
    report = json.load(open(os.path.join(out, "report.json")))
    # Frames with an open disagreement stay out of the fixture (CI checks what agrees).
    skip = {b["scene"] for b in report["details"]} | {b["scene"] for b in report["frame_disagreements"]}
    if skip:
        print("leaving out frames with disagreements: %s" % sorted(skip))
    frames = json.load(open(os.path.join(out, "make.json")))["frames"]
    # Grasps whose official result does not hang on dex-net's draw: in-grid, or the same under a
    # second seed (official-reseed-1).
    stable, stable_frames = set(), set()
    for s in range(frames):
        path = os.path.join(out, "official", "scene_%04d.json" % s)
        again_path = os.path.join(out, "official-reseed-1", "scene_%04d.json" % s)
        if not os.path.exists(path) or not os.path.exists(again_path):
            continue
        stable_frames.add((s, None))
        again = json.load(open(again_path))["each"]
        for o in json.load(open(path))["each"]:
            if o and (not o["out_of_grid"] or again[o["row"]]["score"] == o["score"]):
                stable.add((s, o["row"]))
    if os.path.exists(to):
        shutil.rmtree(to)
    chosen, cases, used = [], 0, set()
    for s in range(frames):
        path = os.path.join(out, "official", "scene_%04d.json" % s)
        meta = json.load(open(os.path.join(out, "cases", "scene_%04d.json" % s)))
        if not os.path.exists(path) or meta["source"] != "analytic" or s in skip:
            continue
        off = json.load(open(path))
        ids = {o["object_id"] for o in off["each"] if o}
        if len(used | ids) > args.max_objects or (s, None) not in stable_frames:
            continue
        chosen.append(s)
        used |= ids
        cases += sum(1 for o in off["each"] if o and (s, o["row"]) in stable)
        if cases >= args.cases:
            break
    os.makedirs(os.path.join(to, "root", "models"))
    for oid in sorted(used):
        shutil.copytree(os.path.join(out, "root", "models", "%03d" % oid), os.path.join(to, "root", "models", "%03d" % oid))
    expected = []
    for new, s in enumerate(chosen):
        shutil.copytree(os.path.join(out, "root", "scenes", "scene_%04d" % s), os.path.join(to, "root", "scenes", "scene_%04d" % new))
        os.makedirs(os.path.join(to, "dump", "scene_%04d" % new, CAMERA))
        shutil.copy(os.path.join(out, "dump", "scene_%04d" % s, CAMERA, "0000.npy"), os.path.join(to, "dump", "scene_%04d" % new, CAMERA, "0000.npy"))
        off = json.load(open(os.path.join(out, "official", "scene_%04d.json" % s)))
        kinds = json.load(open(os.path.join(out, "cases", "scene_%04d.json" % s)))["kinds"]
        for o in off["each"]:
            # Grasps whose result hangs on dex-net's unseeded draw are not fixtures.
            if o and (s, o["row"]) in stable:
                expected.append({"scene": new, "row": o["row"], "kind": kinds[o["row"]], "object_id": o["object_id"], "score": o["score"], "collision": o["collision"], "empty": o["empty"], "collides_with": o["collides_with"]})
        p = off["protocol"]
        rows = np.load(os.path.join(out, "dump", "scene_%04d" % s, CAMERA, "0000.npy"))
        rows[:, 1] = np.clip(rows[:, 1], 0.0, 0.1)
        row_of = {tuple(r): i for i, r in enumerate(rows.tolist())}
        if all((s, row_of.get(tuple(k))) in stable for k in p["kept"]):
            expected.append({"scene": new, "protocol": {"ap": p["ap"], "ap_0.8": p["ap_0.8"], "ap_0.4": p["ap_0.4"], "kept": len(p["kept"])}})
    with open(os.path.join(to, "official.jsonl"), "w") as fh:
        for e in expected:
            fh.write(json.dumps(e) + "\n")
    print("%d frames, %d grasps, objects %s -> %s" % (len(chosen), cases, sorted(used), to))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("make")
    m.add_argument("--out", required=True)
    m.add_argument("--frames", type=int, default=200)
    m.add_argument("--grasps", type=int, default=100, help="grasps per frame before the NMS copies")
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--bench", help="a benchmark root whose frames are added")
    m.add_argument("--bench-frames", type=int, default=50)
    o = sub.add_parser("official")
    o.add_argument("--out", required=True)
    o.add_argument("--shard", type=int, nargs=2, metavar=("K", "N"), help="only frames s with s %% N == K")
    o.add_argument("--reseed", type=int, default=0, help="rescore the out-of-grid grasps with another seed")
    c = sub.add_parser("compare")
    c.add_argument("--out", required=True)
    c.add_argument("--show", type=int, default=10)
    f = sub.add_parser("fixtures")
    f.add_argument("--out", required=True)
    f.add_argument("--to", required=True)
    f.add_argument("--cases", type=int, default=400)
    f.add_argument("--max-objects", type=int, default=8)
    args = ap.parse_args()
    sys.exit({"make": cmd_make, "official": cmd_official, "compare": cmd_compare, "fixtures": cmd_fixtures}[args.cmd](args) or 0)


if __name__ == "__main__":
    main()
