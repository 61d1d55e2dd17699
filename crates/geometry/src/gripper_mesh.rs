//! The gripper as a triangle mesh, for viewers (Open3D, rerun, three.js, matplotlib): the boxes of
//! the collision model ([`GripperModel`]) placed at a grasp, plus a stem behind the palm where
//! the arm would attach (drawn only; the evaluator does not check it).

use nalgebra::{Point3, Vector3};

use crate::grasp::Grasp;
use crate::gripper::GripperModel;

/// Length of the stem behind the palm, m (the browser viewer draws the same 4 cm).
pub const STEM_LENGTH_M: f64 = 0.04;

/// Triangles over shared vertices.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriangleMesh {
    /// Vertices, m, in the grasp's frame.
    pub vertices: Vec<Point3<f64>>,
    /// Vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl TriangleMesh {
    /// Appends `other` (its indices shifted past this mesh's vertices).
    pub fn append(&mut self, other: &TriangleMesh) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
    }

    /// An axis-aligned box `[lo, hi]` (gripper frame) mapped by `to_frame`.
    fn push_box(
        &mut self,
        lo: [f64; 3],
        hi: [f64; 3],
        to_frame: impl Fn(Vector3<f64>) -> Point3<f64>,
    ) {
        let base = self.vertices.len() as u32;
        // Corner k has x from bit 0, y from bit 1, z from bit 2.
        for k in 0..8u32 {
            let pick = |axis: u32| {
                if k >> axis & 1 == 0 {
                    lo[axis as usize]
                } else {
                    hi[axis as usize]
                }
            };
            self.vertices
                .push(to_frame(Vector3::new(pick(0), pick(1), pick(2))));
        }
        const FACES: [[u32; 4]; 6] = [
            [0, 4, 6, 2], // x = lo
            [1, 3, 7, 5], // x = hi
            [0, 1, 5, 4], // y = lo
            [2, 6, 7, 3], // y = hi
            [0, 2, 3, 1], // z = lo
            [4, 5, 7, 6], // z = hi
        ];
        for [a, b, c, d] in FACES {
            self.triangles.push([base + a, base + b, base + c]);
            self.triangles.push([base + a, base + c, base + d]);
        }
    }
}

/// The gripper of `model` at `grasp`: two fingers, the palm and the stem, as four boxes (32
/// vertices, 48 triangles) in the grasp's frame. The fingers and the palm are exactly the regions
/// [`GripperModel::check`] tests (x approach, y closing, z height).
pub fn gripper_mesh(grasp: &Grasp, model: &GripperModel) -> TriangleMesh {
    let (w, d, fw) = (grasp.width, grasp.depth, model.finger_width);
    let hh = model.height / 2.0;
    let palm_back = -(model.depth_base + fw);
    let (r, t) = (grasp.rotation, grasp.translation);
    let to_frame = |p: Vector3<f64>| t + r * p;
    let mut mesh = TriangleMesh::default();
    for side in [-1.0, 1.0] {
        let (a, b) = (side * w / 2.0, side * (w / 2.0 + fw));
        mesh.push_box(
            [-model.depth_base, a.min(b), -hh],
            [d, a.max(b), hh],
            to_frame,
        );
    }
    mesh.push_box(
        [palm_back, -(w / 2.0 + fw), -hh],
        [-model.depth_base, w / 2.0 + fw, hh],
        to_frame,
    );
    mesh.push_box(
        [palm_back - STEM_LENGTH_M, -fw / 2.0, -hh],
        [palm_back, fw / 2.0, hh],
        to_frame,
    );
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn fingers_are_the_collision_regions() {
        let r = Matrix3::from_columns(&[Vector3::z(), Vector3::y(), -Vector3::x()]);
        let g = Grasp::new(r, Point3::new(0.1, 0.0, 0.5), 0.06, 0.02);
        let model = GripperModel::default();
        let m = gripper_mesh(&g, &model);
        assert_eq!((m.vertices.len(), m.triangles.len()), (32, 48));
        // Every box corner of the fingers lies on the boundary of the checked region: a point a
        // hair inside the first finger's centre collides, one between the fingers does not.
        let centre = |b: usize| {
            m.vertices[8 * b..8 * b + 8]
                .iter()
                .fold(Vector3::zeros(), |s, p| s + p.coords)
                / 8.0
        };
        let finger = Point3::from(centre(0));
        assert!(model.check(&g, &[finger]).collision);
        let between = Point3::from(g.translation.coords + 0.01 * Vector3::z());
        assert!(!model.check(&g, &[between]).collision);
        // Outward normals: each triangle's normal points away from its box's centre.
        for (i, t) in m.triangles.iter().enumerate() {
            let [a, b, c] = t.map(|k| m.vertices[k as usize]);
            let n = (b - a).cross(&(c - a));
            assert!(n.dot(&(a.coords - centre(i / 12))) > 0.0, "triangle {i}");
        }
    }
}
