"""Type stubs of the Rust extension (python/src). Shapes in the docstrings; lengths in metres."""

import os
from typing import Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

DEFAULT_TOP_K: int
DEFAULT_MAX_APPROACH_DEG: float
EVAL_TOP_K: int
__version__: str

PathLike = Union[str, "os.PathLike[str]"]
Workspace = Union[str, Sequence[float]]

class GraspResult:
    """The ranked grasps of one prediction, best first, in ``frame``."""

    @property
    def array(self) -> npt.NDArray[np.float64]:
        """(N, 17) GraspNet layout, as ``mmgrasp predict --out`` writes."""
    @property
    def poses(self) -> npt.NDArray[np.float64]:
        """(N, 4, 4) grasp poses."""
    @property
    def tcp_poses(self) -> npt.NDArray[np.float64]:
        """(N, 4, 4) poses moved back by the gripper's ``tcp_offset_m``."""
    @property
    def widths(self) -> npt.NDArray[np.float64]:
        """(N,) jaw openings, m."""
    @property
    def depths(self) -> npt.NDArray[np.float64]:
        """(N,) finger insertions, m."""
    @property
    def scores(self) -> npt.NDArray[np.float64]:
        """(N,) grasp scores."""
    @property
    def probabilities(self) -> Optional[npt.NDArray[np.float64]]:
        """(N,) the policy's probabilities with an instruction, else None."""
    @property
    def objects(self) -> Optional[npt.NDArray[np.int64]]:
        """(N,) object index of each grasp with an instruction (-1: none), else None."""
    @property
    def segments(self) -> Optional[npt.NDArray[np.int64]]:
        """(N,) segmentation label of each grasp's object with a ``segmentation`` (-1: none), else None."""
    @property
    def frame(self) -> str:
        """"camera" or "base"."""
    @property
    def chosen_object(self) -> Optional[int]: ...
    @property
    def none_probability(self) -> Optional[float]:
        """With an instruction: the object reasoner's probability that no object fits it."""
    @property
    def not_found(self) -> Optional[bool]:
        """With an instruction: True when no object in view fits it (then no grasp is returned)."""
    @property
    def ungraspable(self) -> Optional[bool]:
        """With an instruction: True when the object it most likely means has no candidate grasp (then no grasp is returned)."""
    @property
    def found(self) -> Optional[bool]:
        """With an instruction: whether its object was found and grasped; else None."""
    @property
    def unknown_words(self) -> list[str]: ...
    @property
    def object_box(self) -> Optional[tuple[float, float, float, float]]:
        """The chosen object's image box, px (x0, y0, x1, y1)."""
    @property
    def warnings(self) -> list[str]: ...
    @property
    def dropped(self) -> int: ...
    @property
    def elapsed_ms(self) -> float: ...
    def to_json(self) -> str:
        """The answer as ``mmgrasp predict --json`` writes it."""
    def gripper_mesh(self, i: int) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.uint32]]:
        """Grasp ``i``'s gripper: vertices (32, 3), triangles (48, 3)."""
    def gripper_meshes(self, top: Optional[int] = None) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.uint32]]:
        """The first ``top`` grippers (all: None) as one mesh."""
    def picture(self) -> npt.NDArray[np.uint8]:
        """(H, W, 3) the image with the best grasps drawn."""
    def __len__(self) -> int: ...

class Predictor:
    """The models, loaded once; thread-safe."""

    def __init__(
        self,
        model: Optional[PathLike] = None,
        policy: Optional[PathLike] = None,
        gripper: Union[None, PathLike, dict] = None,
    ) -> None: ...
    @property
    def source(self) -> str: ...
    @property
    def instruction_models(self) -> str: ...
    def predict(
        self,
        points: npt.ArrayLike,
        colors: Optional[npt.ArrayLike] = None,
        *,
        instruction: Optional[str] = None,
        top: int = ...,
        workspace: Optional[Workspace] = None,
        base_from_camera: Optional[npt.ArrayLike] = None,
        frame: str = "camera",
        drop_non_finite: bool = False,
        collision_filter: bool = True,
        max_approach_deg: float = ...,
        num_points: Optional[int] = None,
        seed: int = 0,
    ) -> GraspResult:
        """Grasps for ``points`` (N, 3) float metres, camera frame; ``colors`` (N, 3)."""
    def predict_rgbd(
        self,
        depth: npt.ArrayLike,
        K: npt.ArrayLike,
        rgb: Optional[npt.ArrayLike] = None,
        *,
        depth_scale: Optional[float] = None,
        mask: Optional[npt.ArrayLike] = None,
        segmentation: Optional[npt.ArrayLike] = None,
        per_object: Optional[int] = None,
        min_depth: Optional[float] = None,
        max_depth: Optional[float] = None,
        instruction: Optional[str] = None,
        top: int = ...,
        workspace: Optional[Workspace] = None,
        base_from_camera: Optional[npt.ArrayLike] = None,
        frame: str = "camera",
        collision_filter: bool = True,
        max_approach_deg: float = ...,
        num_points: Optional[int] = None,
        seed: int = 0,
    ) -> GraspResult:
        """Grasps for ``depth`` (H, W) uint16 (x ``depth_scale`` m, default 0.001) or float m."""

def read_cloud(path: PathLike) -> tuple[npt.NDArray[np.float64], Optional[npt.NDArray[np.uint8]]]: ...
def read_depth(path: PathLike) -> npt.NDArray: ...
def read_rgb(path: PathLike) -> npt.NDArray[np.uint8]: ...
def read_camera(path: PathLike) -> dict: ...
def eval_scenes(
    root: PathLike, camera: str, dump: PathLike, scene_ids: Sequence[int], *, judged: bool = False, progress: bool = False
) -> list[tuple[npt.NDArray[np.float64], int, Optional[list]]]: ...
