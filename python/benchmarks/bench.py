"""Benchmarks of the Python package; prints a markdown table (docs/python.md).

    python python/benchmarks/bench.py predict [--runs 10]
        Python `Predictor.predict_rgbd` on docs/sample against the Rust call inside it
        (`GraspResult.elapsed_ms`, timed by the Rust service): the binding's overhead.
    python python/benchmarks/bench.py eval --root BENCH --dump DUMP [--scene 100] [--frames 8]
        `mmgrasp.GraspNetEval.eval_scene` against graspnetAPI's on the same dump (needs graspnetAPI in
        the same environment: scripts/reference/differential.sh makes one). graspnetAPI's loop runs
        over 256 frames whatever the scene has; it is limited to --frames here by shadowing `range` in
        its module. Both must give the same precision matrices; the script checks they do.
"""

import argparse
import pathlib
import statistics
import time

import numpy as np

import mmgrasp

SAMPLE = pathlib.Path(__file__).resolve().parents[2] / "docs" / "sample"


def bench_predict(runs):
    cam = mmgrasp.read_camera(SAMPLE / "camera.toml")
    depth, rgb = mmgrasp.read_depth(SAMPLE / "depth.png"), mmgrasp.read_rgb(SAMPLE / "rgb.png")
    predictor = mmgrasp.Predictor()
    walls, inner = [], []
    for i in range(runs + 1):
        t = time.perf_counter()
        r = predictor.predict_rgbd(depth, cam["K"], rgb, depth_scale=cam["depth_scale"])
        wall = 1e3 * (time.perf_counter() - t)
        if i > 0:  # the first call warms the caches
            walls.append(wall)
            inner.append(r.elapsed_ms)
    w, n = statistics.median(walls), statistics.median(inner)
    print(f"| Python `predict_rgbd` on docs/sample (median of {runs}) | {w:.1f} ms |")
    print(f"| the Rust call inside it (`elapsed_ms`) | {n:.1f} ms |")
    print(f"| binding overhead | {w - n:.2f} ms ({100 * (w - n) / n:.2f} %) |")


def bench_eval(root, dump, scene, frames):
    import builtins

    import graspnetAPI.graspnet_eval as official_module
    from graspnetAPI import GraspNetEval as Official

    # Only the one-argument `range(256)` of the frame loop is capped; range(0, TOP_K) etc. are untouched.
    official_module.range = lambda *a: builtins.range(min(a[0], frames)) if len(a) == 1 else builtins.range(*a)
    t = time.perf_counter()
    theirs = Official(root, "realsense", split="test").eval_scene(scene, dump)
    t_official = time.perf_counter() - t
    t = time.perf_counter()
    ours = mmgrasp.GraspNetEval(root, "realsense", split="test").eval_scene(scene, dump)
    t_ours = time.perf_counter() - t
    print()
    same = len(ours) == len(theirs) and all(np.array_equal(a, b) for a, b in zip(ours, theirs))
    print(f"| graspnetAPI `eval_scene({scene})`, {frames} frames | {t_official:.2f} s ({1e3 * t_official / frames:.0f} ms a frame) |")
    print(f"| `mmgrasp.GraspNetEval.eval_scene({scene})` | {t_ours:.3f} s ({1e3 * t_ours / frames:.1f} ms a frame) |")
    print(f"| ratio | {t_official / t_ours:.0f}x; precision matrices identical: {same} |")
    assert same, "the evaluators disagree"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    p = sub.add_parser("predict")
    p.add_argument("--runs", type=int, default=10)
    e = sub.add_parser("eval")
    e.add_argument("--root", required=True)
    e.add_argument("--dump", required=True)
    e.add_argument("--scene", type=int, default=100)
    e.add_argument("--frames", type=int, default=8)
    a = ap.parse_args()
    print("| what | time |\n|---|---|")
    if a.what == "predict":
        bench_predict(a.runs)
    else:
        bench_eval(a.root, a.dump, a.scene, a.frames)


if __name__ == "__main__":
    main()
