"""A drop-in for graspnetAPI's ``GraspNetEval``, backed by mmgrasp's Rust evaluator.

Change one import::

    # from graspnetAPI import GraspNetEval
    from mmgrasp import GraspNetEval

    ge = GraspNetEval(root="/data/graspnet", camera="realsense", split="test")
    res, ap = ge.eval_seen(dump_folder="dump", proc=2)

The methods, arguments and return shapes are graspnetAPI 1.2.11's, and so are the numbers: the
evaluator reproduces the official one grasp by grasp (``crates/eval/tests/oracle.rs`` against the
official outputs, ``scripts/reference/differential.sh``: 28 600 grasps, no disagreement). What differs:

- speed (no Python loops, scenes and frames in parallel; ``proc`` is not needed: the threads are
  ``RAYON_NUM_THREADS``, all cores by default);
- a scene's frame count comes from its ``camera_poses.npy`` (256 in GraspNet-1Billion), so smaller
  datasets in the same layout (mmgrasp's synthetic benchmark) evaluate too;
- a missing prediction file scores zero with a warning, where graspnetAPI stops with an error;
- ``vis=True`` is not offered (draw ``GraspResult.gripper_meshes`` instead), and ``TOP_K`` and
  ``max_width`` must be the protocol's 50 and 0.1.
"""

import os
import warnings

import numpy as np

from . import _native

SPLITS = ("all", "train", "test", "test_seen", "test_similar", "test_novel")
SEEN, SIMILAR, NOVEL = range(100, 130), range(130, 160), range(160, 190)
OFFICIAL_MAX_WIDTH = 0.1


class GraspNetEval:
    """graspnetAPI's evaluator: AP of a dump folder (``scene_%04d/<camera>/%04d.npy``, each an
    (N, 17) GraspNet array) on the dataset at ``root``."""

    def __init__(self, root, camera, split="test"):
        if camera not in ("realsense", "kinect"):
            raise ValueError(f"camera: {camera!r}: expected 'realsense' or 'kinect'")
        if split not in SPLITS:
            raise ValueError(f"split: {split!r}: expected one of {', '.join(SPLITS)}")
        if not os.path.isdir(root):
            raise FileNotFoundError(f"root: {root} is not a folder")
        self.root, self.camera, self.split = root, camera, split

    def _scenes(self, scene_ids, dump_folder, judged=False):
        if not os.path.isdir(dump_folder):
            raise FileNotFoundError(f"dump_folder: {dump_folder} is not a folder")
        out = _native.eval_scenes(self.root, self.camera, dump_folder, list(scene_ids), judged=judged)
        for scene_id, (_, missing, _) in zip(scene_ids, out):
            if missing:
                warnings.warn(f"scene {scene_id}: {missing} frames have no prediction file (scored 0)")
        return out

    def eval_scene(self, scene_id, dump_folder, TOP_K=50, return_list=False, vis=False, max_width=0.1):
        """Precision@k of each frame of one scene: a list of (50, 6) arrays (rows k = 1..50,
        columns friction 0.2..1.2); with ``return_list`` also, per frame, the grasps it kept (sorted by
        score), their friction scores and collision flags (``[]`` for a frame with none)."""
        if TOP_K != _native.EVAL_TOP_K:
            raise ValueError(f"TOP_K: {TOP_K}: the protocol's is {_native.EVAL_TOP_K}")
        if max_width != OFFICIAL_MAX_WIDTH:
            raise ValueError(f"max_width: {max_width}: the protocol's is {OFFICIAL_MAX_WIDTH} m")
        if vis:
            raise NotImplementedError("vis: draw GraspResult.gripper_meshes with Open3D instead")
        acc, _, lists = self._scenes([scene_id], dump_folder, judged=return_list)[0]
        scene_accuracy = list(acc)
        for ann_id, frame in enumerate(scene_accuracy):
            print("\rMean Accuracy for scene:%04d ann:%04d = %.3f" % (scene_id, ann_id, 100.0 * np.mean(frame)), end="", flush=True)
        if not return_list:
            return scene_accuracy
        grasp_list_list, score_list_list, collision_list_list = [], [], []
        for grasps, scores, collisions in lists:
            empty = len(grasps) == 0
            grasp_list_list.append([] if empty else grasps)
            score_list_list.append([] if empty else scores)
            collision_list_list.append([] if empty else collisions)
        return scene_accuracy, grasp_list_list, score_list_list, collision_list_list

    def parallel_eval_scenes(self, scene_ids, dump_folder, proc=2):
        """``eval_scene`` of each scene: a list (one per scene) of lists of (50, 6) arrays."""
        return [list(acc) for acc, _, _ in self._scenes(scene_ids, dump_folder)]

    def _eval_split(self, scene_ids, dump_folder, name):
        res = np.array(self.parallel_eval_scenes(scene_ids, dump_folder))
        ap = np.mean(res)
        print("\nEvaluation Result:\n----------\n{}, AP {}={}".format(self.camera, name, ap))
        return res, ap

    def eval_seen(self, dump_folder, proc=2):
        """Scenes 100-129: ``(res (30, frames, 50, 6), ap)``, ap a fraction (graspnetAPI's)."""
        return self._eval_split(SEEN, dump_folder, "Seen")

    def eval_similar(self, dump_folder, proc=2):
        """Scenes 130-159: ``(res, ap)``."""
        return self._eval_split(SIMILAR, dump_folder, "Similar")

    def eval_novel(self, dump_folder, proc=2):
        """Scenes 160-189: ``(res, ap)``."""
        return self._eval_split(NOVEL, dump_folder, "Novel")

    def eval_all(self, dump_folder, proc=2):
        """Scenes 100-189: ``(res (90, frames, 50, 6), [AP, AP Seen, AP Similar, AP Novel])``."""
        res = np.array(self.parallel_eval_scenes(range(100, 190), dump_folder))
        ap = [np.mean(res), np.mean(res[0:30]), np.mean(res[30:60]), np.mean(res[60:90])]
        print("\nEvaluation Result:\n----------\n{}, AP={}, AP Seen={}, AP Similar={}, AP Novel={}".format(self.camera, *ap))
        return res, ap
