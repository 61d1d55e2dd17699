//! Per-frame annotation XML: each object's pose in that frame's camera coordinates.
//!
//! ```xml
//! <scene><obj><obj_id>3</obj_id><obj_name>003.ply</obj_name><obj_path>…</obj_path>
//!   <pos_in_world>x y z</pos_in_world><ori_in_world>qw qx qy qz</ori_in_world></obj></scene>
//! ```

use std::path::Path;

use mmgrasp_geometry::{Matrix3, Matrix4};
use quick_xml::events::Event;

use crate::error::DataError;

/// One object of a frame: its dataset id and object → camera pose.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectPose {
    /// `models/%03d` id.
    pub object_id: u32,
    /// Object → camera transform.
    pub pose: Matrix4<f64>,
}

/// Rotation of a (not necessarily unit) quaternion `w, x, y, z` (transforms3d `quat2mat`).
pub fn quat_to_matrix(q: [f64; 4]) -> Matrix3<f64> {
    let [w, x, y, z] = q;
    let n = w * w + x * x + y * y + z * z;
    if n < f64::EPSILON {
        return Matrix3::identity();
    }
    let s = 2.0 / n;
    let (xs, ys, zs) = (x * s, y * s, z * s);
    let (wx, wy, wz) = (w * xs, w * ys, w * zs);
    let (xx, xy, xz) = (x * xs, x * ys, x * zs);
    let (yy, yz, zz) = (y * ys, y * zs, z * zs);
    Matrix3::new(
        1.0 - (yy + zz),
        xy - wz,
        xz + wy,
        xy + wz,
        1.0 - (xx + zz),
        yz - wx,
        xz - wy,
        yz + wx,
        1.0 - (xx + yy),
    )
}

/// Unit quaternion `w, x, y, z` of a rotation matrix.
pub fn matrix_to_quat(r: &Matrix3<f64>) -> [f64; 4] {
    let rot = mmgrasp_geometry::Rotation3::from_matrix_unchecked(*r);
    let q = mmgrasp_geometry::UnitQuaternion::from_rotation_matrix(&rot);
    [q.w, q.i, q.j, q.k]
}

/// Reads a frame's annotation. Poses are rounded to `f32`, as graspnetAPI's `parse_posevector` stores them.
pub fn read_annotation(path: &Path) -> Result<Vec<ObjectPose>, DataError> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::io(path, e))?;
    parse_annotation(&text).map_err(|m| DataError::format(path, m))
}

fn parse_numbers(text: &str, n: usize, what: &str) -> Result<Vec<f64>, String> {
    let v: Vec<f64> = text
        .split_whitespace()
        .map(str::parse)
        .collect::<Result<_, _>>()
        .map_err(|e| format!("<{what}> {text:?}: {e}"))?;
    if v.len() != n || v.iter().any(|x| !x.is_finite()) {
        return Err(format!(
            "<{what}> must hold {n} finite numbers, found {text:?}"
        ));
    }
    Ok(v)
}

/// Parses annotation XML text.
pub fn parse_annotation(text: &str) -> Result<Vec<ObjectPose>, String> {
    let mut reader = quick_xml::Reader::from_str(text);
    let mut objects = Vec::new();
    let (mut tag, mut id, mut pos, mut ori) = (String::new(), None, None, None);
    let mut in_obj = false;
    loop {
        match reader
            .read_event()
            .map_err(|e| format!("XML error at byte {}: {e}", reader.buffer_position()))?
        {
            Event::Start(e) => {
                tag = String::from_utf8_lossy(e.name().as_ref()).into_owned();
                if tag == "obj" {
                    (id, pos, ori) = (None, None, None);
                    in_obj = true;
                }
            }
            Event::Text(t) => {
                let s = std::str::from_utf8(&t)
                    .map_err(|e| e.to_string())?
                    .trim()
                    .to_owned();
                match tag.as_str() {
                    "obj_id" => {
                        id = Some(
                            s.parse::<u32>()
                                .map_err(|e| format!("<obj_id> {s:?}: {e}"))?,
                        )
                    }
                    "pos_in_world" => pos = Some(parse_numbers(&s, 3, "pos_in_world")?),
                    "ori_in_world" => ori = Some(parse_numbers(&s, 4, "ori_in_world")?),
                    _ => {}
                }
            }
            Event::End(e) => {
                if e.name().as_ref() == b"obj" {
                    in_obj = false;
                    let n = objects.len();
                    let id = id.take().ok_or(format!("object {n} has no <obj_id>"))?;
                    let p = pos
                        .take()
                        .ok_or(format!("object {id} has no <pos_in_world>"))?;
                    let q = ori
                        .take()
                        .ok_or(format!("object {id} has no <ori_in_world>"))?;
                    let r = quat_to_matrix([q[0], q[1], q[2], q[3]]);
                    let mut pose = Matrix4::identity();
                    pose.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
                    pose[(0, 3)] = p[0];
                    pose[(1, 3)] = p[1];
                    pose[(2, 3)] = p[2];
                    objects.push(ObjectPose {
                        object_id: id,
                        pose: pose.map(|v| f64::from(v as f32)),
                    });
                }
                tag.clear();
            }
            Event::Eof if in_obj => {
                return Err(format!("truncated: object {} is not closed", objects.len()))
            }
            Event::Eof => break,
            _ => {}
        }
    }
    Ok(objects)
}

/// Writes a frame's annotation (9 decimals, so synthetic poses survive the trip).
pub fn write_annotation(path: &Path, objects: &[ObjectPose]) -> Result<(), DataError> {
    let mut s = String::from("<?xml version=\"1.0\" ?>\n<scene>\n");
    for o in objects {
        let t = o.pose.fixed_view::<3, 1>(0, 3);
        let q = matrix_to_quat(&o.pose.fixed_view::<3, 3>(0, 0).into_owned());
        let name = format!("{:03}.ply", o.object_id);
        s += &format!(
            "    <obj>\n        <obj_id>{}</obj_id>\n        <obj_name>{name}</obj_name>\n        <obj_path>models/{:03}/{name}</obj_path>\n        <pos_in_world>{:.9} {:.9} {:.9}</pos_in_world>\n        <ori_in_world>{:.9} {:.9} {:.9} {:.9}</ori_in_world>\n    </obj>\n",
            o.object_id, o.object_id, t[0], t[1], t[2], q[0], q[1], q[2], q[3]
        );
    }
    s += "</scene>\n";
    std::fs::write(path, s).map_err(|e| DataError::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmgrasp_geometry::{Rotation3, Vector3};

    #[test]
    fn annotation_round_trips_to_f32_precision() {
        let r = Rotation3::from_euler_angles(0.3, -0.2, 1.1).into_inner();
        let mut pose = Matrix4::identity();
        pose.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        pose.fixed_view_mut::<3, 1>(0, 3)
            .copy_from(&Vector3::new(0.1, -0.05, 0.6));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("0000.xml");
        write_annotation(&path, &[ObjectPose { object_id: 7, pose }]).unwrap();
        let back = read_annotation(&path).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].object_id, 7);
        assert!((back[0].pose - pose).abs().max() < 1e-6);
    }

    #[test]
    fn official_four_decimal_files_parse() {
        let xml = "<scene><obj><obj_id>0</obj_id><obj_name>000.ply</obj_name><obj_path>x</obj_path>\
                   <pos_in_world>0.0100 0.0200 0.5000</pos_in_world><ori_in_world>1.0000 0.0000 0.0000 0.0000</ori_in_world></obj></scene>";
        let o = parse_annotation(xml).unwrap();
        assert_eq!(
            o[0].pose.fixed_view::<3, 3>(0, 0).into_owned(),
            Matrix3::identity()
        );
        assert_eq!(o[0].pose[(2, 3)], f64::from(0.5f32));
    }

    #[test]
    fn broken_annotations_say_what_is_wrong() {
        let missing =
            "<scene><obj><obj_id>4</obj_id><pos_in_world>0 0 0</pos_in_world></obj></scene>";
        assert!(parse_annotation(missing)
            .unwrap_err()
            .contains("object 4 has no <ori_in_world>"));
        let nan =
            "<scene><obj><obj_id>4</obj_id><pos_in_world>0 nan 0</pos_in_world></obj></scene>";
        assert!(parse_annotation(nan).unwrap_err().contains("finite"));
        assert!(parse_annotation("<scene><obj><obj_id>1</obj_id>")
            .unwrap_err()
            .contains("truncated"));
    }
}
