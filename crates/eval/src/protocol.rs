//! Constants and options of the protocol.

use mmgrasp_geometry::contact::ContactOptions;
use mmgrasp_geometry::gripper::GripperModel;
use mmgrasp_geometry::OutOfGrid;

/// Precision is measured at k = 1..TOP_K.
pub const TOP_K: usize = 50;
/// Grasps kept per object before pooling.
pub const TOP_PER_OBJECT: usize = 10;
/// Friction coefficients of the precision columns, ascending (column 1 is AP0.4, column 3 is AP0.8).
pub const PRECISION_FRICTIONS: [f64; 6] = [0.2, 0.4, 0.6, 0.8, 1.0, 1.2];
/// Column of AP0.4.
pub const COLUMN_MU_04: usize = 1;
/// Column of AP0.8.
pub const COLUMN_MU_08: usize = 3;
/// Predicted widths are clipped into this range, m.
pub const WIDTH_RANGE_M: (f64, f64) = (0.0, 0.1);
/// Scene points farther than this outside an object's box are ignored for its grasps, m.
pub const WORKSPACE_MARGIN_M: f64 = 0.05;

/// How the evaluator treats the official code's quirks.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EvalOptions {
    /// Out-of-grid SDF lookups (official: nearest of 1000 random surface voxels; seeded here).
    pub out_of_grid: OutOfGrid,
    /// Zero-crossing quirk on planar SDFs (official: rejected).
    pub contact: ContactOptions,
    /// The gripper model (official: [`GripperModel::default`]).
    pub gripper: GripperModel,
}

impl EvalOptions {
    /// The documented deterministic alternative: exact out-of-grid lookups over all surface voxels and
    /// linear zero crossings on planar SDFs. Ties in NMS and ranking follow the official sorts in
    /// both modes (`mmgrasp_geometry::reference_sort`).
    pub fn deterministic() -> Self {
        Self {
            out_of_grid: OutOfGrid::AllSurface,
            contact: ContactOptions {
                reject_planar_zero_crossing: false,
            },
            gripper: GripperModel::default(),
        }
    }
}
