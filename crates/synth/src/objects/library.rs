//! The fixed object set of a benchmark (GraspNet has 88 objects; ours is generated from a seed).

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::category::{Category, ObjectSplit, PALETTE};
use super::object::Object;

/// Seen-split parameter range of `scale` and `aspect`.
pub const SEEN_RANGE: (f64, f64) = (0.9, 1.1);
/// Similar-split ranges, below and above the Seen range.
pub const SIMILAR_RANGES: [(f64, f64); 2] = [(0.72, 0.85), (1.15, 1.28)];

/// How many instances of each category.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LibraryConfig {
    /// Seen instances per training category.
    pub seen_per_category: usize,
    /// Similar instances per training category.
    pub similar_per_category: usize,
    /// Unknown instances per unknown category.
    pub unknown_per_category: usize,
    /// Seen-split instances of each Unknown-split category (0 in the benchmark): a root whose
    /// training scenes also hold bananas, hammers, drills, donuts and spray bottles, for the object
    /// reasoner to read their names (`train --stage 2 --grounding-data`); drawn in the Seen size
    /// range and placed in the Seen split, so such a root is no benchmark.
    #[serde(default)]
    pub seen_unknown_per_category: usize,
}

impl Default for LibraryConfig {
    /// 36 Seen + 24 Similar + 20 Unknown = 80 objects (GraspNet: 88).
    fn default() -> Self {
        Self {
            seen_per_category: 3,
            similar_per_category: 2,
            unknown_per_category: 4,
            seen_unknown_per_category: 0,
        }
    }
}

impl LibraryConfig {
    /// The `--quick` library: one instance of each.
    pub fn quick() -> Self {
        Self {
            seen_per_category: 1,
            similar_per_category: 1,
            unknown_per_category: 1,
            seen_unknown_per_category: 0,
        }
    }
}

/// One object of the library with its attributes.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ObjectInfo {
    /// `models/%03d` id.
    pub id: u32,
    /// Category.
    pub category: Category,
    /// Split.
    pub split: ObjectSplit,
    /// Colour name from [`PALETTE`].
    pub colour: String,
    /// Colour RGB.
    pub rgb: [u8; 3],
    /// Size multiplier drawn for the split.
    pub scale: f64,
    /// Main-axis stretch drawn for the split.
    pub aspect: f64,
    /// Seed the shape parameters were drawn from.
    pub shape_seed: u64,
    /// Mass from volume and density, kg.
    pub mass: f64,
    /// For [`Category::Other`]: the mesh file and its longest extent, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mesh_file: Option<(std::path::PathBuf, f64)>,
}

impl ObjectInfo {
    /// Rebuilds the geometry.
    /// Fails only for mesh objects whose file can no longer be read (the error names it).
    pub fn object(&self) -> Result<Object, mmgrasp_data::DataError> {
        if let Some((path, longest)) = &self.mesh_file {
            let solid = super::mesh_solid::MeshSolid::from_file(path, *longest)?;
            return Ok(Object::new(vec![super::object::Part::at_origin(
                super::shape::Shape::Mesh(std::sync::Arc::new(solid)),
            )]));
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.shape_seed);
        Ok(self.category.build(self.scale, self.aspect, &mut rng))
    }
}

/// All objects of a benchmark.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ObjectLibrary {
    /// Objects, id = index.
    pub objects: Vec<ObjectInfo>,
}

/// The streams of mesh objects' sizes and colours: Unknown (held-out) meshes, training meshes.
const MESH_SALT: u64 = 0x6d65_7368;
const TRAINING_MESH_SALT: u64 = 0x7472_6e6d_6573_6801;

fn draw(split: ObjectSplit, rng: &mut impl Rng) -> f64 {
    let (lo, hi) = match split {
        ObjectSplit::Similar => SIMILAR_RANGES[rng.random_range(0..2)],
        _ => SEEN_RANGE,
    };
    rng.random_range(lo..hi)
}

impl ObjectLibrary {
    /// Generates the library: Seen (the training categories', then any of the Unknown categories'),
    /// Similar, then Unknown instances, category by category.
    pub fn generate(config: &LibraryConfig, seed: u64) -> Self {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut plan: Vec<(Category, ObjectSplit)> = Vec::new();
        for (split, n, cats) in [
            (
                ObjectSplit::Seen,
                config.seen_per_category,
                &Category::TRAINING[..],
            ),
            (
                ObjectSplit::Seen,
                config.seen_unknown_per_category,
                &Category::UNKNOWN[..],
            ),
            (
                ObjectSplit::Similar,
                config.similar_per_category,
                &Category::TRAINING[..],
            ),
            (
                ObjectSplit::Unknown,
                config.unknown_per_category,
                &Category::UNKNOWN[..],
            ),
        ] {
            for &c in cats {
                plan.extend(std::iter::repeat_n((c, split), n));
            }
        }
        let objects = plan
            .into_iter()
            .enumerate()
            .map(|(id, (category, split))| {
                let scale = draw(split, &mut rng);
                let aspect = draw(split, &mut rng);
                let colours = category.colours();
                let colour = colours[rng.random_range(0..colours.len())];
                let rgb = PALETTE
                    .iter()
                    .find(|p| p.0 == colour)
                    .map(|p| p.1)
                    .unwrap_or([128, 128, 128]);
                let shape_seed = rng.random();
                let mut info = ObjectInfo {
                    id: id as u32,
                    category,
                    split,
                    colour: colour.into(),
                    rgb,
                    scale,
                    aspect,
                    shape_seed,
                    mass: 0.0,
                    mesh_file: None,
                };
                info.mass = info
                    .object()
                    .expect("procedural objects always build")
                    .volume()
                    * category.density();
                info
            })
            .collect();
        Self { objects }
    }

    /// Appends mesh files as objects of `split` (sorted by path for determinism), each scaled so its
    /// longest extent is drawn in 8-20 cm. Files that fail to load are an error naming the file.
    /// Unknown meshes are the held-out shapes of a benchmark's Unknown scenes; Seen ones join the
    /// training scenes of a root that only Stage 1 reads (their category is [`Category::Other`]).
    pub fn add_meshes(
        &mut self,
        files: &[std::path::PathBuf],
        split: ObjectSplit,
        seed: u64,
    ) -> Result<(), mmgrasp_data::DataError> {
        let mut files = files.to_vec();
        files.sort();
        // Unknown keeps the stream it always had, so roots made before draw the same sizes.
        let salt = match split {
            ObjectSplit::Unknown => MESH_SALT,
            _ => TRAINING_MESH_SALT,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ salt);
        for path in files {
            let longest = rng.random_range(0.08..0.2);
            let solid = super::mesh_solid::MeshSolid::from_file(&path, longest)?;
            let colour = PALETTE[rng.random_range(0..PALETTE.len())];
            let object = Object::new(vec![super::object::Part::at_origin(
                super::shape::Shape::Mesh(std::sync::Arc::new(solid)),
            )]);
            let mass = object.volume() * Category::Other.density();
            self.objects.push(ObjectInfo {
                id: self.objects.len() as u32,
                category: Category::Other,
                split,
                colour: colour.0.into(),
                rgb: colour.1,
                scale: 1.0,
                aspect: 1.0,
                shape_seed: 0,
                mass,
                mesh_file: Some((path, longest)),
            });
        }
        Ok(())
    }

    /// Ids of one split's objects.
    pub fn ids(&self, split: ObjectSplit) -> Vec<u32> {
        self.objects
            .iter()
            .filter(|o| o.split == split)
            .map(|o| o.id)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn library_is_deterministic_and_split_as_specified() {
        let a = ObjectLibrary::generate(&LibraryConfig::default(), 7);
        let b = ObjectLibrary::generate(&LibraryConfig::default(), 7);
        assert_eq!(a.objects.len(), 80);
        assert_eq!(
            serde_json::to_string(&a).unwrap(),
            serde_json::to_string(&b).unwrap()
        );
        for o in &a.objects {
            let in_seen = (SEEN_RANGE.0..SEEN_RANGE.1).contains(&o.scale);
            match o.split {
                ObjectSplit::Seen => assert!(in_seen && Category::TRAINING.contains(&o.category)),
                ObjectSplit::Similar => {
                    assert!(!in_seen && Category::TRAINING.contains(&o.category))
                }
                ObjectSplit::Unknown => assert!(Category::UNKNOWN.contains(&o.category)),
            }
        }
    }

    #[test]
    fn seen_instances_of_unknown_categories_come_after_the_training_ones() {
        let plain = ObjectLibrary::generate(&LibraryConfig::default(), 7);
        let cfg = LibraryConfig {
            seen_unknown_per_category: 2,
            ..LibraryConfig::default()
        };
        let lib = ObjectLibrary::generate(&cfg, 7);
        assert_eq!(lib.objects.len(), 90);
        let seen = lib.ids(ObjectSplit::Seen);
        assert_eq!(seen.len(), 36 + 10);
        // The training categories' Seen instances are drawn first, as in the benchmark's library.
        for (a, b) in plain.objects.iter().zip(&lib.objects).take(36) {
            assert_eq!(
                serde_json::to_string(a).unwrap(),
                serde_json::to_string(b).unwrap()
            );
        }
        for c in Category::UNKNOWN {
            let n = lib
                .objects
                .iter()
                .filter(|o| o.split == ObjectSplit::Seen && o.category == c)
                .count();
            assert_eq!(n, 2, "{c:?}");
        }
        for o in lib.objects.iter().filter(|o| o.split == ObjectSplit::Seen) {
            assert!((SEEN_RANGE.0..SEEN_RANGE.1).contains(&o.scale));
        }
    }

    #[test]
    fn training_meshes_join_the_seen_pool_and_leave_the_unknown_draws_alone() {
        let tmp = tempfile::tempdir().unwrap();
        let cube = tmp.path().join("cube.obj");
        let half = mmgrasp_geometry::Vector3::new(0.5, 0.4, 0.3);
        mmgrasp_data::mesh::write_obj(&cube, &mmgrasp_data::mesh::TriMesh::cuboid(half)).unwrap();
        let files = vec![cube];
        let mut unknown_only = ObjectLibrary::generate(&LibraryConfig::quick(), 3);
        unknown_only
            .add_meshes(&files, ObjectSplit::Unknown, 3)
            .unwrap();
        let mut both = unknown_only.clone();
        both.add_meshes(&files, ObjectSplit::Seen, 3).unwrap();
        let (held_out, trained) = (
            &both.objects[both.objects.len() - 2],
            both.objects.last().unwrap(),
        );
        assert_eq!(
            serde_json::to_string(held_out).unwrap(),
            serde_json::to_string(unknown_only.objects.last().unwrap()).unwrap()
        );
        assert_eq!(
            (trained.split, trained.category),
            (ObjectSplit::Seen, Category::Other)
        );
        assert!(both.ids(ObjectSplit::Seen).contains(&trained.id));
        assert!(!both.ids(ObjectSplit::Unknown).contains(&trained.id));
        // Its own stream: not the held-out copy's size.
        assert_ne!(held_out.mesh_file, trained.mesh_file);
        assert!(trained.object().unwrap().volume() > 0.0);
    }

    #[test]
    fn every_category_has_realistic_size_and_mass() {
        let lib = ObjectLibrary::generate(&LibraryConfig::quick(), 1);
        for o in lib
            .objects
            .iter()
            .filter(|o| o.split != ObjectSplit::Similar)
        {
            let (lo, hi) = o.object().unwrap().bounds();
            let ext = hi - lo;
            let (min, max) = (ext.min(), ext.max());
            assert!(
                (0.01..=0.09).contains(&min),
                "{:?}: thinnest extent {min}",
                o.category
            );
            assert!(
                (0.03..=0.25).contains(&max),
                "{:?}: longest extent {max}",
                o.category
            );
            assert!(
                o.mass > 0.005 && o.mass < 1.5,
                "{:?}: mass {}",
                o.category,
                o.mass
            );
        }
    }
}
