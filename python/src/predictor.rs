//! `mmgrasp.Predictor`: the models loaded once, predictions from numpy arrays.

use std::path::PathBuf;

use mmgrasp::data::image::LabelImage;
use mmgrasp::geometry::approach_cone::DEFAULT_MAX_APPROACH_DEG;
use mmgrasp::geometry::gripper_spec::GripperSpec;
use mmgrasp::sensor::camera::IntrinsicMatrix;
use mmgrasp::sensor::config::{parse_config, read_config};
use mmgrasp::sensor::rgbd::RgbdImages;
use mmgrasp::sensor::{BaseFromCamera, CameraFile, Frame, NonFinite, Workspace};
use mmgrasp::service::{PredictRequest, Scene, DEFAULT_TOP_K};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString};

use crate::arrays;
use crate::errors::{self, invalid};
use crate::result::GraspResult;

/// Metres per reading of an integer depth image when `depth_scale` is not given (millimetres:
/// RealSense D4xx, GraspNet-1Billion).
const DEFAULT_DEPTH_SCALE_M: f64 = 0.001;

/// The models (geometric branch now, the semantic pipeline at the first instruction), loaded
/// once and shared by any number of Python threads.
#[pyclass(frozen, module = "mmgrasp")]
pub struct Predictor {
    inner: mmgrasp::service::Predictor,
    gripper: GripperSpec,
}

/// What a prediction needs besides its scene: the keyword arguments of `predict` and
/// `predict_rgbd`.
struct Options {
    instruction: Option<String>,
    top: usize,
    workspace: Option<Workspace>,
    base_from_camera: Option<BaseFromCamera>,
    frame: Frame,
    non_finite: NonFinite,
    collision_filter: bool,
    max_approach_deg: f64,
    num_points: Option<usize>,
    seed: u64,
    segmentation: Option<LabelImage>,
    per_object: Option<usize>,
}

/// A workspace box: the CLI's text (`"x0,y0,z0,x1,y1,z1"`, `"base:..."` for the base frame) or six
/// numbers (camera frame).
fn workspace(obj: &Bound<'_, PyAny>) -> PyResult<Workspace> {
    let text = match obj.cast::<PyString>() {
        Ok(s) => s.to_string(),
        Err(_) => {
            let v: Vec<f64> = obj.extract().map_err(|_| {
                invalid(
                    "workspace",
                    "give \"x0,y0,z0,x1,y1,z1\" (\"base:...\" in the base frame) or six numbers",
                )
            })?;
            v.iter().map(f64::to_string).collect::<Vec<_>>().join(",")
        }
    };
    Workspace::parse(&text).map_err(errors::sensor)
}

/// A gripper: a TOML / JSON file as `mmgrasp predict --gripper` reads, or a dict of its fields.
fn gripper(obj: &Bound<'_, PyAny>) -> PyResult<GripperSpec> {
    let spec: GripperSpec = if let Ok(d) = obj.cast::<PyDict>() {
        let json: String = obj
            .py()
            .import("json")?
            .call_method1("dumps", (d,))?
            .extract()?;
        parse_config("gripper.json", &json).map_err(errors::sensor)?
    } else {
        let path: PathBuf = obj.extract().map_err(|_| {
            invalid(
                "gripper",
                "give a gripper file's path or a dict of its fields",
            )
        })?;
        read_config(&path).map_err(errors::sensor)?
    };
    spec.check().map_err(|m| invalid("gripper", m))?;
    Ok(spec)
}

impl Options {
    #[allow(clippy::too_many_arguments)] // Python's keyword arguments, one each
    fn new(
        instruction: Option<String>,
        top: usize,
        workspace_obj: Option<&Bound<'_, PyAny>>,
        base_from_camera: Option<&Bound<'_, PyAny>>,
        frame: &str,
        drop_non_finite: bool,
        collision_filter: bool,
        max_approach_deg: f64,
        num_points: Option<usize>,
        seed: u64,
    ) -> PyResult<Self> {
        let frame = match frame {
            "camera" => Frame::Camera,
            "base" => Frame::Base,
            other => {
                return Err(invalid(
                    "frame",
                    format!("{other:?}: expected \"camera\" or \"base\""),
                ))
            }
        };
        let base_from_camera = base_from_camera
            .map(|m| {
                let rows = arrays::matrix::<4, 4>(m, "base_from_camera")?;
                BaseFromCamera::from_rows("base_from_camera", &rows).map_err(errors::sensor)
            })
            .transpose()?;
        Ok(Self {
            instruction,
            top,
            workspace: workspace_obj.map(workspace).transpose()?,
            base_from_camera,
            frame,
            non_finite: if drop_non_finite {
                NonFinite::Drop
            } else {
                NonFinite::Reject
            },
            collision_filter,
            max_approach_deg,
            num_points,
            seed,
            segmentation: None,
            per_object: None,
        })
    }
}

impl Predictor {
    /// Runs one request with the GIL released.
    fn run(&self, py: Python<'_>, scene: Scene, o: Options) -> PyResult<GraspResult> {
        let mut req = PredictRequest::new(scene);
        req.instruction = o.instruction;
        req.top_k = o.top;
        req.workspace = o.workspace;
        req.base_from_camera = o.base_from_camera;
        req.frame = o.frame;
        req.gripper = self.gripper;
        req.non_finite = o.non_finite;
        req.collision_filter = o.collision_filter;
        req.max_approach_deg = o.max_approach_deg;
        req.points = o.num_points;
        req.seed = o.seed;
        req.segmentation = o.segmentation;
        req.per_object = o.per_object;
        let prediction = py
            .detach(|| self.inner.predict(&req))
            .map_err(errors::service)?;
        GraspResult::new(py, prediction)
    }
}

#[pymethods]
impl Predictor {
    /// Loads the geometric branch (`model`: a `mmgrasp train` folder; None: the built-in one)
    /// and notes where the instruction policy is (`policy`: a Stage-2 folder; None: built in).
    /// `gripper`: a gripper file (TOML / JSON) or a dict of its fields (None: GraspNet's).
    #[new]
    #[pyo3(signature = (model=None, policy=None, gripper=None))]
    fn new(
        py: Python<'_>,
        model: Option<PathBuf>,
        policy: Option<PathBuf>,
        gripper: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        let gripper = gripper.map(self::gripper).transpose()?.unwrap_or_default();
        for (name, dir) in [("model", &model), ("policy", &policy)] {
            if let Some(d) = dir.as_ref().filter(|d| !d.exists()) {
                return Err(pyo3::exceptions::PyFileNotFoundError::new_err(format!(
                    "{name}: {} does not exist",
                    d.display()
                )));
            }
        }
        let inner = py
            .detach(|| mmgrasp::service::Predictor::load(model, policy))
            .map_err(errors::any)?;
        Ok(Self { inner, gripper })
    }

    /// Where the geometric branch came from.
    #[getter]
    fn source(&self) -> String {
        self.inner.source().to_string()
    }

    /// Whether instructions can be followed: "loaded", "not loaded yet" or "missing" (run
    /// `bash scripts/setup.sh`).
    #[getter]
    fn instruction_models(&self) -> &'static str {
        self.inner.instruction_models()
    }

    /// Grasps for a point cloud: `points` (N, 3) float metres in the camera frame (OpenCV axes),
    /// `colors` (N, 3) uint8 or float 0-1. See the package docstring for the keywords.
    #[pyo3(signature = (points, colors=None, *, instruction=None, top=DEFAULT_TOP_K, workspace=None,
        base_from_camera=None, frame="camera", drop_non_finite=false, collision_filter=true,
        max_approach_deg=DEFAULT_MAX_APPROACH_DEG, num_points=None, seed=0))]
    #[allow(clippy::too_many_arguments)] // Python's keyword arguments, one each
    fn predict(
        &self,
        py: Python<'_>,
        points: &Bound<'_, PyAny>,
        colors: Option<&Bound<'_, PyAny>>,
        instruction: Option<String>,
        top: usize,
        workspace: Option<&Bound<'_, PyAny>>,
        base_from_camera: Option<&Bound<'_, PyAny>>,
        frame: &str,
        drop_non_finite: bool,
        collision_filter: bool,
        max_approach_deg: f64,
        num_points: Option<usize>,
        seed: u64,
    ) -> PyResult<GraspResult> {
        let scene = Scene::Cloud(arrays::cloud(points, colors)?);
        let o = Options::new(
            instruction,
            top,
            workspace,
            base_from_camera,
            frame,
            drop_non_finite,
            collision_filter,
            max_approach_deg,
            num_points,
            seed,
        )?;
        self.run(py, scene, o)
    }

    /// Grasps for an RGB-D frame: `depth` (H, W) uint16 in units of `depth_scale` metres
    /// (default 0.001) or float metres; `K` the 3x3 intrinsics; `rgb` (H, W, 3) uint8 registered
    /// to the depth (needed for an instruction); `mask` (H, W), non-zero where grasps may be;
    /// `segmentation` (H, W) integer labels (0 = background): each grasp's object in
    /// `GraspResult.segments`, and with `per_object` at most that many grasps per object.
    #[pyo3(signature = (depth, K, rgb=None, *, depth_scale=None, mask=None, segmentation=None,
        per_object=None, min_depth=None,
        max_depth=None, instruction=None, top=DEFAULT_TOP_K, workspace=None, base_from_camera=None,
        frame="camera", collision_filter=true, max_approach_deg=DEFAULT_MAX_APPROACH_DEG,
        num_points=None, seed=0))]
    #[allow(clippy::too_many_arguments, non_snake_case)] // Python's keyword arguments; K as in the literature
    fn predict_rgbd(
        &self,
        py: Python<'_>,
        depth: &Bound<'_, PyAny>,
        K: &Bound<'_, PyAny>,
        rgb: Option<&Bound<'_, PyAny>>,
        depth_scale: Option<f64>,
        mask: Option<&Bound<'_, PyAny>>,
        segmentation: Option<&Bound<'_, PyAny>>,
        per_object: Option<usize>,
        min_depth: Option<f64>,
        max_depth: Option<f64>,
        instruction: Option<String>,
        top: usize,
        workspace: Option<&Bound<'_, PyAny>>,
        base_from_camera: Option<&Bound<'_, PyAny>>,
        frame: &str,
        collision_filter: bool,
        max_approach_deg: f64,
        num_points: Option<usize>,
        seed: u64,
    ) -> PyResult<GraspResult> {
        let (depth, depth_unit_m) = arrays::depth(depth)?;
        if depth_unit_m.is_some() && depth_scale.is_some() {
            return Err(invalid(
                "depth_scale",
                "float depth is read as metres: depth_scale is for integer depth images",
            ));
        }
        let mut o = Options::new(
            instruction,
            top,
            workspace,
            base_from_camera,
            frame,
            false,
            collision_filter,
            max_approach_deg,
            num_points,
            seed,
        )?;
        o.segmentation = segmentation.map(arrays::segmentation).transpose()?;
        o.per_object = per_object;
        let camera = CameraFile {
            width: depth.width,
            height: depth.height,
            fx: None,
            fy: None,
            cx: None,
            cy: None,
            k: Some(IntrinsicMatrix::Rows(arrays::matrix::<3, 3>(K, "K")?)),
            depth_scale: Some(
                depth_unit_m
                    .or(depth_scale)
                    .unwrap_or(DEFAULT_DEPTH_SCALE_M),
            ),
            factor_depth: None,
            distortion: Vec::new(),
            model: None,
            min_depth_m: min_depth,
            max_depth_m: max_depth,
            base_from_camera: None,
        }
        .check("K")
        .map_err(errors::sensor)?;
        let images = RgbdImages::new(
            depth,
            rgb.map(arrays::rgb).transpose()?,
            mask.map(arrays::mask).transpose()?,
            depth_unit_m,
        )
        .map_err(errors::sensor)?;
        self.run(py, Scene::Rgbd { images, camera }, o)
    }

    fn __repr__(&self) -> String {
        format!("Predictor(model={:?})", self.inner.source())
    }
}
