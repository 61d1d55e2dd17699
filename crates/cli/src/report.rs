//! The JSON answer of `mmgrasp predict --json` and `POST /v1/grasps`: ranked grasps as 4x4 poses
//! and quaternions, in the camera or the robot base frame, for the configured gripper.

use mmgrasp_geometry::gripper_spec::{ApproachAxis, GripperSpec};
use mmgrasp_geometry::{Grasp, Matrix3, Matrix4, Rotation3, UnitQuaternion, Vector3};
use mmgrasp_sensor::Frame;
use serde::{Deserialize, Serialize};

/// One grasp of the answer.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct GraspOut {
    /// 0 = best (with an instruction: the chosen one).
    pub rank: usize,
    /// The geometric branch's score.
    pub score: f64,
    /// With an instruction: the policy's probability (eq. 8).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub probability: Option<f64>,
    /// Jaw opening, m.
    pub width_m: f64,
    /// Finger insertion past the grasp point along the approach, m.
    pub depth_m: f64,
    /// Grasp point (between the jaws, `depth_m` behind the fingertips' closing line), m.
    pub position_m: [f64; 3],
    /// Orientation of the gripper axes `[x, y, z, w]` (ROS order), per `approach_axis`.
    pub quaternion_xyzw: [f64; 4],
    /// Gripper pose, row-major 4x4: columns are the gripper axes, the last the grasp point.
    pub pose: [[f64; 4]; 4],
    /// The robot TCP's pose: `pose` moved back along the approach by the gripper's `tcp_offset_m`.
    pub tcp_pose: [[f64; 4]; 4],
    /// Unit approach direction.
    pub approach: [f64; 3],
    /// Unit closing direction (jaw at −width/2 to jaw at +width/2).
    pub closing: [f64; 3],
    /// With an instruction: the object box the grasp lies in.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub object: Option<usize>,
    /// With a segmentation map: the label of the object the grasp lies on (none: off every object).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub segment: Option<u8>,
}

/// What the instruction grounded to.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct InstructionOut {
    /// The instruction.
    pub text: String,
    /// Words the text encoder splits into pieces or does not know.
    pub unknown_words: Vec<String>,
    /// The chosen grasp's object: its index among the objects found (what each grasp's `object`
    /// refers to; none when the grasp lies on no found object).
    pub object_index: Option<usize>,
    /// Its centroid (output frame, m).
    pub object_centroid_m: Option<[f64; 3]>,
    /// Its image box `[u0, v0, u1, v1]`, px.
    pub object_box_px: Option<[f64; 4]>,
    /// Object boxes found in the frame.
    pub objects_found: usize,
    /// "Not found": no object in view fits the instruction (the object reasoner's probability
    /// of none reached the model's threshold), so no grasp is returned.
    #[serde(default)]
    pub not_found: bool,
    /// The object the instruction most likely means (probability at least
    /// `UNGRASPABLE_MIN_PROBABILITY`, 0.5) has no candidate grasp, a plate lying flat for one: no
    /// grasp is returned, since one on another object is not what was asked. `object_index` is
    /// that object.
    #[serde(default)]
    pub ungraspable: bool,
    /// "Not found" because the instruction names nothing the instruction models could ground:
    /// no noun phrase and no word of a name, class, affordance, colour or shape ("xyzzy
    /// frobnicate"), whatever the threshold.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub nothing_to_ground: bool,
    /// The object reasoner's probability that no object fits (absent with the first design's head).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub none_probability: Option<f64>,
    /// Every object found, in index order: what the instruction could have meant.
    #[serde(default)]
    pub objects: Vec<FoundObjectOut>,
    /// A spatial relation grounded by its parts (the target's and the anchor's names, joined by
    /// where the objects stand): the two parts as the object reasoner was asked them.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub relation: Option<mmgrasp_semantic::composition::RelationParts>,
    /// A name that is no training name, also asked by the nearest training name's category: the
    /// `phrase`, the `name` it is nearest, the `label` asked and their `similarity`.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub nearest_name: Option<mmgrasp_semantic::nearest_name::NearestName>,
    /// The target's colour word, also asked by itself: the `colour` and the instruction `asked`
    /// ("grasp a white object"), whose answer weighted the objects' probabilities.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub colour: Option<mmgrasp_semantic::colours::ColourPart>,
    /// The instruction as also asked with a training verb ("give me the drill" for "hand me the
    /// drill"), when its request verb was one no training instruction used: the two answers
    /// joined into the objects' probabilities, `none_probability` as the training verb's says.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub training_verb: Option<String>,
}

/// One object box found in the frame, as the grounding saw it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FoundObjectOut {
    /// Centroid (output frame, m).
    pub centroid_m: [f64; 3],
    /// Image box `[u0, v0, u1, v1]`, px.
    pub box_px: [f64; 4],
    /// The grounding head's probability that the instruction means this object (absent without
    /// a grounding head).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub probability: Option<f64>,
    /// Candidate grasps the geometric branch offered on it (before the gripper's checks).
    pub candidates: usize,
    /// With a segmentation map: the label most of its points lie on (none: background).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub segment: Option<u8>,
}

/// What was read.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct InputOut {
    /// Points read from the cloud or the depth image.
    pub points_read: usize,
    /// NaN / Inf points dropped (with `drop_non_finite`).
    pub dropped_non_finite: usize,
    /// Points inside the workspace box (all when none was given).
    pub points_in_workspace: usize,
}

/// The whole answer.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct GraspReport {
    /// Frame of every pose and position.
    pub frame: Frame,
    /// Always "m".
    pub units: String,
    /// Which gripper axis is the approach in `pose` / `quaternion_xyzw`.
    pub approach_axis: ApproachAxis,
    /// The gripper the grasps were filtered for.
    pub gripper: GripperSpec,
    /// What was read.
    pub input: InputOut,
    /// With an instruction: what it grounded to.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub instruction: Option<InstructionOut>,
    /// Grasps the network proposed that this gripper cannot make or that collide.
    pub dropped_by_gripper: usize,
    /// The ranked grasps, best first.
    pub grasps: Vec<GraspOut>,
    /// Warnings (suspicious but usable input).
    pub warnings: Vec<String>,
    /// Inference time, ms.
    pub elapsed_ms: f64,
}

/// The gripper axes of `g` as the output convention wants them (columns).
fn output_axes(g: &Grasp, axis: ApproachAxis) -> Matrix3<f64> {
    let r = proper_rotation(g);
    match axis {
        ApproachAxis::X => r,
        // z = approach, y = closing, x = y × z.
        ApproachAxis::Z => {
            let (a, c): (Vector3<f64>, Vector3<f64>) = (r.column(0).into(), r.column(1).into());
            Matrix3::from_columns(&[c.cross(&a), c, a])
        }
    }
}

/// How far from orthonormal a stored rotation may be and still be output as stored (the network
/// writes float32; the projection would add its own 1e-12 noise to exact matrices).
const ORTHONORMAL_EPS: f64 = 1e-9;

/// The grasp's rotation, projected onto SO(3) only when it is not already a rotation.
fn proper_rotation(g: &Grasp) -> Matrix3<f64> {
    let r = g.rotation;
    if (r.transpose() * r - Matrix3::identity()).abs().max() < ORTHONORMAL_EPS
        && r.determinant() > 0.0
    {
        r
    } else {
        g.orthonormal_rotation().into_inner()
    }
}

fn rows(m: &Matrix4<f64>) -> [[f64; 4]; 4] {
    std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
}

/// The JSON of one grasp (already in the output frame).
pub fn grasp_out(rank: usize, g: &Grasp, gripper: &GripperSpec) -> GraspOut {
    let axes = output_axes(g, gripper.approach_axis);
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes));
    let r = proper_rotation(g);
    let approach = r.column(0).into_owned();
    let mut pose = Matrix4::identity();
    pose.fixed_view_mut::<3, 3>(0, 0).copy_from(&axes);
    pose.fixed_view_mut::<3, 1>(0, 3)
        .copy_from(&g.translation.coords);
    let mut tcp = pose;
    tcp.fixed_view_mut::<3, 1>(0, 3)
        .copy_from(&(g.translation.coords - gripper.tcp_offset_m * approach));
    let closing = r.column(1).into_owned();
    GraspOut {
        rank,
        score: g.score,
        probability: None,
        width_m: g.width,
        depth_m: g.depth,
        position_m: g.translation.coords.into(),
        quaternion_xyzw: [q.i, q.j, q.k, q.w],
        pose: rows(&pose),
        tcp_pose: rows(&tcp),
        approach: approach.into(),
        closing: closing.into(),
        object: None,
        segment: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmgrasp_geometry::Point3;

    #[test]
    fn poses_quaternions_and_tcp_agree() {
        // Approach -z (towards the camera), closing +y.
        let r = Matrix3::from_columns(&[-Vector3::z(), Vector3::y(), Vector3::x()]);
        let g = Grasp::new(r, Point3::new(0.1, 0.0, 0.5), 0.04, 0.02);
        let spec = GripperSpec {
            tcp_offset_m: 0.1,
            ..Default::default()
        };
        let o = grasp_out(0, &g, &spec);
        assert!(o.pose[0][0].abs() < 1e-9);
        assert!(
            (o.tcp_pose[2][3] - 0.6).abs() < 1e-12,
            "TCP moved back along -approach: {:?}",
            o.tcp_pose
        );
        let [x, y, z, w] = o.quaternion_xyzw;
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        assert!((q.to_rotation_matrix().into_inner() - r).abs().max() < 1e-9);
        let z = grasp_out(
            0,
            &g,
            &GripperSpec {
                approach_axis: ApproachAxis::Z,
                ..Default::default()
            },
        );
        assert_eq!([z.pose[0][2], z.pose[1][2], z.pose[2][2]], [0.0, 0.0, -1.0]);
        assert!((z.pose[0][0] + 1.0).abs() < 1e-9, "x = y × z: {:?}", z.pose);
    }
}
