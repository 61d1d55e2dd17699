//! A set of grasps: the unit a frame's predictions travel in, read and written as `float64 (N, 17)` `.npy`.

use std::collections::HashMap;
use std::path::Path;

use ndarray::Array2;
use ndarray_npy::{ReadNpyError, ReadNpyExt, WriteNpyExt};

use crate::error::GeometryError;
use crate::grasp::{Grasp, GRASP_COLUMNS};
use crate::reference_sort::grasp_nms_order;

/// Translation threshold of the official NMS, m.
pub const NMS_TRANSLATION_M: f64 = 0.03;
/// Rotation threshold of the official NMS, degrees.
pub const NMS_ROTATION_DEG: f64 = 30.0;

/// An ordered list of grasps.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GraspGroup {
    /// The grasps, in file order until sorted.
    pub grasps: Vec<Grasp>,
}

impl GraspGroup {
    /// Wraps a list of grasps.
    pub fn new(grasps: Vec<Grasp>) -> Self {
        Self { grasps }
    }

    /// Number of grasps.
    pub fn len(&self) -> usize {
        self.grasps.len()
    }

    /// True when there is no grasp.
    pub fn is_empty(&self) -> bool {
        self.grasps.is_empty()
    }

    /// `[N, 17]` array in the GraspNet layout.
    pub fn to_array(&self) -> Array2<f64> {
        let mut a = Array2::zeros((self.len(), GRASP_COLUMNS));
        for (i, g) in self.grasps.iter().enumerate() {
            for (j, v) in g.to_row().into_iter().enumerate() {
                a[(i, j)] = v;
            }
        }
        a
    }

    /// Reads an `[N, 17]` array; `source` names it in errors. Rejects NaN and infinite entries.
    pub fn from_array(a: &Array2<f64>, source: &Path) -> Result<Self, GeometryError> {
        if a.ncols() != GRASP_COLUMNS {
            return Err(GeometryError::GraspShape {
                path: source.into(),
                shape: a.shape().to_vec(),
            });
        }
        let mut grasps = Vec::with_capacity(a.nrows());
        for (i, r) in a.rows().into_iter().enumerate() {
            let mut row = [0.0; GRASP_COLUMNS];
            for (j, v) in r.iter().enumerate() {
                if !v.is_finite() {
                    return Err(GeometryError::NonFinite {
                        path: source.into(),
                        row: i,
                        column: j,
                        value: *v,
                    });
                }
                row[j] = *v;
            }
            grasps.push(Grasp::from_row(&row));
        }
        Ok(Self { grasps })
    }

    /// Reads a `.npy` file as numpy's `np.save(gg.grasp_group_array)` writes it (float64 or float32).
    /// An empty array (shape `(0,)` or `(0, 17)`) gives an empty group.
    pub fn read_npy(path: &Path) -> Result<Self, GeometryError> {
        let bytes = std::fs::read(path).map_err(|source| GeometryError::Io {
            path: path.into(),
            source,
        })?;
        let npy_err = |e: ReadNpyError| GeometryError::Npy {
            path: path.into(),
            message: e.to_string(),
        };
        crate::npy_guard::check_npy_size(&bytes).map_err(|message| GeometryError::Npy {
            path: path.into(),
            message,
        })?;
        match Array2::<f64>::read_npy(bytes.as_slice()) {
            Ok(a) => Self::from_array(&a, path),
            Err(ReadNpyError::WrongDescriptor(_)) => {
                match Array2::<f32>::read_npy(bytes.as_slice()) {
                    Ok(a) => Self::from_array(&a.mapv(f64::from), path),
                    Err(e) => Err(npy_err(e)),
                }
            }
            Err(ReadNpyError::WrongNdim(_, 1)) => {
                let a = ndarray::Array1::<f64>::read_npy(bytes.as_slice()).map_err(npy_err)?;
                if a.is_empty() {
                    Ok(Self::default())
                } else {
                    Err(GeometryError::GraspShape {
                        path: path.into(),
                        shape: vec![a.len()],
                    })
                }
            }
            Err(e) => Err(npy_err(e)),
        }
    }

    /// Writes the group as a C-order `float64 (N, 17)` `.npy` that numpy and graspnetAPI load unchanged.
    pub fn write_npy(&self, path: &Path) -> Result<(), GeometryError> {
        let io = |source| GeometryError::Io {
            path: path.into(),
            source,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        self.to_array()
            .write_npy(std::io::BufWriter::new(file))
            .map_err(|e| GeometryError::Npy {
                path: path.into(),
                message: e.to_string(),
            })
    }

    /// Sorts by score, highest first; equal scores keep their order (stable).
    pub fn sort_by_score(&mut self) {
        self.grasps.sort_by(|a, b| b.score.total_cmp(&a.score));
    }

    /// Clips every width into `[min, max]` (the evaluator's first step).
    pub fn clip_widths(&mut self, min: f64, max: f64) {
        for g in &mut self.grasps {
            g.width = g.width.clamp(min, max);
        }
    }

    /// Greedy non-maximum suppression as graspnetAPI's `grasp_nms`: in its score order (ties in the
    /// order its `std::sort` leaves them, [`grasp_nms_order`]), a grasp is dropped when an already kept one is closer than `translation_thresh` (m) AND rotated by
    /// less than `rotation_thresh` (rad), both strict. The kept grasps come out sorted by score.
    ///
    /// A uniform hash grid with cells of `translation_thresh` keeps it near-linear in the number of grasps.
    pub fn nms(&self, translation_thresh: f64, rotation_thresh: f64) -> GraspGroup {
        let grasps = self
            .nms_indices(translation_thresh, rotation_thresh)
            .into_iter()
            .map(|i| self.grasps[i])
            .collect();
        GraspGroup { grasps }
    }

    /// The indices into `grasps` of what [`GraspGroup::nms`] keeps, in its order (for callers that
    /// carry data alongside each grasp).
    pub fn nms_indices(&self, translation_thresh: f64, rotation_thresh: f64) -> Vec<usize> {
        let scores: Vec<f64> = self.grasps.iter().map(|g| g.score).collect();
        let order = grasp_nms_order(&scores);
        let cell = |g: &Grasp| -> [i64; 3] {
            let c = g.translation.coords / translation_thresh;
            [c.x.floor() as i64, c.y.floor() as i64, c.z.floor() as i64]
        };
        let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
        let mut kept: Vec<usize> = Vec::new();
        for i in order {
            let g = &self.grasps[i];
            let [cx, cy, cz] = cell(g);
            let mut suppressed = false;
            'search: for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        let Some(ids) = grid.get(&[cx + dx, cy + dy, cz + dz]) else {
                            continue;
                        };
                        for &k in ids {
                            let other = &self.grasps[kept[k]];
                            if (other.translation - g.translation).norm() < translation_thresh
                                && other.rotation_angle_to(g) < rotation_thresh
                            {
                                suppressed = true;
                                break 'search;
                            }
                        }
                    }
                }
            }
            if !suppressed {
                grid.entry([cx, cy, cz]).or_default().push(kept.len());
                kept.push(i);
            }
        }
        kept
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Point3, Rotation3, Vector3};
    use proptest::prelude::*;

    fn grasp_at(x: f64, yaw: f64, score: f64) -> Grasp {
        let r = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).into_inner();
        Grasp::new(r, Point3::new(x, 0.0, 0.5), 0.05, 0.02).with_score(score)
    }

    /// The obvious O(N²) greedy NMS, as the reference for the grid version.
    fn nms_reference(group: &GraspGroup, tt: f64, rt: f64) -> GraspGroup {
        let scores: Vec<f64> = group.grasps.iter().map(|g| g.score).collect();
        let mut kept: Vec<Grasp> = Vec::new();
        for g in grasp_nms_order(&scores)
            .into_iter()
            .map(|i| group.grasps[i])
        {
            if !kept.iter().any(|k| {
                (k.translation - g.translation).norm() < tt && k.rotation_angle_to(&g) < rt
            }) {
                kept.push(g);
            }
        }
        GraspGroup::new(kept)
    }

    #[test]
    fn nms_thresholds_are_strict_and_joint() {
        let rt = NMS_ROTATION_DEG.to_radians();
        let g = GraspGroup::new(vec![
            grasp_at(0.0, 0.0, 0.9),
            grasp_at(0.01, 0.1, 0.8), // close and similar: suppressed
            grasp_at(0.02, 1.0, 0.7), // close but rotated 57°: kept
            grasp_at(0.05, 0.0, 0.6), // far: kept
        ]);
        let kept = g.nms(NMS_TRANSLATION_M, rt);
        let scores: Vec<f64> = kept.grasps.iter().map(|g| g.score).collect();
        assert_eq!(scores, vec![0.9, 0.7, 0.6]);
    }

    #[test]
    fn npy_round_trip_is_bit_exact() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("0000.npy");
        let g = GraspGroup::new(vec![grasp_at(0.1, 0.3, 0.5), grasp_at(-0.2, 1.3, 0.25)]);
        g.write_npy(&path).unwrap();
        assert_eq!(GraspGroup::read_npy(&path).unwrap(), g);
    }

    #[test]
    fn npy_errors_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.npy");
        std::fs::write(&path, b"not a numpy file").unwrap();
        let err = GraspGroup::read_npy(&path).unwrap_err().to_string();
        assert!(err.contains("bad.npy"), "{err}");
        let a = Array2::<f64>::zeros((3, 5));
        let err = GraspGroup::from_array(&a, Path::new("x.npy"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("(N, 17)") && err.contains("x.npy"), "{err}");
        let mut a = GraspGroup::new(vec![grasp_at(0.0, 0.0, 1.0)]).to_array();
        a[(0, 13)] = f64::NAN;
        assert!(matches!(
            GraspGroup::from_array(&a, Path::new("n.npy")),
            Err(GeometryError::NonFinite {
                row: 0,
                column: 13,
                ..
            })
        ));
    }

    proptest! {
        #[test]
        fn grid_nms_equals_reference(xs in proptest::collection::vec((-0.1..0.1f64, -0.1..0.1f64, 0.0..3.2f64, 0.0..1.0f64), 0..60)) {
            let g = GraspGroup::new(xs.iter().map(|&(x, y, yaw, s)| {
                let mut g = grasp_at(x, yaw, s);
                g.translation.y = y;
                g
            }).collect());
            let rt = NMS_ROTATION_DEG.to_radians();
            let a = g.nms(NMS_TRANSLATION_M, rt);
            let b = nms_reference(&g, NMS_TRANSLATION_M, rt);
            prop_assert_eq!(&a, &b);
            // No two kept grasps violate the suppression rule.
            for (i, p) in a.grasps.iter().enumerate() {
                for q in &a.grasps[i + 1..] {
                    prop_assert!(!((p.translation - q.translation).norm() < NMS_TRANSLATION_M && p.rotation_angle_to(q) < rt));
                }
            }
        }
    }
}
