//! The benchmark generator: objects, labels and scenes in the GraspNet layout.
//!
//! Every scene is a pure function of (seed, scene id), and every file is written under a temporary
//! name and renamed, with a `.complete` marker last, so a killed run resumes where it stopped and
//! shards (`--shard i/n`) can run on different machines.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use mmgrasp_data::image::{write_depth, write_label, write_rgb};
use mmgrasp_data::writer::SceneFiles;
use mmgrasp_data::{Camera, DataError, GraspNetRoot, ObjectPose};
use mmgrasp_geometry::table::table_points;
use mmgrasp_geometry::{Isometry3, Matrix4, OutOfGrid, Point3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::Serialize;

use crate::instructions::scene_instructions;
use crate::labels::{
    collision_labels, label_object, read_object_labels, write_collision_labels,
    write_object_labels, LabelConfig, ObjectLabels, PlacedLabels,
};
use crate::objects::object::MODEL_POINTS;
use crate::objects::{LibraryConfig, ObjectInfo, ObjectLibrary, ObjectSplit};
use crate::render::{camera_arc, render, RenderScene, INTRINSICS};
use crate::scene::{settle, SettledScene};

/// Marker written last in every finished folder.
const COMPLETE: &str = ".complete";
/// Fewest objects a scene keeps on the table.
const MIN_OBJECTS: usize = 5;
/// Most objects dropped.
const MAX_OBJECTS: usize = 10;
/// Settling attempts before a scene keeps what it has.
const SETTLE_ATTEMPTS: u64 = 5;

/// What to generate.
#[derive(Debug, Clone)]
pub struct GenerateConfig {
    /// Dataset root to write.
    pub out: PathBuf,
    /// Object set.
    pub library: LibraryConfig,
    /// Label density.
    pub labels: LabelConfig,
    /// Scene ids.
    pub scenes: Vec<u32>,
    /// Camera views per scene.
    pub views: usize,
    /// Master seed.
    pub seed: u64,
    /// `(i, n)`: this run does the scenes whose position in `scenes` is `i` modulo `n`.
    pub shard: (usize, usize),
    /// Mesh files added to the library as Unknown objects.
    pub extra_meshes: Vec<PathBuf>,
    /// Mesh files added to the library as Seen objects, dropped into the training scenes (a root
    /// for Stage 1's shape variety; never the meshes of a benchmark's Unknown split).
    pub training_meshes: Vec<PathBuf>,
    /// Show progress on stderr.
    pub progress: bool,
    /// A folder of object labels made before (`NNN_labels.npz` and the `NNN.key` of the object and
    /// label settings they were made for): reused when the key matches, filled when not. Labelling
    /// is most of a benchmark's generation time (~35 s an object on 2 cores); the labels are a
    /// pure function of the key, so a cached file is the same bytes.
    pub label_cache: Option<PathBuf>,
}

impl GenerateConfig {
    /// The default benchmark: 100 training scenes and 30 / 30 / 30 test scenes, 8 views each.
    pub fn benchmark(out: PathBuf, seed: u64) -> Self {
        Self {
            out,
            library: LibraryConfig::default(),
            labels: LabelConfig::default(),
            scenes: (0..190).collect(),
            views: 8,
            seed,
            shard: (0, 1),
            extra_meshes: Vec::new(),
            training_meshes: Vec::new(),
            progress: true,
            label_cache: None,
        }
    }

    /// `--quick`: a small library, sparse labels, two scenes per split and 4 views.
    pub fn quick(out: PathBuf, seed: u64) -> Self {
        Self {
            library: LibraryConfig::quick(),
            labels: LabelConfig {
                max_points: 24,
                spacing_m: 0.01,
            },
            scenes: vec![0, 1, 100, 101, 130, 131, 160, 161],
            views: 4,
            ..Self::benchmark(out, seed)
        }
    }
}

impl GenerateConfig {
    /// A minimal run for tests: the quick library, `label_points` label points per object (5 mm apart),
    /// the given scenes and views, no progress bar.
    pub fn tiny(
        out: PathBuf,
        scenes: Vec<u32>,
        views: usize,
        label_points: usize,
        seed: u64,
    ) -> Self {
        Self {
            library: LibraryConfig::quick(),
            labels: LabelConfig {
                max_points: label_points,
                spacing_m: 0.005,
            },
            scenes,
            views,
            progress: false,
            ..Self::benchmark(out, seed)
        }
    }
}

/// The object split a scene draws from: training and Seen scenes use Seen objects.
pub fn scene_split(scene: u32) -> ObjectSplit {
    match scene {
        130..=159 => ObjectSplit::Similar,
        160..=189 => ObjectSplit::Unknown,
        _ => ObjectSplit::Seen,
    }
}

/// Figures of a run.
#[derive(Debug, Clone, Default, Serialize)]
pub struct GenerateReport {
    /// Objects labelled in this run.
    pub objects_labelled: usize,
    /// Of those, labels copied from the label cache.
    pub objects_from_cache: usize,
    /// Time spent on them, s.
    pub object_seconds: f64,
    /// Scenes written in this run.
    pub scenes_written: usize,
    /// Time spent on them, s.
    pub scene_seconds: f64,
    /// Scenes found complete and skipped.
    pub scenes_skipped: usize,
}

fn scene_rng(seed: u64, scene: u32, salt: u64) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(
        seed ^ (u64::from(scene) << 20) ^ salt.wrapping_mul(0x9E37_79B9_7F4A_7C15),
    )
}

/// Which objects a scene drops (5-10 distinct ones from its split's pool).
pub fn scene_objects(library: &ObjectLibrary, scene: u32, seed: u64) -> Vec<u32> {
    let mut rng = scene_rng(seed, scene, 1);
    let mut pool = library.ids(scene_split(scene));
    pool.shuffle(&mut rng);
    let n = rng.random_range(MIN_OBJECTS..=MAX_OBJECTS).min(pool.len());
    pool.truncate(n);
    pool
}

fn settle_scene(
    library: &ObjectLibrary,
    ids: &[u32],
    scene: u32,
    seed: u64,
) -> Result<SettledScene, DataError> {
    let chosen: Vec<(&ObjectInfo, _)> = ids
        .iter()
        .map(|&i| {
            library.objects[i as usize]
                .object()
                .map(|o| (&library.objects[i as usize], o))
        })
        .collect::<Result<_, _>>()?;
    let mut best: Option<SettledScene> = None;
    for attempt in 0..SETTLE_ATTEMPTS {
        let s = settle(&chosen, scene_rng(seed, scene, 2 + attempt).random());
        if s.placements.len() == ids.len() {
            return Ok(s);
        }
        if best
            .as_ref()
            .is_none_or(|b| s.placements.len() > b.placements.len())
        {
            best = Some(s);
        }
    }
    Ok(best.expect("at least one attempt"))
}

fn write_marker(dir: &Path) -> Result<(), DataError> {
    let p = dir.join(COMPLETE);
    std::fs::write(&p, b"").map_err(|e| DataError::io(&p, e))
}

/// What [`ensure_object`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ObjectDone {
    /// The object was complete.
    Skipped,
    /// Its labels were made.
    Labelled,
    /// Its labels came from the label cache.
    FromCache,
}

/// Generates (or completes) an object's model files and labels.
fn ensure_object(
    root: &GraspNetRoot,
    info: &ObjectInfo,
    config: &GenerateConfig,
) -> Result<ObjectDone, DataError> {
    let dir = root.model_dir(info.id);
    let written = root
        .root()
        .join("grasp_label")
        .join(format!("{:03}_labels.npz", info.id));
    let cache = config
        .label_cache
        .as_ref()
        .map(|c| LabelCache::new(c, info, config));
    if dir.join(COMPLETE).exists() {
        // A complete object fills a cache that lacks it.
        if let Some(c) = cache.as_ref().filter(|c| !c.fits()) {
            c.store(&written)?;
        }
        return Ok(ObjectDone::Skipped);
    }
    let object = info.object()?;
    let mesh = object.mesh();
    let points = object.surface_points(MODEL_POINTS, config.seed ^ u64::from(info.id));
    let sdf = object
        .grid_sdf(
            config.seed.wrapping_add(u64::from(info.id)),
            OutOfGrid::default(),
        )
        .map_err(|m| DataError::format(&dir, m))?;
    root.write_model(info.id, &mesh, Some(&points), &sdf)?;
    let done = if cache.as_ref().is_some_and(|c| c.restore(&written)) {
        ObjectDone::FromCache
    } else {
        let labels = label_object(&object, &sdf, &points, &config.labels);
        write_object_labels(root.root(), info.id, &labels)?;
        if let Some(c) = &cache {
            c.store(&written)?;
        }
        ObjectDone::Labelled
    };
    write_marker(&dir)?;
    Ok(done)
}

/// Bump when labelling changes what it writes for the same object and settings: cached labels of
/// another version are made anew.
pub const LABELS_VERSION: u32 = 1;

/// One object's entry in a label cache ([`GenerateConfig::label_cache`]).
struct LabelCache {
    npz: PathBuf,
    key_file: PathBuf,
    key: String,
}

impl LabelCache {
    fn new(dir: &Path, info: &ObjectInfo, config: &GenerateConfig) -> Self {
        let key = serde_json::json!({
            "labels_version": LABELS_VERSION,
            "object": info,
            "max_points": config.labels.max_points,
            "spacing_m": config.labels.spacing_m,
            "seed": config.seed,
        })
        .to_string();
        Self {
            npz: dir.join(format!("{:03}_labels.npz", info.id)),
            key_file: dir.join(format!("{:03}.key", info.id)),
            key,
        }
    }

    /// Whether the cache holds labels made for this key.
    fn fits(&self) -> bool {
        self.npz.exists() && std::fs::read_to_string(&self.key_file).is_ok_and(|k| k == self.key)
    }

    /// Copies the cached labels to `to` when they were made for this key.
    fn restore(&self, to: &Path) -> bool {
        self.fits() && {
            let tmp = to.with_extension("npz.tmp");
            std::fs::create_dir_all(to.parent().unwrap_or(Path::new(".")))
                .and_then(|()| std::fs::copy(&self.npz, &tmp))
                .and_then(|_| std::fs::rename(&tmp, to))
                .is_ok()
        }
    }

    /// Keeps the labels written at `from` for this key.
    fn store(&self, from: &Path) -> Result<(), DataError> {
        let dir = self.npz.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
        let tmp = self.npz.with_extension("npz.tmp");
        std::fs::copy(from, &tmp).map_err(|e| DataError::io(&tmp, e))?;
        std::fs::rename(&tmp, &self.npz).map_err(|e| DataError::io(&self.npz, e))?;
        std::fs::write(&self.key_file, &self.key).map_err(|e| DataError::io(&self.key_file, e))
    }
}

/// What the collision labeller needs of an object: its written labels and model points.
fn object_labels(
    root: &GraspNetRoot,
    id: u32,
) -> Result<(ObjectLabels, Vec<Point3<f64>>), DataError> {
    let labels = read_object_labels(root.root(), id)?;
    let points =
        mmgrasp_data::mesh::read_ply(&root.model_dir(id).join("nontextured.ply"))?.vertices;
    Ok((labels, points))
}

/// Writes one scene: settled poses, rendered frames, annotations, camera files, collision labels,
/// the object sidecar and instructions.
fn write_scene(
    root: &GraspNetRoot,
    library: &ObjectLibrary,
    scene: u32,
    config: &GenerateConfig,
) -> Result<(), DataError> {
    let ids = scene_objects(library, scene, config.seed);
    let settled = settle_scene(library, &ids, scene, config.seed)?;
    let camera = Camera::Realsense;
    let cams = camera_arc(config.views, scene_rng(config.seed, scene, 10).random());
    let cam0 = cams[0];
    let cam0_inv = cam0.try_inverse().expect("rigid camera");
    let camera_poses: Vec<Matrix4<f64>> = cams.iter().map(|c| cam0_inv * c).collect();
    let annotations: Vec<Vec<ObjectPose>> = cams
        .iter()
        .map(|c| {
            let table_to_cam = c.try_inverse().expect("rigid camera");
            settled
                .placements
                .iter()
                .map(|p| ObjectPose {
                    object_id: p.object_id,
                    pose: table_to_cam * p.pose.to_homogeneous(),
                })
                .collect()
        })
        .collect();
    let rs = RenderScene::new(&settled, &library.objects)?;
    for (f, cam) in cams.iter().enumerate() {
        let frame = render(
            &rs,
            cam,
            &INTRINSICS,
            scene_rng(config.seed, scene, 100 + f as u64).random(),
        );
        for (kind, write) in [("rgb", 0), ("depth", 1), ("label", 2)] {
            let path = root.frame_file(scene, camera, kind, f, "png");
            let dir = path.parent().expect("frame dir");
            std::fs::create_dir_all(dir).map_err(|e| DataError::io(dir, e))?;
            let tmp = path.with_extension("png.tmp");
            match write {
                0 => write_rgb(&tmp, &frame.rgb)?,
                1 => write_depth(&tmp, &frame.depth)?,
                _ => write_label(&tmp, &frame.label)?,
            }
            std::fs::rename(&tmp, &path).map_err(|e| DataError::io(&path, e))?;
        }
    }
    root.write_scene(
        scene,
        &SceneFiles {
            camera,
            intrinsics: INTRINSICS,
            cam0_wrt_table: cam0,
            camera_poses: &camera_poses,
            annotations: &annotations,
        },
    )?;

    // Collision labels against the other objects and the table slab.
    let loaded: Vec<(Isometry3<f64>, ObjectLabels, Vec<Point3<f64>>)> = settled
        .placements
        .iter()
        .map(|p| object_labels(root, p.object_id).map(|(l, pts)| (p.pose, l, pts)))
        .collect::<Result<_, _>>()?;
    let refs: Vec<PlacedLabels<'_>> = loaded
        .iter()
        .map(|(pose, labels, pts)| PlacedLabels {
            pose: *pose,
            labels,
            model_points: pts,
        })
        .collect();
    let collisions = collision_labels(&refs, &table_points());
    let sized: Vec<(usize, Vec<bool>)> = loaded
        .iter()
        .map(|x| x.1.points.len())
        .zip(collisions)
        .collect();
    write_collision_labels(root.root(), scene, &sized)?;

    let sidecar = serde_json::json!({
        "scene": scene,
        "split": scene_split(scene),
        "settle_time_s": settled.settle_time_s,
        "settled": settled.settled,
        "objects": settled.placements.iter().map(|p| {
            let o = &library.objects[p.object_id as usize];
            serde_json::json!({"object_id": o.id, "category": o.category.label(), "colour": o.colour,
                "shape": o.category.shape_word(), "affordances": o.category.affordances(), "split": o.split, "mass_kg": o.mass})
        }).collect::<Vec<_>>(),
        "instructions": scene_instructions(library, &settled, scene_rng(config.seed, scene, 50).random()),
    });
    let path = root.scene_dir(scene).join("objects.json");
    crate::atomic::write_with(&path, |w| Ok(serde_json::to_writer_pretty(w, &sidecar)?))?;
    write_marker(&root.scene_dir(scene))
}

/// Runs the generator.
pub fn generate(config: &GenerateConfig) -> Result<GenerateReport, DataError> {
    let root = GraspNetRoot::new(&config.out);
    std::fs::create_dir_all(&config.out).map_err(|e| DataError::io(&config.out, e))?;
    let mut library = ObjectLibrary::generate(&config.library, config.seed);
    library.add_meshes(&config.extra_meshes, ObjectSplit::Unknown, config.seed)?;
    library.add_meshes(&config.training_meshes, ObjectSplit::Seen, config.seed)?;
    let lib_path = config.out.join("library.json");
    crate::atomic::write_with(&lib_path, |w| {
        Ok(serde_json::to_writer_pretty(w, &library)?)
    })?;
    let (i, n) = config.shard;
    let mine: Vec<u32> = config
        .scenes
        .iter()
        .enumerate()
        .filter(|(k, _)| k % n == i)
        .map(|(_, &s)| s)
        .collect();
    let todo: Vec<u32> = mine
        .iter()
        .copied()
        .filter(|&s| !root.scene_dir(s).join(COMPLETE).exists())
        .collect();
    // The objects of all this run's scenes (complete ones are skipped, and fill a label cache).
    let objects: BTreeSet<u32> = mine
        .iter()
        .flat_map(|&s| scene_objects(&library, s, config.seed))
        .collect();
    let mut report = GenerateReport {
        scenes_skipped: mine.len() - todo.len(),
        ..Default::default()
    };
    let bar = if config.progress {
        ProgressBar::new((objects.len() + todo.len()) as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} {msg} (eta {eta})")
            .expect("static template")
            .progress_chars("=> "),
    );
    let t = Instant::now();
    // Objects in parallel as well as within each: an object's SDF, tolerance pass and npz
    // compression are serial, and each object's files are its own (same bytes in any order).
    bar.set_message("labelling objects");
    let objects: Vec<u32> = objects.into_iter().collect();
    let done: Vec<ObjectDone> = objects
        .par_iter()
        .map(|&id| {
            let done = ensure_object(&root, &library.objects[id as usize], config);
            bar.inc(1);
            done
        })
        .collect::<Result<_, _>>()?;
    report.objects_labelled = done.iter().filter(|&&d| d != ObjectDone::Skipped).count();
    report.objects_from_cache = done.iter().filter(|&&d| d == ObjectDone::FromCache).count();
    report.object_seconds = t.elapsed().as_secs_f64();
    let t = Instant::now();
    for &s in &todo {
        bar.set_message(format!("scene {s:04}"));
        write_scene(&root, &library, s, config)?;
        report.scenes_written += 1;
        bar.inc(1);
    }
    report.scene_seconds = t.elapsed().as_secs_f64();
    bar.finish_and_clear();
    Ok(report)
}
