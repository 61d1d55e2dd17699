"""mmgrasp from Python: numpy in, ranked 6-DoF parallel-jaw grasps out.

>>> import mmgrasp
>>> predictor = mmgrasp.Predictor()                    # the built-in models, loaded once
>>> cam = mmgrasp.read_camera("docs/sample/camera.toml")
>>> result = predictor.predict_rgbd(mmgrasp.read_depth("docs/sample/depth.png"), cam["K"],
...                                 depth_scale=cam["depth_scale"])
>>> result.array.shape[1]                              # GraspNet's 17 columns
17

Frames and units (docs/frames.md): points and poses in metres; the camera frame is OpenCV's (x right,
y down, z forward); a grasp's axes are GraspNet's (x approach, y closing, z height) unless the gripper
file says otherwise; ``frame="base"`` answers in the robot base frame through ``base_from_camera``.

Keywords of ``Predictor.predict`` and ``Predictor.predict_rgbd``:
  instruction       "pick up the red mug": grasps on the object it names (needs RGB and the
                    encoders of ``bash scripts/setup.sh``)
  top               grasps returned (50)
  workspace         "x0,y0,z0,x1,y1,z1" (camera frame; "base:..." in the base frame) or six numbers
  base_from_camera  (4, 4) the camera's pose in the robot base frame
  frame             "camera" or "base"
  drop_non_finite   drop NaN / inf points instead of refusing the cloud (``predict``)
  collision_filter  drop grasps whose gripper meets the cloud (True)
  max_approach_deg  largest angle from straight down into the table found in the cloud
  num_points        points fed to the network (default: the training budget)
  seed              seed of the point sampling: the same seed gives the same grasps

Errors: ``ValueError`` for input that is wrong (the message names the argument and the problem, as
``mmgrasp predict`` does), ``FileNotFoundError`` for missing files and models, ``RuntimeError``
inside the models. The GIL is released while a prediction or an evaluation runs.
"""

from ._native import (
    DEFAULT_MAX_APPROACH_DEG,
    DEFAULT_TOP_K,
    EVAL_TOP_K,
    GraspResult,
    Predictor,
    __version__,
    read_camera,
    read_cloud,
    read_depth,
    read_rgb,
)
from .graspnet_eval import GraspNetEval

__all__ = [
    "DEFAULT_MAX_APPROACH_DEG",
    "DEFAULT_TOP_K",
    "EVAL_TOP_K",
    "GraspNetEval",
    "GraspResult",
    "Predictor",
    "__version__",
    "read_camera",
    "read_cloud",
    "read_depth",
    "read_rgb",
]
