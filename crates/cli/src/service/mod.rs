//! One prediction, whatever asked for it (`mmgrasp predict` or `POST /v1/grasps`): checked sensor
//! input in, a [`GraspReport`] out. The models load once ([`Predictor`]) and serve any number of
//! requests, from any number of threads.
//!
//! ```
//! use mmgrasp::sensor::{camera::parse_camera, rgbd::decode_images, Frame};
//! use mmgrasp::service::{PredictRequest, Predictor, Scene};
//!
//! // The sample frame shipped in docs/sample: 16-bit depth in mm, its camera file (with the
//! // hand-eye transform), and the registered RGB image.
//! let camera = parse_camera("camera.toml", include_str!("../../../../docs/sample/camera.toml"))?;
//! let images = decode_images(
//!     include_bytes!("../../../../docs/sample/depth.png"),
//!     Some(include_bytes!("../../../../docs/sample/rgb.png")),
//!     None,
//! )?;
//! let predictor = Predictor::load(None, None)?; // the built-in model; load once, share
//! let mut request = PredictRequest::new(Scene::Rgbd { images, camera });
//! request.frame = Frame::Base; // poses in the robot base frame
//! request.top_k = 5;
//! let answer = predictor.predict(&request)?.report;
//! let best = &answer.grasps[0];
//! println!("TCP pose in the base frame: {:?}", best.tcp_pose);
//! assert!(best.width_m <= request.gripper.max_width_m);
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Instant;

use mmgrasp_data::image::{LabelImage, RgbImage};
use mmgrasp_data::Intrinsics;
use mmgrasp_geometry::approach_cone::{within_approach_cone, DEFAULT_MAX_APPROACH_DEG};
use mmgrasp_geometry::gripper_spec::GripperSpec;
use mmgrasp_geometry::workspace::fit_table_plane;
use mmgrasp_geometry::GraspGroup;
use mmgrasp_semantic::pipeline::Grounder;
use mmgrasp_sensor::plausible::check_camera_cloud;
use mmgrasp_sensor::rgbd::RgbdImages;
use mmgrasp_sensor::segmentation::{check_segmentation, segment_at};
use mmgrasp_sensor::{
    BaseFromCamera, Camera, Frame, NonFinite, PointCloud, SensorError, Workspace,
};

use crate::model::TrainedModel;
use crate::report::{grasp_out, GraspReport, InputOut};

mod rank;

/// Grasps in an answer unless asked otherwise.
pub const DEFAULT_TOP_K: usize = 50;
/// A cloud with fewer points than this in the workspace gets a warning: the network was trained
/// on 20 k-point tabletop scenes.
const FEW_POINTS: usize = 1000;

/// The scene of a request.
#[derive(Debug, Clone)]
pub enum Scene {
    /// A point cloud (camera frame, m), e.g. from a PLY / PCD / `.npy` file.
    Cloud(PointCloud),
    /// An RGB-D frame and its camera.
    Rgbd {
        /// Depth (and RGB, mask).
        images: RgbdImages,
        /// Intrinsics, depth unit, hand-eye transform.
        camera: Camera,
    },
}

/// Everything a prediction needs besides the models.
#[derive(Debug, Clone)]
pub struct PredictRequest {
    /// The scene.
    pub scene: Scene,
    /// An instruction ("pick up the red mug"); needs an RGB-D scene with RGB.
    pub instruction: Option<String>,
    /// Only grasp points inside this box.
    pub workspace: Option<Workspace>,
    /// The hand-eye transform for a cloud scene (an RGB-D scene's camera carries its own).
    pub base_from_camera: Option<BaseFromCamera>,
    /// Frame of the answer.
    pub frame: Frame,
    /// The gripper.
    pub gripper: GripperSpec,
    /// NaN / Inf points: refuse or drop.
    pub non_finite: NonFinite,
    /// Grasps in the answer.
    pub top_k: usize,
    /// Seed of the point sampling.
    pub seed: u64,
    /// Drop grasps whose gripper meets the cloud.
    pub collision_filter: bool,
    /// Largest angle between a grasp's approach and straight down into the table found in the
    /// cloud, degrees ([`DEFAULT_MAX_APPROACH_DEG`]: nothing from below the table).
    pub max_approach_deg: f64,
    /// Points fed to the network (default: the training budget).
    pub points: Option<usize>,
    /// A segmentation map of an RGB-D scene (8-bit, registered to the depth image, 0 =
    /// background): every grasp reports the object it lies on (`segment`).
    pub segmentation: Option<LabelImage>,
    /// With a segmentation: at most this many grasps per object, and none off the objects.
    pub per_object: Option<usize>,
}

impl PredictRequest {
    /// A request with the defaults: camera frame, GraspNet gripper, NaN refused, 50 grasps.
    pub fn new(scene: Scene) -> Self {
        Self {
            scene,
            instruction: None,
            workspace: None,
            base_from_camera: None,
            frame: Frame::Camera,
            gripper: GripperSpec::default(),
            non_finite: NonFinite::Reject,
            top_k: DEFAULT_TOP_K,
            seed: 0,
            collision_filter: true,
            max_approach_deg: DEFAULT_MAX_APPROACH_DEG,
            points: None,
            segmentation: None,
            per_object: None,
        }
    }
}

/// Why a request got no answer.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ServiceError {
    /// The input is wrong (the caller can fix it).
    #[error(transparent)]
    Input(#[from] SensorError),
    /// The request asks for something this installation cannot do (e.g. instructions without the
    /// encoders installed).
    #[error("{0}")]
    Unavailable(String),
    /// A failure inside the models.
    #[error("{0}")]
    Internal(String),
}

/// A prediction: the answer, and what pictures are drawn from.
#[derive(Debug, Clone)]
pub struct Prediction {
    /// The answer.
    pub report: GraspReport,
    /// The ranked grasps in the camera frame (what `.npy` files and pictures hold).
    pub camera_grasps: GraspGroup,
    /// Everything observed (camera frame, m) and its colours, outside the mask and workspace too:
    /// what the collision check and the table fit saw.
    pub cloud: PointCloud,
    /// The RGB image and intrinsics, for an RGB-D scene.
    pub image: Option<(RgbImage, Intrinsics)>,
    /// The grounded object's image box, with an instruction.
    pub object_box: Option<[f64; 4]>,
    /// The hand-eye transform, when the answer is in the base frame.
    pub base_from_camera: Option<BaseFromCamera>,
}

/// The models, loaded once: the geometric branch now, the semantic pipeline at the first
/// instruction (it needs the encoders of `scripts/setup.sh`).
pub struct Predictor {
    model: TrainedModel,
    policy_dir: Option<PathBuf>,
    grounder: OnceLock<Grounder>,
    loading: std::sync::Mutex<()>,
}

impl Predictor {
    /// Loads the geometric branch (`None`: the built-in one); `policy` is the Stage-2 folder the
    /// instructions will use (`None`: built in).
    pub fn load(model: Option<PathBuf>, policy: Option<PathBuf>) -> anyhow::Result<Self> {
        Ok(Self {
            model: TrainedModel::load(model.as_deref())?,
            policy_dir: policy,
            grounder: OnceLock::new(),
            loading: std::sync::Mutex::new(()),
        })
    }

    /// Where the geometric branch came from.
    pub fn source(&self) -> &str {
        &self.model.source
    }

    /// Whether instructions can be followed: `"loaded"`, `"not loaded yet"` (they load at the
    /// first instruction) or `"missing"` (the encoders of `scripts/setup.sh` are not on disk).
    pub fn instruction_models(&self) -> &'static str {
        if self.grounder.get().is_some() {
            "loaded"
        } else if mmgrasp_semantic::assets::ModelHome::from_env().is_complete() {
            "not loaded yet"
        } else {
            "missing"
        }
    }

    /// The semantic pipeline, loaded at the first call. A failed load is not kept: the next
    /// instruction tries again (after `scripts/setup.sh` has fetched the encoders, say), while
    /// concurrent first calls load it once.
    pub fn grounder(&self) -> Result<&Grounder, ServiceError> {
        if let Some(g) = self.grounder.get() {
            return Ok(g);
        }
        let _one_at_a_time = self.loading.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(g) = self.grounder.get() {
            return Ok(g);
        }
        let g = crate::instructed::grounder_for(&self.model, self.policy_dir.as_deref())
            .map_err(|e| {
                ServiceError::Unavailable(format!(
                    "instructions need the semantic pipeline, which did not load ({e:#}); run `bash scripts/setup.sh`"
                ))
            })?;
        Ok(self.grounder.get_or_init(|| g))
    }

    /// Runs one request.
    pub fn predict(&self, req: &PredictRequest) -> Result<Prediction, ServiceError> {
        let start = Instant::now();
        req.gripper
            .check()
            .map_err(|m| SensorError::invalid("gripper", m))?;
        if req.top_k == 0 {
            return Err(SensorError::invalid("top_k", "must be at least 1").into());
        }
        let segments = segments_of(req)?;
        let mut warnings = Vec::new();
        // `observed` is everything the camera saw: the gripper's collisions and the table plane are
        // always checked against it. The mask and the workspace only choose where grasps may be
        // (`region`, what the network sees).
        let (observed, in_mask, image, base) = match &req.scene {
            Scene::Cloud(c) => (c.clone(), None, None, req.base_from_camera),
            Scene::Rgbd { images, camera } => {
                let f = images.cloud(camera)?;
                let image = images.rgb.clone().map(|rgb| (rgb, camera.intrinsics));
                (
                    f.cloud,
                    f.in_mask,
                    image,
                    camera.base_from_camera.or(req.base_from_camera),
                )
            }
        };
        let (observed, read) = observed.validated("cloud", req.non_finite)?;
        if matches!(req.scene, Scene::Cloud(_)) {
            // Depth images are checked as they are back-projected.
            check_camera_cloud("cloud", &observed.points)?;
        }
        if read.dropped_non_finite > 0 {
            warnings.push(format!(
                "dropped {} NaN / infinite points of {}",
                read.dropped_non_finite, read.read
            ));
        }
        if req.frame == Frame::Base && base.is_none() {
            return Err(SensorError::invalid(
                "frame",
                "base-frame output needs the hand-eye transform (base_from_camera)",
            )
            .into());
        }
        // Back-projected depth has no NaN, so validation dropped nothing and the mask lines up.
        let masked = match &in_mask {
            Some(keep) if read.dropped_non_finite == 0 => observed.select(keep),
            _ => observed.clone(),
        };
        let cloud = crop(masked, req.workspace.as_ref(), base.as_ref())?;
        if cloud.points.len() < FEW_POINTS {
            warnings.push(format!(
                "only {} points in the workspace: the network was trained on full tabletop frames",
                cloud.points.len()
            ));
        }
        let input = InputOut {
            points_read: read.read,
            dropped_non_finite: read.dropped_non_finite,
            points_in_workspace: cloud.points.len(),
        };
        let rank::Ranked {
            candidates,
            mut instruction,
            found,
        } = self.rank(req, &cloud, image.as_ref(), base, segments, &mut warnings)?;
        // The gripper: grasps it cannot make, or whose fingers / palm meet the cloud, go.
        let group = GraspGroup::new(candidates.iter().map(|c| c.grasp).collect());
        let keep = if req.collision_filter {
            mmgrasp_net::collision::collision_mask_with(&group, &observed.points, &req.gripper)
        } else {
            group
                .grasps
                .iter()
                .map(|g| req.gripper.can_make(g))
                .collect()
        };
        // No grasp from below the support: the approach within the cone about straight down into
        // the table found in the cloud (no table found: no cone).
        let table = fit_table_plane(&observed.points, req.seed);
        let from_below: Vec<bool> = candidates
            .iter()
            .map(|c| {
                table
                    .as_ref()
                    .is_some_and(|t| !within_approach_cone(&c.grasp, t, req.max_approach_deg))
            })
            .collect();
        let below = (0..candidates.len())
            .filter(|&i| keep[i] && from_below[i])
            .count();
        if below > 0 {
            warnings.push(format!(
                "{below} grasps approaching more than {:.0}° from straight down into the table dropped",
                req.max_approach_deg
            ));
        }
        let dropped = (0..candidates.len())
            .filter(|&i| !keep[i] || from_below[i])
            .count();
        let feasible = (0..candidates.len())
            .filter(|&i| keep[i] && !from_below[i])
            .map(|i| candidates[i]);
        let mut kept: Vec<(rank::Candidate, Option<u8>)> = match &segments {
            None => feasible.map(|c| (c, None)).take(req.top_k).collect(),
            Some((labels, k)) => {
                let mut per_segment = [0usize; 256];
                feasible
                    .map(|c| (c, segment_at(labels, k, &c.grasp.translation)))
                    .filter(|(_, s)| match (req.per_object, s) {
                        (None, _) => true,
                        (Some(_), None) => false,
                        (Some(n), Some(s)) => {
                            per_segment[*s as usize] += 1;
                            per_segment[*s as usize] <= n
                        }
                    })
                    .take(req.top_k)
                    .collect()
            }
        };
        // The chosen object is the returned grasp 0's (the policy's first choice may have been
        // dropped by the checks above).
        let chosen_object = kept.first().and_then(|(c, _)| c.object);
        let object_box = chosen_object.map(|o| found[o].1);
        if let Some(i) = instruction.as_mut().filter(|i| !i.ungraspable) {
            i.object_index = chosen_object;
            i.object_centroid_m = chosen_object.map(|o| found[o].0);
            i.object_box_px = object_box;
        }
        // With an instruction the policy's probabilities are renormalised over the candidates
        // the gripper can make (the policy chooses among feasible grasps), and they are the
        // score column of the `.npy`.
        let mass: f64 = kept.iter().filter_map(|(c, _)| c.probability).sum();
        if mass > 0.0 {
            for (c, _) in &mut kept {
                c.probability = c.probability.map(|p| p / mass);
            }
        }
        let camera_grasps = GraspGroup::new(
            kept.iter()
                .map(|(c, _)| c.probability.map_or(c.grasp, |p| c.grasp.with_score(p)))
                .collect(),
        );
        let grasps = kept
            .iter()
            .enumerate()
            .map(|(rank, (c, segment))| {
                let g = match (req.frame, base) {
                    (Frame::Base, Some(t)) => c.grasp.transformed(&t.0),
                    _ => c.grasp,
                };
                let mut o = grasp_out(rank, &g, &req.gripper);
                o.probability = c.probability;
                o.object = c.object;
                o.segment = *segment;
                o
            })
            .collect();
        // An answer without a grasp ("not found", an ungraspable object) has its own warning.
        if kept.is_empty() && !candidates.is_empty() {
            warnings.push("no grasp survived the gripper and collision checks".into());
        }
        let report = GraspReport {
            frame: req.frame,
            units: "m".into(),
            approach_axis: req.gripper.approach_axis,
            gripper: req.gripper,
            input,
            instruction,
            dropped_by_gripper: dropped,
            grasps,
            warnings,
            elapsed_ms: start.elapsed().as_secs_f64() * 1e3,
        };
        let base_from_camera = (req.frame == Frame::Base).then_some(base).flatten();
        Ok(Prediction {
            report,
            camera_grasps,
            cloud: observed,
            image,
            object_box,
            base_from_camera,
        })
    }
}

/// The request's segmentation map with the camera it is seen by, checked against the depth image
/// (`None` without one).
fn segments_of(req: &PredictRequest) -> Result<Option<(&LabelImage, Intrinsics)>, SensorError> {
    match (&req.segmentation, &req.scene, req.per_object) {
        (None, _, None) => Ok(None),
        (None, _, Some(_)) => Err(SensorError::invalid(
            "per_object",
            "grasps per object need a segmentation map (8-bit, registered to the depth image)",
        )),
        (Some(_), Scene::Cloud(_), _) => Err(SensorError::invalid(
            "segmentation",
            "a segmentation map goes with a depth image, not with a cloud",
        )),
        (Some(labels), Scene::Rgbd { images, camera }, per_object) => {
            check_segmentation(labels, images.depth.width, images.depth.height)?;
            if per_object == Some(0) {
                return Err(SensorError::invalid("per_object", "must be at least 1"));
            }
            Ok(Some((labels, camera.intrinsics)))
        }
    }
}

/// The points of `cloud` inside `workspace` (all without one).
fn crop(
    cloud: PointCloud,
    workspace: Option<&Workspace>,
    base: Option<&BaseFromCamera>,
) -> Result<PointCloud, SensorError> {
    let Some(w) = workspace else {
        return Ok(cloud);
    };
    w.check()?;
    let keep = w.select(&cloud.points, base)?;
    Ok(PointCloud {
        points: keep.iter().map(|&i| cloud.points[i]).collect(),
        colors: cloud
            .colors
            .as_ref()
            .map(|c| keep.iter().map(|&i| c[i]).collect()),
    })
}

/// Candidates drawn after the first.
const DRAWN_AFTER_BEST: usize = 4;

impl Prediction {
    /// The ranked grasps in the answer's frame, GraspNet's axes (what the `.npy` output holds).
    pub fn output_grasps(&self) -> GraspGroup {
        match &self.base_from_camera {
            None => self.camera_grasps.clone(),
            Some(t) => GraspGroup::new(
                self.camera_grasps
                    .grasps
                    .iter()
                    .map(|g| g.transformed(&t.0))
                    .collect(),
            ),
        }
    }

    /// The picture of the answer: the RGB image (or, for a bare cloud, the cloud seen from the
    /// camera) with the grounded object's box (green), the best grasp (yellow) and the next ones
    /// (blue).
    pub fn picture(&self) -> RgbImage {
        let (img, k) = match &self.image {
            Some((rgb, k)) => (rgb.clone(), *k),
            None => crate::show::splat_cloud(&self.cloud.points, self.cloud.colors.as_deref()),
        };
        let rects: Vec<_> = self
            .object_box
            .map(|b| (b, [40, 230, 60]))
            .into_iter()
            .collect();
        let grasps: Vec<_> = self
            .camera_grasps
            .grasps
            .iter()
            .take(DRAWN_AFTER_BEST + 1)
            .enumerate()
            .map(|(i, g)| (*g, if i == 0 { [255, 230, 0] } else { [0, 200, 255] }))
            .collect();
        crate::show::render_on_image(&img, &k, &rects, &grasps)
    }
}
