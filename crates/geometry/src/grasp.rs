//! One parallel-jaw grasp in the GraspNet 17-column layout.

use nalgebra::{
    Isometry3, Matrix3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3,
};

/// Number of columns of a GraspNet grasp row.
pub const GRASP_COLUMNS: usize = 17;
/// Object id of a prediction (not yet assigned to an object).
pub const UNASSIGNED_OBJECT: i32 = -1;
/// Finger height the GraspNet layout stores by default, m (the evaluator ignores the column).
pub const DEFAULT_HEIGHT: f64 = 0.02;

/// A parallel-jaw grasp: `[score, width, height, depth, R (3x3 row-major), t (3), object_id]`.
///
/// `rotation` columns are the gripper axes in the frame of `translation` (camera frame for predictions):
/// x = approach, y = closing axis, z = height axis. It is kept as read (a prediction file may hold a
/// slightly non-orthonormal matrix, and the evaluator must see exactly what the file says).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// Ranking score (higher first); only the order matters to the evaluator.
    pub score: f64,
    /// Jaw opening, m.
    pub width: f64,
    /// Finger height, m (ignored by the evaluator, which uses 0.02).
    pub height: f64,
    /// Finger insertion along the approach axis, m.
    pub depth: f64,
    /// Gripper axes as columns (approach, closing, height).
    pub rotation: Matrix3<f64>,
    /// Grasp point, m.
    pub translation: Point3<f64>,
    /// Object index, [`UNASSIGNED_OBJECT`] for predictions.
    pub object_id: i32,
}

impl Grasp {
    /// Builds a grasp from a rotation and a translation with the given jaw parameters.
    pub fn new(rotation: Matrix3<f64>, translation: Point3<f64>, width: f64, depth: f64) -> Self {
        Self {
            score: 0.0,
            width,
            height: DEFAULT_HEIGHT,
            depth,
            rotation,
            translation,
            object_id: UNASSIGNED_OBJECT,
        }
    }

    /// Sets the score (builder style).
    pub fn with_score(mut self, score: f64) -> Self {
        self.score = score;
        self
    }

    /// Reads one 17-column row. `rotation` is row-major in columns 4..13.
    pub fn from_row(row: &[f64; GRASP_COLUMNS]) -> Self {
        Self {
            score: row[0],
            width: row[1],
            height: row[2],
            depth: row[3],
            rotation: Matrix3::from_row_slice(&row[4..13]),
            translation: Point3::new(row[13], row[14], row[15]),
            object_id: row[16] as i32,
        }
    }

    /// Writes the 17-column row; `from_row(&g.to_row()) == g` exactly.
    pub fn to_row(&self) -> [f64; GRASP_COLUMNS] {
        let mut row = [0.0; GRASP_COLUMNS];
        row[0] = self.score;
        row[1] = self.width;
        row[2] = self.height;
        row[3] = self.depth;
        for r in 0..3 {
            for c in 0..3 {
                row[4 + 3 * r + c] = self.rotation[(r, c)];
            }
        }
        row[13] = self.translation.x;
        row[14] = self.translation.y;
        row[15] = self.translation.z;
        row[16] = f64::from(self.object_id);
        row
    }

    /// Approach axis (gripper x), as stored.
    pub fn approach(&self) -> Vector3<f64> {
        self.rotation.column(0).into_owned()
    }

    /// Closing axis (gripper y: from the jaw at `-width/2` to the one at `+width/2`), as stored.
    pub fn closing_axis(&self) -> Vector3<f64> {
        self.rotation.column(1).into_owned()
    }

    /// The point the jaws close around: `t + depth · approach`.
    pub fn jaw_center(&self) -> Point3<f64> {
        self.translation + self.depth * self.approach()
    }

    /// The nearest proper rotation to `rotation` (SVD projection), for poses and quaternions.
    pub fn orthonormal_rotation(&self) -> Rotation3<f64> {
        Rotation3::from_matrix_eps(&self.rotation, 1e-12, 100, Rotation3::identity())
    }

    /// Gripper → parent frame rigid pose.
    pub fn pose(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.translation.coords),
            UnitQuaternion::from_rotation_matrix(&self.orthonormal_rotation()),
        )
    }

    /// The pose as a homogeneous 4x4 matrix, with the stored rotation entries unchanged.
    pub fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rotation);
        m.fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&self.translation.coords);
        m
    }

    /// Builds a grasp from a homogeneous 4x4 gripper pose.
    pub fn from_matrix(pose: &Matrix4<f64>, width: f64, depth: f64) -> Self {
        let rotation = pose.fixed_view::<3, 3>(0, 0).into_owned();
        let t = pose.fixed_view::<3, 1>(0, 3);
        Self::new(rotation, Point3::new(t[0], t[1], t[2]), width, depth)
    }

    /// Orientation as a unit quaternion (w, x, y, z via nalgebra's accessors).
    pub fn quaternion(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_rotation_matrix(&self.orthonormal_rotation())
    }

    /// Builds a grasp from a quaternion orientation.
    pub fn from_quaternion(
        q: &UnitQuaternion<f64>,
        translation: Point3<f64>,
        width: f64,
        depth: f64,
    ) -> Self {
        Self::new(
            q.to_rotation_matrix().into_inner(),
            translation,
            width,
            depth,
        )
    }

    /// The same grasp expressed in another frame: `T · grasp` where `T` maps this frame to the new one.
    pub fn transformed(&self, transform: &Isometry3<f64>) -> Self {
        let r = transform.rotation.to_rotation_matrix().into_inner();
        Self {
            rotation: r * self.rotation,
            translation: transform * self.translation,
            ..*self
        }
    }

    /// True when every column is a finite number.
    pub fn is_finite(&self) -> bool {
        self.to_row().iter().all(|v| v.is_finite())
    }

    /// Rotation angle between two grasps' orientations, `acos((tr(R_a R_bᵀ) - 1) / 2)`, radians.
    pub fn rotation_angle_to(&self, other: &Grasp) -> f64 {
        let trace = (self.rotation * other.rotation.transpose()).trace();
        ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn arb_rotation() -> impl Strategy<Value = Rotation3<f64>> {
        (-3.0..3.0f64, -1.5..1.5f64, -3.0..3.0f64)
            .prop_map(|(r, p, y)| Rotation3::from_euler_angles(r, p, y))
    }

    proptest! {
        #[test]
        fn row_round_trip_is_exact(rot in arb_rotation(), t in proptest::array::uniform3(-1.0..1.0f64),
                                   w in 0.0..0.1f64, d in 0.0..0.04f64, s in -1.0..1.0f64, id in -1..88i32) {
            let mut g = Grasp::new(rot.into_inner(), Point3::from(t), w, d).with_score(s);
            g.object_id = id;
            prop_assert_eq!(Grasp::from_row(&g.to_row()), g);
        }

        #[test]
        fn quaternion_and_matrix_round_trip(rot in arb_rotation(), t in proptest::array::uniform3(-1.0..1.0f64)) {
            let g = Grasp::new(rot.into_inner(), Point3::from(t), 0.05, 0.02);
            let q = Grasp::from_quaternion(&g.quaternion(), g.translation, 0.05, 0.02);
            prop_assert!((q.rotation - g.rotation).abs().max() < 1e-9);
            let m = Grasp::from_matrix(&g.to_matrix(), 0.05, 0.02);
            prop_assert_eq!(m, g);
            prop_assert!((g.pose().to_homogeneous() - g.to_matrix()).abs().max() < 1e-9);
        }

        #[test]
        fn rotation_angle_matches_axis_angle(rot in arb_rotation(), angle in 0.0..3.0f64) {
            let a = Grasp::new(rot.into_inner(), Point3::origin(), 0.05, 0.02);
            let delta = Rotation3::from_axis_angle(&Vector3::z_axis(), angle);
            let b = Grasp::new((rot * delta).into_inner(), Point3::origin(), 0.05, 0.02);
            prop_assert!((a.rotation_angle_to(&b) - angle).abs() < 1e-6);
        }
    }

    #[test]
    fn jaw_center_lies_depth_along_approach() {
        let g = Grasp::new(Matrix3::identity(), Point3::new(0.1, 0.2, 0.3), 0.05, 0.02);
        assert!((g.jaw_center() - Point3::new(0.12, 0.2, 0.3)).norm() < 1e-15);
    }
}
