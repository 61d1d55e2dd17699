//! Point-cloud files: PLY, PCD and `.npy`, told apart by their first bytes, in the camera frame
//! (OpenCV axes: x right, y down, z forward), metres.

use std::path::Path;

use mmgrasp_geometry::Point3;
use ndarray::{Axis, IxDyn};

use crate::error::{read_bounded, SensorError};
use crate::limits::{MAX_CLOUD_BYTES, MAX_CLOUD_POINTS};
use mmgrasp_data::DecodeError;

/// A cloud as read: points (m) and, when the file has them, per-point colours.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Points, m (possibly non-finite until [`PointCloud::validated`]).
    pub points: Vec<Point3<f64>>,
    /// One RGB colour per point, when the file carries colour.
    pub colors: Option<Vec<[u8; 3]>>,
}

/// The formats [`parse_cloud`] reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CloudFormat {
    /// Stanford PLY (ASCII or binary), `vertex` x, y, z (and red, green, blue).
    Ply,
    /// PCL's PCD (ascii, binary, binary_compressed), fields x, y, z (and rgb).
    Pcd,
    /// numpy `.npy` float32 / float64: `(N, 3)`, `(N, 6)` (x y z r g b, colour 0-1 or 0-255) or an
    /// organised `(H, W, 3)`.
    Npy,
}

impl CloudFormat {
    /// Tells the format from the first bytes.
    pub fn sniff(bytes: &[u8]) -> Option<Self> {
        let head = &bytes[..bytes.len().min(64)];
        if head.starts_with(b"ply") {
            Some(Self::Ply)
        } else if head.starts_with(b"\x93NUMPY") {
            Some(Self::Npy)
        } else if head.starts_with(b"# .PCD")
            || head.starts_with(b"VERSION")
            || head.starts_with(b"FIELDS")
        {
            Some(Self::Pcd)
        } else {
            None
        }
    }
}

/// What to do with NaN / Inf points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NonFinite {
    /// Refuse the cloud, naming the first bad point and how many there are.
    #[default]
    Reject,
    /// Drop them (organised clouds mark missing readings with NaN) and report how many.
    Drop,
}

/// What [`PointCloud::validated`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CloudReport {
    /// Points read.
    pub read: usize,
    /// Non-finite points dropped.
    pub dropped_non_finite: usize,
}

impl PointCloud {
    pub(crate) fn with_capacity(n: usize, colour: bool) -> Self {
        Self {
            points: Vec::with_capacity(n),
            colors: colour.then(|| Vec::with_capacity(n)),
        }
    }

    /// The points whose flag in `keep` (one per point) is set, with their colours.
    pub fn select(&self, keep: &[bool]) -> Self {
        let pick = |i: usize| keep.get(i).copied().unwrap_or(false);
        Self {
            points: (0..self.points.len())
                .filter(|&i| pick(i))
                .map(|i| self.points[i])
                .collect(),
            colors: self
                .colors
                .as_ref()
                .map(|c| (0..c.len()).filter(|&i| pick(i)).map(|i| c[i]).collect()),
        }
    }

    /// Checks the cloud can give sound grasps: not empty, not over [`MAX_CLOUD_POINTS`], and
    /// non-finite points handled by `policy`.
    pub fn validated(
        mut self,
        input: &str,
        policy: NonFinite,
    ) -> Result<(Self, CloudReport), SensorError> {
        let read = self.points.len();
        if read > MAX_CLOUD_POINTS {
            return Err(SensorError::too_large(
                input,
                format!("{read} points, over the {MAX_CLOUD_POINTS}-point limit: crop or downsample the cloud first"),
            ));
        }
        let finite = |p: &Point3<f64>| p.coords.iter().all(|c| c.is_finite());
        let bad = self.points.iter().filter(|p| !finite(p)).count();
        if bad > 0 {
            match policy {
                NonFinite::Reject => {
                    let first = self
                        .points
                        .iter()
                        .position(|p| !finite(p))
                        .unwrap_or_default();
                    return Err(SensorError::invalid(
                        input,
                        format!(
                            "{bad} of {read} points are NaN or infinite (the first is point {first}); drop them with --drop-non-finite (HTTP: drop_non_finite=true)"
                        ),
                    ));
                }
                NonFinite::Drop => {
                    let keep: Vec<bool> = self.points.iter().map(finite).collect();
                    let mut k = keep.iter();
                    self.points.retain(|_| *k.next().expect("one flag a point"));
                    if let Some(c) = self.colors.as_mut() {
                        let mut k = keep.iter();
                        c.retain(|_| *k.next().expect("one flag a point"));
                    }
                }
            }
        }
        if self.points.is_empty() {
            let why = if read == 0 {
                "the cloud has no points".to_string()
            } else {
                format!("all {read} points are NaN or infinite")
            };
            return Err(SensorError::invalid(input, why));
        }
        Ok((
            self,
            CloudReport {
                read,
                dropped_non_finite: bad,
            },
        ))
    }
}

/// Parses a cloud file's bytes (format sniffed); `input` names it in errors. The points are not
/// yet validated (see [`PointCloud::validated`]).
pub fn parse_cloud(input: &str, bytes: &[u8]) -> Result<PointCloud, SensorError> {
    let format = CloudFormat::sniff(bytes).ok_or_else(|| {
        SensorError::format(
            input,
            "not a point cloud: expected a PLY, PCD or .npy file (by its first bytes)",
        )
    })?;
    let fail = |m: String| SensorError::format(input, m);
    match format {
        CloudFormat::Ply => {
            if let Some(n) = ply_vertex_count(bytes) {
                if n > MAX_CLOUD_POINTS {
                    return Err(SensorError::too_large(
                        input,
                        format!("{n} vertices, over the {MAX_CLOUD_POINTS}-point limit: crop or downsample the cloud first"),
                    ));
                }
            }
            let (mesh, colors) = mmgrasp_data::mesh::parse_ply(bytes).map_err(fail)?;
            Ok(PointCloud {
                points: mesh.vertices,
                colors,
            })
        }
        CloudFormat::Pcd => crate::pcd::parse_pcd(bytes).map_err(|e| SensorError::decode(input, e)),
        CloudFormat::Npy => parse_npy_cloud(bytes).map_err(|e| SensorError::decode(input, e)),
    }
}

/// Reads a cloud file (PLY, PCD, `.npy`), refusing files over [`MAX_CLOUD_BYTES`] unread.
pub fn read_cloud(path: &Path) -> Result<PointCloud, SensorError> {
    let bytes = read_bounded(path, MAX_CLOUD_BYTES)?;
    parse_cloud(&path.display().to_string(), &bytes)
}

/// The `element vertex N` count of a PLY header, read before ply-rs parses the body.
fn ply_vertex_count(bytes: &[u8]) -> Option<usize> {
    let head = &bytes[..bytes.len().min(64 << 10)];
    let text = String::from_utf8_lossy(head);
    text.lines()
        .take_while(|l| !l.starts_with("end_header"))
        .find_map(|l| l.strip_prefix("element vertex "))
        .and_then(|n| n.trim().parse().ok())
}

fn parse_npy_cloud(bytes: &[u8]) -> Result<PointCloud, DecodeError> {
    // Refuse an over-large cloud by its header, before reading (and widening to f64) its data.
    if let Ok((h, _)) = mmgrasp_geometry::npy_guard::read_header(bytes) {
        let rows = match h.shape.as_slice() {
            [n, _] => Some(*n),
            [a, b, _] => a.checked_mul(*b),
            _ => None,
        };
        if rows.is_none_or(|n| n > MAX_CLOUD_POINTS) && h.shape.len() >= 2 {
            return Err(DecodeError::TooLarge(format!(
                "shape {:?}: over the {MAX_CLOUD_POINTS}-point limit",
                h.shape
            )));
        }
    }
    let a = mmgrasp_data::npy::parse_f64_array(bytes)?;
    let shape = a.shape().to_vec();
    let rows = match shape.as_slice() {
        [n, 3 | 6] => a
            .into_shape_with_order(IxDyn(&[shape[0], shape[1]]))
            .map_err(|e| e.to_string())
            .map(|a| (a, *n))?,
        [h, w, 3] => {
            let n = h * w;
            (
                a.into_shape_with_order(IxDyn(&[n, 3]))
                    .map_err(|e| e.to_string())?,
                n,
            )
        }
        other => {
            return Err(format!(
            "shape {other:?}: expected (N, 3) x y z, (N, 6) x y z r g b or an organised (H, W, 3)"
        )
            .into())
        }
    };
    let (a, n) = rows;
    let with_colour = a.shape()[1] == 6;
    // Colours 0-1 (Open3D) or 0-255.
    let scale = if with_colour && a.slice(ndarray::s![.., 3..]).iter().all(|&c| c <= 1.0) {
        255.0
    } else {
        1.0
    };
    let mut cloud = PointCloud::with_capacity(n, with_colour);
    for row in a.axis_iter(Axis(0)) {
        cloud.points.push(Point3::new(row[0], row[1], row[2]));
        if let Some(c) = cloud.colors.as_mut() {
            let byte = |v: f64| (v * scale).round().clamp(0.0, 255.0) as u8;
            c.push([byte(row[3]), byte(row[4]), byte(row[5])]);
        }
    }
    Ok(cloud)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ndarray::Array2;

    /// `.npy` bytes of a float64 array, as numpy's `np.save` writes them.
    fn to_npy(a: &Array2<f64>) -> Vec<u8> {
        use ndarray_npy::WriteNpyExt;
        let mut out = Vec::new();
        a.write_npy(&mut out).unwrap();
        out
    }

    #[test]
    fn npy_clouds_with_and_without_colour() {
        let a = Array2::from_shape_vec(
            (2, 6),
            vec![0.1, 0.2, 0.5, 1.0, 0.5, 0.0, 0.0, 0.0, 0.7, 0.0, 0.0, 1.0],
        )
        .unwrap();
        let c = parse_cloud("a.npy", &to_npy(&a)).unwrap();
        assert_eq!(c.points[1], Point3::new(0.0, 0.0, 0.7));
        assert_eq!(c.colors.unwrap(), vec![[255, 128, 0], [0, 0, 255]]);
        let bad = Array2::<f64>::zeros((4, 4));
        let e = parse_cloud("b.npy", &to_npy(&bad)).unwrap_err();
        assert!(e.to_string().contains("expected (N, 3)"), "{e}");
    }

    #[test]
    fn non_finite_points_are_refused_or_dropped_and_counted() {
        let cloud = PointCloud {
            points: vec![
                Point3::new(0.0, 0.0, 0.5),
                Point3::new(f64::NAN, 0.0, 0.5),
                Point3::new(0.0, f64::INFINITY, 0.5),
            ],
            colors: None,
        };
        let e = cloud
            .clone()
            .validated("c.ply", NonFinite::Reject)
            .unwrap_err();
        assert!(
            e.message.contains("2 of 3 points") && e.message.contains("point 1"),
            "{e}"
        );
        let (kept, report) = cloud.validated("c.ply", NonFinite::Drop).unwrap();
        assert_eq!((kept.points.len(), report.dropped_non_finite), (1, 2));
        let e = PointCloud::default()
            .validated("d.ply", NonFinite::Drop)
            .unwrap_err();
        assert!(e.message.contains("no points"));
    }

    #[test]
    fn unknown_bytes_name_the_formats() {
        let e = parse_cloud("x.bin", b"hello").unwrap_err();
        assert!(e.to_string().contains("PLY, PCD or .npy"));
    }

    #[test]
    fn a_ply_claiming_ten_million_vertices_is_refused_before_parsing() {
        let ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 10000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
        let e = parse_cloud("big.ply", ply).unwrap_err();
        assert_eq!(e.kind, crate::ErrorKind::TooLarge, "{e}");
    }
}
