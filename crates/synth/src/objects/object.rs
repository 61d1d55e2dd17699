//! An object: a union of posed primitives, with its SDF, mesh and surface samples.

use mmgrasp_data::TriMesh;
use mmgrasp_geometry::{Isometry3, OutOfGrid, Point3, Sdf, Vector3};
use rand::{Rng, SeedableRng};

use super::shape::Shape;

/// SDF voxel size, m (GraspNet's are of this order).
pub const SDF_RESOLUTION_M: f64 = 0.002;
/// Grid margin around the object, m.
pub const SDF_MARGIN_M: f64 = 0.02;
/// Noise added to the SDF, m: breaks the official planar zero-crossing quirk on flat faces.
pub const SDF_NOISE_M: f64 = 1e-6;
/// Surface samples written to `nontextured.ply`.
pub const MODEL_POINTS: usize = 20_000;
/// A sample is dropped when it lies this far inside another part, m.
const BURIED_M: f64 = 1e-4;

/// A primitive placed in the object frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Part {
    /// The solid.
    pub shape: Shape,
    /// Part → object pose.
    pub pose: Isometry3<f64>,
}

impl Part {
    /// A part at the object origin.
    pub fn at_origin(shape: Shape) -> Self {
        Self {
            shape,
            pose: Isometry3::identity(),
        }
    }

    /// A part placed by translation and axis-angle rotation.
    pub fn placed(shape: Shape, translation: Vector3<f64>, axis_angle: Vector3<f64>) -> Self {
        Self {
            shape,
            pose: Isometry3::new(translation, axis_angle),
        }
    }

    fn sdf(&self, p: &Point3<f64>) -> f64 {
        self.shape.sdf(&self.pose.inverse_transform_point(p))
    }
}

/// A rigid object: a union of parts, centred so its bounding box is centred at the origin.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    /// The parts.
    pub parts: Vec<Part>,
}

impl Object {
    /// Builds an object and re-centres it on its bounding-box centre.
    pub fn new(parts: Vec<Part>) -> Self {
        let mut o = Self { parts };
        let (lo, hi) = o.bounds();
        let c = (lo.coords + hi.coords) / 2.0;
        for p in &mut o.parts {
            p.pose.translation.vector -= c;
        }
        o
    }

    /// Signed distance, m: the minimum over the parts.
    pub fn sdf(&self, p: &Point3<f64>) -> f64 {
        self.parts
            .iter()
            .map(|q| q.sdf(p))
            .fold(f64::INFINITY, f64::min)
    }

    /// Every part's mesh in the object frame, concatenated (overlaps are hidden inside the union).
    pub fn mesh(&self) -> TriMesh {
        let mut out = TriMesh::default();
        for part in &self.parts {
            let m = part.shape.mesh();
            let base = out.vertices.len() as u32;
            out.vertices
                .extend(m.vertices.iter().map(|v| part.pose * v));
            out.faces
                .extend(m.faces.iter().map(|f| f.map(|i| i + base)));
        }
        out
    }

    /// Meshes of the parts, each in the object frame (for convex colliders).
    pub fn part_meshes(&self) -> Vec<TriMesh> {
        self.parts
            .iter()
            .map(|part| {
                let m = part.shape.mesh();
                TriMesh {
                    vertices: m.vertices.iter().map(|v| part.pose * v).collect(),
                    faces: m.faces,
                }
            })
            .collect()
    }

    /// Axis-aligned bounds of the mesh.
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        let m = self.mesh();
        let mut lo = Point3::from(Vector3::repeat(f64::INFINITY));
        let mut hi = Point3::from(Vector3::repeat(f64::NEG_INFINITY));
        for v in &m.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        (lo, hi)
    }

    /// `n` points on the union's surface (area-weighted over the parts; samples buried in another part
    /// are dropped and redrawn), from `seed`.
    pub fn surface_points(&self, n: usize, seed: u64) -> Vec<Point3<f64>> {
        let mesh = self.mesh();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut out = Vec::with_capacity(n);
        let mut attempts = 0;
        while out.len() < n && attempts < 20 {
            for p in mesh.sample_surface(n, rng.random()) {
                if out.len() < n && self.sdf(&p) > -BURIED_M {
                    out.push(p);
                }
            }
            attempts += 1;
        }
        out
    }

    /// The object's SDF on a grid, as written to `textured.sdf`.
    pub fn grid_sdf(&self, seed: u64, out_of_grid: OutOfGrid) -> Result<Sdf, String> {
        let (lo, hi) = self.bounds();
        let origin = lo.coords - Vector3::repeat(SDF_MARGIN_M);
        let dims = [0, 1, 2]
            .map(|a| ((hi[a] - lo[a] + 2.0 * SDF_MARGIN_M) / SDF_RESOLUTION_M).ceil() as usize + 1);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        Sdf::from_fn(
            dims,
            origin,
            SDF_RESOLUTION_M,
            |p| self.sdf(p) + SDF_NOISE_M * rng.random_range(-1.0..1.0),
            out_of_grid,
        )
    }

    /// Enclosed volume, m³ (voxel count of the grid SDF at 2 mm).
    pub fn volume(&self) -> f64 {
        let (lo, hi) = self.bounds();
        let r = SDF_RESOLUTION_M;
        let n = [0, 1, 2].map(|a| ((hi[a] - lo[a]) / r).ceil() as usize + 1);
        let mut inside = 0usize;
        for k in 0..n[2] {
            for j in 0..n[1] {
                for i in 0..n[0] {
                    let p = lo + r * Vector3::new(i as f64 + 0.5, j as f64 + 0.5, k as f64 + 0.5);
                    if self.sdf(&p) < 0.0 {
                        inside += 1;
                    }
                }
            }
        }
        inside as f64 * r * r * r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn union_sdf_surface_and_volume() {
        let o = Object::new(vec![
            Part::at_origin(Shape::Cuboid {
                half: Vector3::new(0.03, 0.03, 0.03),
            }),
            Part::placed(
                Shape::Sphere { radius: 0.02 },
                Vector3::new(0.03, 0.0, 0.0),
                Vector3::zeros(),
            ),
        ]);
        let (lo, hi) = o.bounds();
        assert!(((lo.coords + hi.coords) / 2.0).norm() < 1e-12, "centred");
        for p in o.surface_points(500, 3) {
            assert!(o.sdf(&p).abs() < 2e-3, "{p}: {}", o.sdf(&p));
        }
        let v = o.volume();
        let expect = 0.06f64.powi(3) + 0.5 * 4.0 / 3.0 * std::f64::consts::PI * 0.02f64.powi(3);
        assert!((v - expect).abs() / expect < 0.05, "{v} vs {expect}");
        let sdf = o.grid_sdf(1, OutOfGrid::AllSurface).unwrap();
        assert!(sdf.dims().iter().all(|&d| d > 30));
    }
}
