//! What the benchmark examples share: their first two arguments (a dataset root and an
//! inclusive scene range, `95-99`) and each frame as the pipeline takes it.

use mmgrasp_data::{Camera, GraspNetRoot};
use mmgrasp_geometry::workspace::{workspace_and_table, Plane};
use mmgrasp_geometry::Point3;
use mmgrasp_semantic::samples::{frame_facts, frame_jobs, read_frame, read_library, FrameFiles};
use mmgrasp_synth::instructions::ObjectFacts;
use mmgrasp_synth::objects::ObjectLibrary;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// A dataset root's frames of a scene range (the RealSense camera's).
pub struct Bench {
    pub ds: GraspNetRoot,
    pub library: ObjectLibrary,
    pub cam: Camera,
    pub jobs: Vec<(u32, usize)>,
    pub scenes: (u32, u32),
}

/// One frame: its files, its seed (`scene << 16 ^ frame`), its workspace (camera frame, m), the
/// table plane the workspace was cropped by (the pipeline's) and its objects.
pub struct Frame {
    pub files: FrameFiles,
    pub seed: u64,
    pub workspace: Vec<Point3<f64>>,
    pub table: Option<Plane>,
    pub facts: Vec<ObjectFacts>,
}

impl Bench {
    /// The root (`args[0]`, else `usage`) and the scenes of `args[1]` (`LO-HI`, else `default`).
    pub fn from_args(args: &[String], usage: &str, default: (u32, u32)) -> Result<Self> {
        let root = std::path::PathBuf::from(args.first().ok_or(usage.to_string())?);
        let (lo, hi) = args
            .get(1)
            .and_then(|r| r.split_once('-'))
            .map(|(a, b)| (a.parse::<u32>(), b.parse::<u32>()))
            .map_or(Ok(default), |(a, b)| a.and_then(|a| b.map(|b| (a, b))))?;
        let ds = GraspNetRoot::new(&root);
        let cam = Camera::Realsense;
        let scenes: Vec<u32> = (lo..=hi).collect();
        Ok(Self {
            jobs: frame_jobs(&ds, cam, &scenes, 1)?,
            library: read_library(&root)?,
            ds,
            cam,
            scenes: (lo, hi),
        })
    }

    /// Frame `frame` of `scene`.
    pub fn read(&self, scene: u32, frame: usize) -> Result<Frame> {
        let files = read_frame(&self.ds, self.cam, scene, frame)?;
        let seed = (u64::from(scene) << 16) ^ frame as u64;
        let (indices, table) = workspace_and_table(&files.cloud, seed);
        let workspace = indices.into_iter().map(|i| files.cloud[i]).collect();
        Ok(Frame {
            facts: frame_facts(&self.ds, &self.library, self.cam, scene, frame)?,
            files,
            seed,
            workspace,
            table,
        })
    }
}
