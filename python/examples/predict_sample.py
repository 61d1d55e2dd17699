"""Grasps on the repository's sample frame (docs/sample), printed and drawn with matplotlib.

    python python/examples/predict_sample.py [--instruction "pick up the red mug"] [--out sample-grasps.png]

No GUI is needed (matplotlib's Agg backend). The left panel is mmgrasp's own picture of the answer
(best grasp yellow, the next four blue); the right one draws the gripper meshes of the five best
grasps over the cloud, seen from above, in the robot base frame.
"""

import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import mmgrasp  # noqa: E402

SAMPLE = pathlib.Path(__file__).resolve().parents[2] / "docs" / "sample"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--instruction", default=None)
    ap.add_argument("--out", default="sample-grasps.png")
    args = ap.parse_args()

    cam = mmgrasp.read_camera(SAMPLE / "camera.toml")
    depth, rgb = mmgrasp.read_depth(SAMPLE / "depth.png"), mmgrasp.read_rgb(SAMPLE / "rgb.png")
    predictor = mmgrasp.Predictor()
    result = predictor.predict_rgbd(depth, cam["K"], rgb, depth_scale=cam["depth_scale"], base_from_camera=cam["base_from_camera"],
                                    frame="base", instruction=args.instruction, top=10)
    print(result)
    for w in result.warnings:
        print("warning:", w)
    for i in range(min(5, len(result))):
        x, y, z = result.poses[i, :3, 3]
        print(f"#{i}: score {result.scores[i]:.3f}  width {100 * result.widths[i]:.1f} cm  at ({x:.3f}, {y:.3f}, {z:.3f}) m, base frame")

    # The cloud in the base frame, for the top view.
    d = depth.astype(np.float64) * cam["depth_scale"]
    v, u = np.nonzero(d > 0)
    k, z = cam["K"], d[v, u]
    cam_pts = np.stack([(u - k[0, 2]) * z / k[0, 0], (v - k[1, 2]) * z / k[1, 1], z, np.ones_like(z)], axis=1)
    base_pts = (cam_pts @ cam["base_from_camera"].T)[:, :3]
    table = base_pts[:, 2] > 0.005

    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 5))
    left.imshow(result.picture())
    left.set_title("mmgrasp's picture of the answer")
    left.axis("off")
    right.scatter(base_pts[table, 0], base_pts[table, 1], s=0.2, c=rgb[v, u][table] / 255.0)
    for i in range(min(5, len(result))):
        verts, tris = result.gripper_mesh(i)
        right.add_collection(matplotlib.collections.PolyCollection(verts[tris][:, :, :2], facecolor="gold" if i == 0 else "deepskyblue",
                                                                   edgecolor="none", alpha=0.35))
    right.set_aspect("equal")
    right.set_xlabel("x, m (base frame)")
    right.set_ylabel("y, m")
    right.set_title("five best grippers, seen from above")
    fig.tight_layout()
    fig.savefig(args.out, dpi=100)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
