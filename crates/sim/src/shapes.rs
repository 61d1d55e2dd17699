//! Physics shapes of the library's objects: convex pieces for rapier. Convex parts (boxes,
//! cylinders, spheres, ellipsoids, lathes with a convex profile) are their own hull; hollow and
//! holed parts (cups, mugs, bowls, plates, handles, loaded meshes) are split by parry's V-HACD. A
//! single hull of a bowl is a solid dome: fingers could neither reach inside the rim nor grip the
//! wall, and every rim grasp of the labels missed.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use mmgrasp_geometry::Point3;
use mmgrasp_synth::objects::object::{Object, Part};
use mmgrasp_synth::objects::shape::Shape;
use rapier3d::parry::transformation::vhacd::VHACDParameters;
use rapier3d::prelude::*;

/// V-HACD voxel resolution along the part's longest side (64: ~2 mm voxels on a 15 cm bowl, whose
/// walls are 5 mm; 128 took 4x longer for the same piece count).
pub const VHACD_RESOLUTION: u32 = 64;
/// V-HACD's largest concavity per piece (relative; 0.001-0.005 is the robotics range).
pub const VHACD_CONCAVITY: f32 = 0.005;

/// Convex pieces of one object (vertices in the object frame, m).
pub type Pieces = Arc<Vec<Vec<Point3<f64>>>>;

/// Whether a part's solid is convex, so that its mesh's hull is exact.
fn is_convex(shape: &Shape) -> bool {
    match shape {
        Shape::Cuboid { .. }
        | Shape::Cylinder { .. }
        | Shape::Sphere { .. }
        | Shape::Ellipsoid { .. } => true,
        Shape::Lathe { profile } => {
            // A counter-clockwise profile with no right turn revolves to a convex solid.
            let n = profile.len();
            (0..n).all(|i| {
                let (a, b, c) = (profile[i], profile[(i + 1) % n], profile[(i + 2) % n]);
                (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]) >= -1e-12
            })
        }
        Shape::Torus { .. } | Shape::Mesh(_) => false,
    }
}

fn part_pieces(part: &Part) -> Vec<Vec<Point3<f64>>> {
    let mesh = part.shape.mesh();
    let placed: Vec<Point3<f64>> = mesh.vertices.iter().map(|v| part.pose * v).collect();
    if is_convex(&part.shape) {
        return vec![placed];
    }
    let vertices: Vec<Vector> = placed
        .iter()
        .map(|p| Vector::new(p.x as f32, p.y as f32, p.z as f32))
        .collect();
    let params = VHACDParameters {
        resolution: VHACD_RESOLUTION,
        concavity: VHACD_CONCAVITY,
        ..Default::default()
    };
    let shape = SharedShape::convex_decomposition_with_params(&vertices, &mesh.faces, &params);
    let Some(compound) = shape.as_compound() else {
        return vec![placed];
    };
    compound
        .shapes()
        .iter()
        .filter_map(|(pose, s)| {
            let hull = s.as_convex_polyhedron()?;
            Some(
                hull.points()
                    .iter()
                    .map(|p| {
                        let q = *pose * *p;
                        Point3::new(f64::from(q.x), f64::from(q.y), f64::from(q.z))
                    })
                    .collect(),
            )
        })
        .collect()
}

/// The convex pieces of an object, decomposed once and kept for the process (the decomposition is
/// a pure function of the object; ~0.2-0.4 s per hollow part on one core). Keyed by the library id
/// and the object's own mesh, so that two libraries in one process never share an entry.
pub fn physics_pieces(id: u32, object: &Object) -> Pieces {
    use std::hash::{Hash, Hasher};
    static CACHE: OnceLock<Mutex<HashMap<(u32, u64), Pieces>>> = OnceLock::new();
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for m in object.part_meshes() {
        for v in &m.vertices {
            v.coords.iter().for_each(|c| c.to_bits().hash(&mut h));
        }
    }
    let key = (id, h.finish());
    let cache = CACHE.get_or_init(Default::default);
    if let Some(p) = cache.lock().expect("pieces cache").get(&key) {
        return p.clone();
    }
    let pieces: Pieces = Arc::new(object.parts.iter().flat_map(part_pieces).collect());
    cache
        .lock()
        .expect("pieces cache")
        .insert(key, pieces.clone());
    pieces
}

/// The corners of a cube of half side `half`, m, centred at the origin (a physics piece for tests).
#[cfg(test)]
pub(crate) fn cube(half: f64) -> Vec<Point3<f64>> {
    let mut v = Vec::new();
    for x in [-half, half] {
        for y in [-half, half] {
            for z in [-half, half] {
                v.push(Point3::new(x, y, z));
            }
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmgrasp_synth::objects::{Category, LibraryConfig, ObjectLibrary};

    #[test]
    fn a_bowl_is_hollow_and_a_box_is_one_hull() {
        let lib = ObjectLibrary::generate(&LibraryConfig::quick(), 0);
        let find = |c: Category| lib.objects.iter().find(|o| o.category == c).unwrap();
        let bowl = find(Category::Bowl);
        let pieces = physics_pieces(bowl.id, &bowl.object().unwrap());
        assert!(pieces.len() > 4, "{} pieces", pieces.len());
        // The bowl's centre, halfway up, lies in no piece (it is inside the hollow).
        let object = bowl.object().unwrap();
        let (lo, hi) = object.bounds();
        let centre = nalgebra::center(&lo, &hi);
        assert!(object.sdf(&centre) > 0.0, "the centre is outside the solid");
        for piece in pieces.iter() {
            let pts: Vec<Vector> = piece
                .iter()
                .map(|p| Vector::new(p.x as f32, p.y as f32, p.z as f32))
                .collect();
            let hull = SharedShape::convex_hull(&pts).unwrap();
            let c = Vector::new(centre.x as f32, centre.y as f32, centre.z as f32);
            assert!(
                !hull.contains_point(&Pose::IDENTITY, c),
                "a piece fills the hollow"
            );
        }
        let cube = find(Category::Box);
        assert_eq!(physics_pieces(cube.id, &cube.object().unwrap()).len(), 1);
    }
}
