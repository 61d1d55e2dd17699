//! `mmgrasp.GraspResult`: one prediction as numpy arrays (built once, in the answer's frame),
//! the JSON of `mmgrasp predict --json`, gripper meshes and the picture.

use mmgrasp::geometry::gripper_mesh::{gripper_mesh, TriangleMesh};
use mmgrasp::geometry::GraspGroup;
use mmgrasp::service::Prediction;
use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3};
use pyo3::exceptions::{PyIndexError, PyRuntimeError};
use pyo3::prelude::*;

/// The ranked grasps of one prediction, best first.
#[pyclass(frozen, module = "mmgrasp")]
pub struct GraspResult {
    prediction: Prediction,
    /// The grasps in the answer's frame (GraspNet axes).
    grasps: GraspGroup,
    array: Py<PyArray2<f64>>,
    poses: Py<PyArray3<f64>>,
    tcp_poses: Py<PyArray3<f64>>,
    widths: Py<PyArray1<f64>>,
    depths: Py<PyArray1<f64>>,
    scores: Py<PyArray1<f64>>,
}

fn stack_poses(m: impl ExactSizeIterator<Item = [[f64; 4]; 4]>) -> Array3<f64> {
    let n = m.len();
    let flat: Vec<f64> = m.flat_map(|p| p.into_iter().flatten()).collect();
    Array3::from_shape_vec((n, 4, 4), flat).expect("4x4 per grasp")
}

/// A mesh as numpy arrays: vertices (V, 3) float64, triangles (T, 3) uint32.
type MeshArrays<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<u32>>);

fn mesh_arrays<'py>(py: Python<'py>, mesh: &TriangleMesh) -> MeshArrays<'py> {
    let v: Vec<f64> = mesh.vertices.iter().flat_map(|p| [p.x, p.y, p.z]).collect();
    let t: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    (
        Array2::from_shape_vec((mesh.vertices.len(), 3), v)
            .expect("3 per vertex")
            .into_pyarray(py),
        Array2::from_shape_vec((mesh.triangles.len(), 3), t)
            .expect("3 per triangle")
            .into_pyarray(py),
    )
}

impl GraspResult {
    pub fn new(py: Python<'_>, prediction: Prediction) -> PyResult<Self> {
        let grasps = prediction.output_grasps();
        let r = &prediction.report.grasps;
        let column = |f: fn(&mmgrasp::report::GraspOut) -> f64| {
            Array1::from_iter(r.iter().map(f)).into_pyarray(py).unbind()
        };
        Ok(Self {
            array: grasps.to_array().into_pyarray(py).unbind(),
            poses: stack_poses(r.iter().map(|g| g.pose))
                .into_pyarray(py)
                .unbind(),
            tcp_poses: stack_poses(r.iter().map(|g| g.tcp_pose))
                .into_pyarray(py)
                .unbind(),
            widths: column(|g| g.width_m),
            depths: column(|g| g.depth_m),
            scores: column(|g| g.score),
            grasps,
            prediction,
        })
    }
}

#[pymethods]
impl GraspResult {
    /// (N, 17) float64: GraspNet's layout (score, width, height, depth, rotation row-major,
    /// translation, object id), what `mmgrasp predict --out` writes;
    /// `graspnetAPI.GraspGroup(result.array)` takes it as it is. With an instruction the score
    /// column holds the policy's probabilities.
    #[getter]
    fn array(&self, py: Python<'_>) -> Py<PyArray2<f64>> {
        self.array.clone_ref(py)
    }

    /// (N, 4, 4) grasp poses in the answer's frame (`frame`), m: columns approach, closing,
    /// height (or the gripper file's `approach_axis`), origin at the grasp point.
    #[getter]
    fn poses(&self, py: Python<'_>) -> Py<PyArray3<f64>> {
        self.poses.clone_ref(py)
    }

    /// (N, 4, 4) the poses moved back along the approach by the gripper's `tcp_offset_m`: where
    /// the robot's tool centre point goes.
    #[getter]
    fn tcp_poses(&self, py: Python<'_>) -> Py<PyArray3<f64>> {
        self.tcp_poses.clone_ref(py)
    }

    /// (N,) jaw openings, m.
    #[getter]
    fn widths(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        self.widths.clone_ref(py)
    }

    /// (N,) finger insertions along the approach, m.
    #[getter]
    fn depths(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        self.depths.clone_ref(py)
    }

    /// (N,) the geometric branch's grasp scores.
    #[getter]
    fn scores(&self, py: Python<'_>) -> Py<PyArray1<f64>> {
        self.scores.clone_ref(py)
    }

    /// (N,) the policy's probabilities (with an instruction), else None.
    #[getter]
    fn probabilities<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        let g = &self.prediction.report.grasps;
        let p: Option<Vec<f64>> = g.iter().map(|g| g.probability).collect();
        p.filter(|_| self.prediction.report.instruction.is_some())
            .map(|p| p.into_pyarray(py))
    }

    /// (N,) int64 index of each grasp's object among those found (with an instruction; -1:
    /// none), else None.
    #[getter]
    fn objects<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<i64>>> {
        self.prediction.report.instruction.as_ref().map(|_| {
            let r = &self.prediction.report.grasps;
            Array1::from_iter(r.iter().map(|g| g.object.map_or(-1, |o| o as i64))).into_pyarray(py)
        })
    }

    /// (N,) int64 segmentation label of each grasp's object (with a `segmentation`; -1: off every
    /// object), else None.
    #[getter]
    fn segments<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<i64>>> {
        let r = &self.prediction.report.grasps;
        r.iter().any(|g| g.segment.is_some()).then(|| {
            Array1::from_iter(r.iter().map(|g| g.segment.map_or(-1, i64::from))).into_pyarray(py)
        })
    }

    /// "camera" or "base".
    #[getter]
    fn frame(&self) -> &'static str {
        match self.prediction.report.frame {
            mmgrasp::sensor::Frame::Camera => "camera",
            mmgrasp::sensor::Frame::Base => "base",
        }
    }

    /// With an instruction: the index of the object it chose among those found, None when no
    /// object fits (see `found`). Without one: None.
    #[getter]
    fn chosen_object(&self) -> Option<usize> {
        self.prediction
            .report
            .instruction
            .as_ref()
            .and_then(|i| i.object_index)
    }

    /// With an instruction: whether an object was chosen and grasps on it survived the checks.
    /// Without one: None.
    #[getter]
    fn found(&self) -> Option<bool> {
        let r = &self.prediction.report;
        r.instruction
            .as_ref()
            .map(|i| i.object_index.is_some() && !r.grasps.is_empty())
    }

    /// With an instruction: the object reasoner's probability that no object in view fits it
    /// ("not found" at the model's threshold: then no grasp is returned). None without one.
    #[getter]
    fn none_probability(&self) -> Option<f64> {
        self.prediction
            .report
            .instruction
            .as_ref()
            .and_then(|i| i.none_probability)
    }

    /// With an instruction: whether no object in view fits it ("not found"). None without one.
    #[getter]
    fn not_found(&self) -> Option<bool> {
        self.prediction
            .report
            .instruction
            .as_ref()
            .map(|i| i.not_found)
    }

    /// With an instruction: whether the object it most likely means has no candidate grasp (a
    /// plate lying flat): then no grasp is returned and `chosen_object` is that object. None
    /// without one.
    #[getter]
    fn ungraspable(&self) -> Option<bool> {
        self.prediction
            .report
            .instruction
            .as_ref()
            .map(|i| i.ungraspable)
    }

    /// With an instruction: its words the text encoder's vocabulary does not know.
    #[getter]
    fn unknown_words(&self) -> Vec<String> {
        self.prediction
            .report
            .instruction
            .as_ref()
            .map_or_else(Vec::new, |i| i.unknown_words.clone())
    }

    /// With an instruction: the chosen object's box in the image, px (x0, y0, x1, y1).
    #[getter]
    fn object_box(&self) -> Option<[f64; 4]> {
        self.prediction.object_box
    }

    /// What the prediction noticed (dropped NaN points, few points, grasps from below...).
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.prediction.report.warnings.clone()
    }

    /// Grasps dropped by the gripper, collision and approach-cone checks.
    #[getter]
    fn dropped(&self) -> usize {
        self.prediction.report.dropped_by_gripper
    }

    /// Wall time of the prediction, ms.
    #[getter]
    fn elapsed_ms(&self) -> f64 {
        self.prediction.report.elapsed_ms
    }

    /// The answer as `mmgrasp predict --json` writes it.
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string_pretty(&self.prediction.report)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// The gripper at grasp `i` as a triangle mesh in the answer's frame: vertices (32, 3)
    /// float64 m, triangles (48, 3) uint32 (for Open3D, rerun, trimesh, matplotlib).
    fn gripper_mesh<'py>(&self, py: Python<'py>, i: usize) -> PyResult<MeshArrays<'py>> {
        let g =
            self.grasps.grasps.get(i).ok_or_else(|| {
                PyIndexError::new_err(format!("grasp {i} of {}", self.grasps.len()))
            })?;
        let model = self.prediction.report.gripper.model_for(g);
        Ok(mesh_arrays(py, &gripper_mesh(g, &model)))
    }

    /// The grippers of the first `top` grasps (all: None) as one mesh.
    #[pyo3(signature = (top=None))]
    fn gripper_meshes<'py>(&self, py: Python<'py>, top: Option<usize>) -> MeshArrays<'py> {
        let spec = &self.prediction.report.gripper;
        let mut all = TriangleMesh::default();
        for g in self.grasps.grasps.iter().take(top.unwrap_or(usize::MAX)) {
            all.append(&gripper_mesh(g, &spec.model_for(g)));
        }
        mesh_arrays(py, &all)
    }

    /// The picture `mmgrasp predict --picture` draws: (H, W, 3) uint8, the RGB image (or the
    /// cloud seen from the camera) with the best grasp in yellow, the next four in blue and the
    /// chosen object's box in green.
    fn picture<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<u8>> {
        let img = py.detach(|| self.prediction.picture());
        Array3::from_shape_vec((img.height as usize, img.width as usize, 3), img.data)
            .expect("3 bytes a pixel")
            .into_pyarray(py)
    }

    fn __len__(&self) -> usize {
        self.grasps.len()
    }

    fn __repr__(&self) -> String {
        let r = &self.prediction.report;
        let best = r.grasps.first().map_or("none".to_string(), |g| {
            format!("score {:.3}, width {:.3} m", g.score, g.width_m)
        });
        format!(
            "GraspResult({} grasps in the {} frame; best: {best})",
            r.grasps.len(),
            self.frame()
        )
    }
}
