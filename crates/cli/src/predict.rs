//! `mmgrasp predict`: grasps for a cloud file or an RGB-D frame, optionally for an instruction,
//! as a GraspNet `.npy`, a JSON report (4x4 poses, quaternions; camera or base frame) and a
//! picture.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use mmgrasp_data::image::{parse_label, LabelImage};
use mmgrasp_geometry::gripper_spec::GripperSpec;
use mmgrasp_sensor::config::read_config;
use mmgrasp_sensor::error::read_bounded;
use mmgrasp_sensor::limits::MAX_IMAGE_BYTES;
use mmgrasp_sensor::rgbd::decode_images;
use mmgrasp_sensor::rgbd_folder::RgbdFiles;
use mmgrasp_sensor::SensorError;
use mmgrasp_sensor::{BaseFromCamera, Frame, NonFinite, Workspace};
use serde::Deserialize;

use crate::service::{PredictRequest, Predictor, Scene, DEFAULT_TOP_K};

/// The frame of the output.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FrameArg {
    /// The camera's optical frame (OpenCV: x right, y down, z forward).
    Camera,
    /// The robot base frame (needs the hand-eye transform).
    Base,
}

/// Arguments of `mmgrasp predict`.
#[derive(Debug, Args)]
pub struct PredictArgs {
    /// A point cloud in the camera frame, m: PLY, PCD (ascii / binary / binary_compressed) or
    /// `.npy` ((N, 3), (N, 6) with colour, or organised (H, W, 3)).
    #[arg(long, conflicts_with_all = ["rgbd", "depth"])]
    pub cloud: Option<PathBuf>,
    /// An RGB-D folder: `depth.png` (uint16 mm), `camK.npy` (or camera.toml / .json /
    /// camera_info.yaml), optional `rgb.png`; or GraspNet's
    /// own layout, a camera folder `scene_xxxx/realsense` (`depth/NNNN.png`, `rgb/NNNN.png`,
    /// `camK.npy`) or its scene folder (RealSense), with --image.
    #[arg(long, conflicts_with = "depth")]
    pub rgbd: Option<PathBuf>,
    /// With --rgbd in GraspNet's layout: the frame (`NNNN` of `depth/NNNN.png`). For many frames,
    /// `mmgrasp detect --method net` writes the dump `mmgrasp eval` reads.
    #[arg(long, requires = "rgbd")]
    pub image: Option<usize>,
    /// Depth (with --camera): a 16-bit PNG, TIFF or uint16 `.npy` in the camera file's unit, or
    /// a float32 / float64 `.npy`, TIFF or OpenEXR in metres (ROS 32FC1; NaN = no reading).
    #[arg(long, requires = "camera")]
    pub depth: Option<PathBuf>,
    /// The RGB PNG registered to --depth (needed by --text).
    #[arg(long, requires = "depth")]
    pub rgb: Option<PathBuf>,
    /// The camera file of --depth (TOML / JSON: width, height, fx, fy, cx|ppx, cy|ppy or K,
    /// depth_scale | factor_depth, optional base_from_camera; or a ROS camera_info.yaml, depth in
    /// mm by REP 118); see docs/frames.md.
    #[arg(long)]
    pub camera: Option<PathBuf>,
    /// A mask PNG (8-bit, non-zero = keep) of the depth image's size.
    #[arg(long)]
    pub mask: Option<PathBuf>,
    /// A segmentation map (8-bit PNG registered to the depth image, 0 = background, k = object k;
    /// GraspNet's `label/NNNN.png`): every grasp reports the object it lies on (`segment`). With
    /// --rgbd in GraspNet's layout and --per-object, the frame's own label image is used.
    #[arg(long)]
    pub segmentation: Option<PathBuf>,
    /// At most this many grasps per object of the segmentation map (and none off the objects).
    #[arg(long)]
    pub per_object: Option<usize>,
    /// Only grasp inside this box, m: `x0,y0,z0,x1,y1,z1` in the camera frame, or
    /// `base:x0,...` in the base frame.
    #[arg(long, allow_hyphen_values = true)]
    pub workspace: Option<String>,
    /// The gripper (TOML / JSON: max_width_m, finger_length_m, finger_width_m,
    /// finger_height_m, tcp_offset_m, approach_axis = "x" | "z"); default GraspNet's.
    #[arg(long)]
    pub gripper: Option<PathBuf>,
    /// The hand-eye transform for --cloud (TOML / JSON `base_from_camera = [[..4 rows..]]`, or a
    /// (4, 4) `.npy`); with --camera it comes from the camera file.
    #[arg(long)]
    pub base_from_camera: Option<PathBuf>,
    /// Frame of the output poses.
    #[arg(long, value_enum, default_value = "camera")]
    pub frame: FrameArg,
    /// An instruction ("pick up the red mug"): the semantic branch chooses among the K
    /// candidates (needs RGB, and `bash scripts/setup.sh`).
    #[arg(long)]
    pub text: Option<String>,
    /// A training output folder (config.json, best.safetensors or model.safetensors); default: the
    /// built-in model.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// With --text: a `mmgrasp train --stage 2` output folder (default: the built-in one).
    #[arg(long, alias = "policy")]
    pub semantic: Option<PathBuf>,
    /// Write the ranked grasps as a GraspNet (N, 17) `.npy` (in --frame; GraspNet's axes).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the JSON report (4x4 poses, quaternions, TCP poses, in --frame); `-`: standard
    /// output (the summary then goes to standard error).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the picture of the grasps (PNG).
    #[arg(long)]
    pub picture: Option<PathBuf>,
    /// Grasps kept.
    #[arg(long, default_value_t = DEFAULT_TOP_K)]
    pub top: usize,
    /// Drop NaN / infinite points (organised clouds mark missing readings so) instead of
    /// refusing the cloud.
    #[arg(long)]
    pub drop_non_finite: bool,
    /// Keep grasps whose gripper meets the cloud.
    #[arg(long)]
    pub no_collision_filter: bool,
    /// Largest angle between a grasp's approach and straight down into the table found in the
    /// cloud, degrees (90: horizontal approaches allowed, nothing from below the table; 180: off).
    #[arg(long, default_value_t = mmgrasp_geometry::approach_cone::DEFAULT_MAX_APPROACH_DEG)]
    pub max_approach_deg: f64,
    /// Points fed to the network (default: as many as it was trained with).
    #[arg(long)]
    pub points: Option<usize>,
    /// Seed of the point sampling.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// A file holding only the hand-eye transform.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct HandEyeFile {
    base_from_camera: [[f64; 4]; 4],
}

fn read_hand_eye(path: &Path) -> Result<BaseFromCamera> {
    let input = path.display().to_string();
    if path.extension().is_some_and(|e| e == "npy") {
        let m = mmgrasp_data::npy::read_matrix4(path)?;
        return Ok(BaseFromCamera::from_matrix(&input, &m)?);
    }
    let f: HandEyeFile = read_config(path)?;
    Ok(BaseFromCamera::from_rows(&input, &f.base_from_camera)?)
}

fn read_image(path: &Path) -> Result<Vec<u8>> {
    Ok(read_bounded(path, MAX_IMAGE_BYTES)?)
}

/// The scene of the arguments.
/// The scene of the arguments, and the label image an `--rgbd` folder holds beside the frame.
fn scene(a: &PredictArgs) -> Result<(Scene, Option<PathBuf>)> {
    let mask = a.mask.as_deref().map(read_image).transpose()?;
    if let Some(c) = &a.cloud {
        if a.mask.is_some() {
            bail!("--mask is for depth images; crop a cloud with --workspace");
        }
        return Ok((Scene::Cloud(mmgrasp_sensor::cloud::read_cloud(c)?), None));
    }
    if let Some(dir) = &a.rgbd {
        let files = RgbdFiles::locate(dir, a.image)?;
        let (images, camera) = files.read(mask.as_deref(), a.text.is_some())?;
        return Ok((Scene::Rgbd { images, camera }, files.label));
    }
    if let Some(d) = &a.depth {
        let cam_path = a
            .camera
            .as_deref()
            .expect("clap: --depth requires --camera");
        let camera = mmgrasp_sensor::camera::read_camera(cam_path)?;
        let depth = read_image(d)?;
        let rgb = a.rgb.as_deref().map(read_image).transpose()?;
        let images = decode_images(&depth, rgb.as_deref(), mask.as_deref())?;
        return Ok((Scene::Rgbd { images, camera }, None));
    }
    bail!("give a scene: --cloud FILE, --rgbd DIR, or --depth PNG --camera FILE [--rgb PNG]")
}

/// The segmentation map of the arguments: `--segmentation`, or with `--per-object` the label
/// image of a GraspNet `--rgbd` frame.
fn segmentation(a: &PredictArgs, folder_label: Option<PathBuf>) -> Result<Option<LabelImage>> {
    let path = match (&a.segmentation, a.per_object) {
        (Some(p), _) => p.clone(),
        (None, Some(_)) => match folder_label {
            Some(p) => p,
            None => bail!("--per-object needs a segmentation map: give --segmentation PNG"),
        },
        (None, None) => return Ok(None),
    };
    let bytes = read_image(&path)?;
    let labels =
        parse_label(&bytes).map_err(|e| SensorError::decode(path.display().to_string(), e))?;
    Ok(Some(labels))
}

/// The request of the arguments.
pub fn request(a: &PredictArgs) -> Result<PredictRequest> {
    let (scene, folder_label) = scene(a)?;
    let mut req = PredictRequest::new(scene);
    req.segmentation = segmentation(a, folder_label)?;
    req.per_object = a.per_object;
    req.instruction = a.text.clone();
    req.workspace = a.workspace.as_deref().map(Workspace::parse).transpose()?;
    req.base_from_camera = a
        .base_from_camera
        .as_deref()
        .map(read_hand_eye)
        .transpose()?;
    req.frame = match a.frame {
        FrameArg::Camera => Frame::Camera,
        FrameArg::Base => Frame::Base,
    };
    req.gripper = match &a.gripper {
        Some(p) => read_config::<GripperSpec>(p)?,
        None => GripperSpec::default(),
    };
    req.non_finite = if a.drop_non_finite {
        NonFinite::Drop
    } else {
        NonFinite::Reject
    };
    req.top_k = a.top;
    req.seed = a.seed;
    req.collision_filter = !a.no_collision_filter;
    req.max_approach_deg = a.max_approach_deg;
    req.points = a.points;
    Ok(req)
}

/// Runs `mmgrasp predict`: writes only the outputs asked for, files first (a closed pipe on
/// standard output loses none of them), then the summary.
pub fn run(a: &PredictArgs) -> Result<()> {
    let req = request(a)?;
    let predictor = Predictor::load(a.model.clone(), a.semantic.clone())?;
    let p = predictor.predict(&req)?;
    let mut wrote = Vec::new();
    if let Some(out) = &a.out {
        p.output_grasps().write_npy(out)?;
        wrote.push(out.display().to_string());
    }
    if let Some(picture) = &a.picture {
        mmgrasp_data::image::write_rgb(picture, &p.picture())?;
        wrote.push(picture.display().to_string());
    }
    let json_to_stdout = a.json.as_deref() == Some(Path::new("-"));
    if let Some(j) = a.json.as_deref().filter(|_| !json_to_stdout) {
        std::fs::write(j, serde_json::to_vec_pretty(&p.report)?)
            .with_context(|| format!("writing {}", j.display()))?;
        wrote.push(j.display().to_string());
    }
    let shown = if json_to_stdout {
        let mut out = std::io::stdout().lock();
        serde_json::to_writer_pretty(&mut out, &p.report)
            .map_err(std::io::Error::from)
            .and_then(|()| writeln!(out))
            .and_then(|()| summary(&mut std::io::stderr().lock(), &p.report, &predictor, &wrote))
    } else {
        summary(&mut std::io::stdout().lock(), &p.report, &predictor, &wrote)
    };
    match shown {
        // The reader went away (`| head`): what it did not read is not an error.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => Ok(r?),
    }
}

/// The human-readable summary: warnings, counts, the instruction's object, the best five grasps.
fn summary(
    out: &mut impl Write,
    r: &crate::report::GraspReport,
    predictor: &Predictor,
    wrote: &[String],
) -> std::io::Result<()> {
    for w in &r.warnings {
        writeln!(out, "warning: {w}")?;
    }
    writeln!(
        out,
        "{} grasps ({} dropped by the gripper / collision check) from {} points ({} in the workspace) with {} in {:.0} ms; {:?} frame, m",
        r.grasps.len(),
        r.dropped_by_gripper,
        r.input.points_read,
        r.input.points_in_workspace,
        predictor.source(),
        r.elapsed_ms,
        r.frame
    )?;
    if let Some((i, Some(c))) = r
        .instruction
        .as_ref()
        .filter(|i| i.ungraspable)
        .map(|i| (i, i.object_centroid_m))
    {
        writeln!(
            out,
            "{:?} → object {} at ({:.3}, {:.3}, {:.3}) m, of {} found: no grasp on it",
            i.text,
            i.object_index.unwrap_or_default(),
            c[0],
            c[1],
            c[2],
            i.objects_found
        )?;
    }
    if let (Some(i), Some(best)) = (&r.instruction, r.grasps.first()) {
        let [x, y, z] = best.position_m;
        writeln!(
            out,
            "chosen grasp ({:?} frame, m): at ({x:.3}, {y:.3}, {z:.3}), width {:.3} m, probability {:.2}",
            r.frame,
            best.width_m,
            best.probability.unwrap_or_default()
        )?;
        match i.object_centroid_m {
            Some(c) => writeln!(
                out,
                "{:?} → object at ({:.3}, {:.3}, {:.3}) m, of {} found",
                i.text, c[0], c[1], c[2], i.objects_found
            )?,
            None => writeln!(
                out,
                "{:?} → a grasp outside the {} objects found",
                i.text, i.objects_found
            )?,
        }
    }
    writeln!(
        out,
        "rank  score  p      width (m)  position (m)              quaternion (x, y, z, w)"
    )?;
    for g in r.grasps.iter().take(5) {
        let [x, y, z] = g.position_m;
        let [qx, qy, qz, qw] = g.quaternion_xyzw;
        writeln!(
            out,
            "{:>4}  {:.3}  {}  {:.3}      ({x:>6.3}, {y:>6.3}, {z:>6.3})  ({qx:.3}, {qy:.3}, {qz:.3}, {qw:.3})",
            g.rank,
            g.score,
            g.probability.map_or("  -  ".into(), |p| format!("{p:.3}")),
            g.width_m
        )?;
    }
    for w in wrote {
        writeln!(out, "wrote {w}")?;
    }
    Ok(())
}
