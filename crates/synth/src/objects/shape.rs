//! Primitive solids with exact (or near-exact) signed distances and triangle meshes.
//!
//! Objects are unions of posed primitives: the union's SDF is the minimum of the parts' (exact outside,
//! a lower bound of the depth inside), which is what the grasp labeller and the official text SDF need.

use std::f64::consts::PI;

use mmgrasp_data::TriMesh;
use mmgrasp_geometry::{Point3, Vector3};
use nalgebra::Vector2;

/// Angular segments of round meshes.
pub const ROUND_SEGMENTS: usize = 32;

/// A primitive solid in its own frame (round shapes are symmetric about z).
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Axis-aligned box with half extents.
    Cuboid { half: Vector3<f64> },
    /// Cylinder along z.
    Cylinder { radius: f64, half_height: f64 },
    /// Sphere.
    Sphere { radius: f64 },
    /// Ellipsoid with semi-axes along x, y, z.
    Ellipsoid { radii: Vector3<f64> },
    /// Torus about z: tube of radius `minor` around a circle of radius `major`.
    Torus { major: f64, minor: f64 },
    /// Solid of revolution about z of a closed polygon in the (ρ, z) half-plane (ρ ≥ 0), listed
    /// counter-clockwise; edges on the axis (ρ = 0 at both ends) are interior, not surface.
    Lathe { profile: Vec<[f64; 2]> },
    /// A closed mesh loaded from a file.
    Mesh(std::sync::Arc<super::mesh_solid::MeshSolid>),
}

fn on_axis(a: &[f64; 2], b: &[f64; 2]) -> bool {
    a[0].abs() < 1e-12 && b[0].abs() < 1e-12
}

/// Signed distance to a closed (ρ, z) polygon, ignoring edges on the axis for the distance.
fn polygon_sdf(poly: &[[f64; 2]], q: Vector2<f64>) -> f64 {
    let mut best = f64::INFINITY;
    let mut inside = false;
    let n = poly.len();
    for i in 0..n {
        let (a, b) = (poly[i], poly[(i + 1) % n]);
        let (va, vb) = (Vector2::new(a[0], a[1]), Vector2::new(b[0], b[1]));
        if (va.y > q.y) != (vb.y > q.y) && q.x < (vb.x - va.x) * (q.y - va.y) / (vb.y - va.y) + va.x
        {
            inside = !inside;
        }
        if on_axis(&a, &b) {
            continue;
        }
        let e = vb - va;
        let t = ((q - va).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
        best = best.min((q - (va + t * e)).norm());
    }
    if inside {
        -best
    } else {
        best
    }
}

impl Shape {
    /// Signed distance at a point of the shape's frame, m.
    pub fn sdf(&self, p: &Point3<f64>) -> f64 {
        match self {
            Shape::Cuboid { half } => {
                let q = p.coords.abs() - half;
                q.map(|v| v.max(0.0)).norm() + q.max().min(0.0)
            }
            Shape::Cylinder {
                radius,
                half_height,
            } => {
                let d = Vector2::new(p.xy().coords.norm() - radius, p.z.abs() - half_height);
                d.map(|v| v.max(0.0)).norm() + d.max().min(0.0)
            }
            Shape::Sphere { radius } => p.coords.norm() - radius,
            Shape::Ellipsoid { radii } => {
                let k0 = p.coords.component_div(radii).norm();
                let k1 = p.coords.component_div(&radii.component_mul(radii)).norm();
                if k1 < 1e-12 {
                    -radii.min()
                } else {
                    k0 * (k0 - 1.0) / k1
                }
            }
            Shape::Torus { major, minor } => {
                Vector2::new(p.xy().coords.norm() - major, p.z).norm() - minor
            }
            Shape::Lathe { profile } => {
                polygon_sdf(profile, Vector2::new(p.xy().coords.norm(), p.z))
            }
            Shape::Mesh(m) => m.sdf(p),
        }
    }

    /// A closed triangle mesh of the surface.
    pub fn mesh(&self) -> TriMesh {
        match self {
            Shape::Cuboid { half } => TriMesh::cuboid(*half),
            Shape::Cylinder {
                radius,
                half_height,
            } => revolve(&[
                [0.0, -half_height],
                [*radius, -half_height],
                [*radius, *half_height],
                [0.0, *half_height],
            ]),
            Shape::Sphere { radius } => revolve(&arc(*radius)),
            Shape::Ellipsoid { radii } => {
                let mut m = revolve(&arc(1.0));
                for v in &mut m.vertices {
                    v.coords.component_mul_assign(radii);
                }
                m
            }
            Shape::Torus { major, minor } => {
                let ring: Vec<[f64; 2]> = (0..ROUND_SEGMENTS)
                    .map(|i| {
                        let a = 2.0 * PI * i as f64 / ROUND_SEGMENTS as f64;
                        [major + minor * a.cos(), minor * a.sin()]
                    })
                    .collect();
                revolve(&ring)
            }
            Shape::Lathe { profile } => revolve(profile),
            Shape::Mesh(m) => m.mesh.clone(),
        }
    }
}

/// A half circle from the south to the north pole, (ρ, z), radius `r`.
fn arc(r: f64) -> Vec<[f64; 2]> {
    let n = ROUND_SEGMENTS / 2;
    (0..=n)
        .map(|i| {
            let a = -PI / 2.0 + PI * i as f64 / n as f64;
            [
                if i == 0 || i == n { 0.0 } else { r * a.cos() },
                r * a.sin(),
            ]
        })
        .collect()
}

/// Revolves a closed (ρ, z) polygon about z into a mesh; edges on the axis are skipped and vertices
/// on the axis are shared.
pub fn revolve(profile: &[[f64; 2]]) -> TriMesh {
    let seg = ROUND_SEGMENTS;
    let mut mesh = TriMesh::default();
    let mut ring_start = Vec::with_capacity(profile.len());
    for p in profile {
        ring_start.push(mesh.vertices.len() as u32);
        if p[0].abs() < 1e-12 {
            mesh.vertices.push(Point3::new(0.0, 0.0, p[1]));
        } else {
            for s in 0..seg {
                let a = 2.0 * PI * s as f64 / seg as f64;
                mesh.vertices
                    .push(Point3::new(p[0] * a.cos(), p[0] * a.sin(), p[1]));
            }
        }
    }
    let idx = |k: usize, s: usize| -> u32 {
        if profile[k][0].abs() < 1e-12 {
            ring_start[k]
        } else {
            ring_start[k] + (s % seg) as u32
        }
    };
    let n = profile.len();
    for k in 0..n {
        let k2 = (k + 1) % n;
        if on_axis(&profile[k], &profile[k2]) {
            continue;
        }
        for s in 0..seg {
            let (a, b, c, d) = (idx(k, s), idx(k, s + 1), idx(k2, s + 1), idx(k2, s));
            if a != b {
                mesh.faces.push([a, b, c]);
            }
            if c != d {
                mesh.faces.push([a, c, d]);
            }
        }
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4 cm-radius, 10 cm-tall open cup with 4 mm walls.
    fn cup() -> Shape {
        Shape::Lathe {
            profile: vec![
                [0.0, 0.0],
                [0.04, 0.0],
                [0.04, 0.1],
                [0.036, 0.1],
                [0.036, 0.004],
                [0.0, 0.004],
            ],
        }
    }

    fn check_mesh_on_surface(shape: &Shape, tol: f64) {
        let m = shape.mesh();
        assert!(!m.faces.is_empty());
        for v in &m.vertices {
            assert!(
                shape.sdf(v).abs() < tol,
                "{shape:?}: vertex {v} at sdf {}",
                shape.sdf(v)
            );
        }
    }

    #[test]
    fn meshes_lie_on_their_zero_sets() {
        check_mesh_on_surface(
            &Shape::Cuboid {
                half: Vector3::new(0.02, 0.03, 0.04),
            },
            1e-12,
        );
        check_mesh_on_surface(
            &Shape::Cylinder {
                radius: 0.03,
                half_height: 0.05,
            },
            1e-12,
        );
        check_mesh_on_surface(&Shape::Sphere { radius: 0.03 }, 1e-12);
        check_mesh_on_surface(
            &Shape::Torus {
                major: 0.04,
                minor: 0.01,
            },
            1e-12,
        );
        check_mesh_on_surface(
            &Shape::Ellipsoid {
                radii: Vector3::new(0.02, 0.03, 0.05),
            },
            2e-3,
        );
        let cup = cup();
        check_mesh_on_surface(&cup, 1e-12);
    }

    #[test]
    fn signs_and_distances() {
        let cyl = Shape::Cylinder {
            radius: 0.03,
            half_height: 0.05,
        };
        assert!((cyl.sdf(&Point3::origin()) + 0.03).abs() < 1e-12);
        assert!((cyl.sdf(&Point3::new(0.05, 0.0, 0.0)) - 0.02).abs() < 1e-12);
        let cup = cup();
        // Inside the cup's cavity is outside the solid; in the wall is inside.
        assert!(cup.sdf(&Point3::new(0.0, 0.0, 0.05)) > 0.03);
        assert!(cup.sdf(&Point3::new(0.038, 0.0, 0.05)) < 0.0);
        // Near the axis inside the solid base the axis edge does not count as surface.
        assert!((cup.sdf(&Point3::new(0.0, 0.0, 0.002)) + 0.002).abs() < 1e-12);
        let torus = Shape::Torus {
            major: 0.04,
            minor: 0.01,
        };
        assert!((torus.sdf(&Point3::new(0.04, 0.0, 0.0)) + 0.01).abs() < 1e-12);
    }
}
