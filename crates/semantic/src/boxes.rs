//! Object boxes B of eq. 3, from the scene itself: the table plane is removed (RANSAC), the rest is
//! split into Euclidean clusters, and each cluster gives a 2D box (its points projected into the
//! image) and a 3D box (centroid and extent in the camera frame), with its mean colour when the RGB
//! image is given.

use mmgrasp_data::image::RgbImage;
use mmgrasp_data::Intrinsics;
use mmgrasp_geometry::clusters::{
    clusters_joined_by, euclidean_clusters, CLUSTER_RADIUS_M, MIN_CLUSTER_POINTS,
};
use mmgrasp_geometry::workspace::{fit_table_plane, Plane, OBJECT_HEIGHT_M};
use mmgrasp_geometry::{Point3, Vector3};

/// Features per box: image box (u0, v0, u1, v1) normalised to [0, 1], 3D centroid (m), extent (m),
/// mean colour (RGB in [0, 1]).
pub const BOX_FEATURES: usize = 13;
/// The box features' first extent column (x, y, z; m).
pub const EXTENT_COLUMN: usize = 7;
/// Boxes per scene at most (the largest clusters).
pub const MAX_BOXES: usize = 16;

/// One object candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectBox {
    /// Indices of its points in the cloud.
    pub points: Vec<usize>,
    /// Image box `[u0, v0, u1, v1]`, pixels.
    pub image: [f64; 4],
    /// Centroid, camera frame, m.
    pub centroid: Point3<f64>,
    /// Axis-aligned extent in the camera frame, m.
    pub extent: Vector3<f64>,
    /// Mean RGB of its points' pixels in [0, 1] (zeros without an image).
    pub colour: [f64; 3],
}

impl ObjectBox {
    /// The box's features for the box MLP; `size` = image (width, height) in pixels.
    pub fn features(&self, size: (u32, u32)) -> [f32; BOX_FEATURES] {
        let (w, h) = (f64::from(size.0), f64::from(size.1));
        let [u0, v0, u1, v1] = self.image;
        let (c, e, [r, g, b]) = (self.centroid, self.extent, self.colour);
        [
            u0 / w,
            v0 / h,
            u1 / w,
            v1 / h,
            c.x,
            c.y,
            c.z,
            e.x,
            e.y,
            e.z,
            r,
            g,
            b,
        ]
        .map(|v| v as f32)
    }
}

/// The object boxes of a cloud (camera frame, m), largest cluster first, at most [`MAX_BOXES`].
/// `seed` drives the plane fit. A cloud without a plane is clustered whole. `rgb`, the image the
/// intrinsics project into, gives the boxes' colours.
pub fn object_boxes(
    cloud: &[Point3<f64>],
    intrinsics: &Intrinsics,
    rgb: Option<&RgbImage>,
    seed: u64,
) -> Vec<ObjectBox> {
    object_boxes_above(
        cloud,
        fit_table_plane(cloud, seed).as_ref(),
        intrinsics,
        rgb,
    )
}

/// [`object_boxes`] with the table plane already found (None: the cloud is clustered whole).
pub fn object_boxes_above(
    cloud: &[Point3<f64>],
    table: Option<&Plane>,
    intrinsics: &Intrinsics,
    rgb: Option<&RgbImage>,
) -> Vec<ObjectBox> {
    object_boxes_split(cloud, table, intrinsics, rgb, None)
}

/// [`object_boxes_above`], with neighbouring points of pixel colours (RGB in [0, 1]) further
/// apart than `colour_split` kept in different boxes when given (and `rgb` is): touching objects
/// of different colours get a box each (`clusters_joined_by`). Not the shipped default yet: the
/// reasoner was trained on the boxes of distance alone.
pub fn object_boxes_split(
    cloud: &[Point3<f64>],
    table: Option<&Plane>,
    intrinsics: &Intrinsics,
    rgb: Option<&RgbImage>,
    colour_split: Option<f64>,
) -> Vec<ObjectBox> {
    let above: Vec<usize> = match table {
        Some(plane) => (0..cloud.len())
            .filter(|&i| plane.height(&cloud[i]) > OBJECT_HEIGHT_M)
            .collect(),
        None => (0..cloud.len()).collect(),
    };
    let pts: Vec<Point3<f64>> = above.iter().map(|&i| cloud[i]).collect();
    let clusters = match (colour_split, rgb) {
        (Some(limit), Some(im)) => {
            let colours: Vec<Option<[f64; 3]>> = pts
                .iter()
                .map(|p| {
                    intrinsics
                        .project(p)
                        .and_then(|(u, v)| pixel_colour(im, u, v))
                })
                .collect();
            clusters_joined_by(&pts, CLUSTER_RADIUS_M, MIN_CLUSTER_POINTS, |a, b| {
                match (colours[a], colours[b]) {
                    (Some(x), Some(y)) => {
                        (0..3).map(|j| (x[j] - y[j]).powi(2)).sum::<f64>() <= limit * limit
                    }
                    _ => true,
                }
            })
        }
        _ => euclidean_clusters(&pts, CLUSTER_RADIUS_M, MIN_CLUSTER_POINTS),
    };
    let mut out = Vec::new();
    for c in clusters {
        let points: Vec<usize> = c.iter().map(|&i| above[i]).collect();
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        let mut img = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        let mut sum = Vector3::zeros();
        let (mut colour, mut coloured) = ([0.0; 3], 0usize);
        for &i in &points {
            let p = cloud[i];
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
            sum += p.coords;
            if let Some((u, v)) = intrinsics.project(&p) {
                img = [img[0].min(u), img[1].min(v), img[2].max(u), img[3].max(v)];
                if let Some(c) = rgb.and_then(|im| pixel_colour(im, u, v)) {
                    (0..3).for_each(|j| colour[j] += c[j]);
                    coloured += 1;
                }
            }
        }
        if !img[0].is_finite() {
            continue;
        }
        out.push(ObjectBox {
            centroid: Point3::from(sum / points.len() as f64),
            extent: hi - lo,
            image: img,
            points,
            colour: colour.map(|c| c / coloured.max(1) as f64),
        });
        if out.len() == MAX_BOXES {
            break;
        }
    }
    out
}

/// The RGB in [0, 1] of the pixel containing (u, v), None outside the image.
pub fn pixel_colour(rgb: &RgbImage, u: f64, v: f64) -> Option<[f64; 3]> {
    let (c, r) = (u.floor(), v.floor());
    if c < 0.0 || r < 0.0 || c >= f64::from(rgb.width) || r >= f64::from(rgb.height) {
        return None;
    }
    let i = 3 * (r as usize * rgb.width as usize + c as usize);
    Some([0, 1, 2].map(|j| f64::from(rgb.data[i + j]) / 255.0))
}

/// Mean RGB in [0, 1] of the pixels within `radius` pixels (a square) of (u, v), None when none
/// is inside the image.
pub fn patch_colour(rgb: &RgbImage, u: f64, v: f64, radius: i64) -> Option<[f64; 3]> {
    let (mut sum, mut n) = ([0.0; 3], 0usize);
    for dv in -radius..=radius {
        for du in -radius..=radius {
            if let Some(c) = pixel_colour(rgb, u + du as f64, v + dv as f64) {
                (0..3).for_each(|j| sum[j] += c[j]);
                n += 1;
            }
        }
    }
    (n > 0).then(|| sum.map(|s| s / n as f64))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 640 x 480 camera.
    fn camera() -> Intrinsics {
        Intrinsics {
            fx: 600.0,
            fy: 600.0,
            cx: 320.0,
            cy: 240.0,
        }
    }

    /// An `n` x `n` square grid of points `step` apart at depth `z` (facing the camera), its
    /// corner at (`x`, `y`).
    fn grid(x: f64, y: f64, n: usize, step: f64, z: f64) -> Vec<Point3<f64>> {
        (0..n * n)
            .map(|c| Point3::new(x + (c / n) as f64 * step, y + (c % n) as f64 * step, z))
            .collect()
    }

    #[test]
    fn two_objects_on_a_table_give_two_boxes() {
        let k = camera();
        // A table 0.6 m in front of the camera, facing it; two 4 cm cubes' front faces 3 cm above it.
        let mut cloud = grid(-0.15, -0.15, 60, 0.005, 0.6);
        for (cx, cy) in [(-0.08, 0.0), (0.07, 0.02)] {
            cloud.extend(grid(cx, cy, 10, 0.004, 0.57));
        }
        // A red image: every box is red.
        let rgb = RgbImage {
            width: 640,
            height: 480,
            data: [200u8, 10, 10].repeat(640 * 480),
        };
        let boxes = object_boxes(&cloud, &k, Some(&rgb), 0);
        assert_eq!(boxes.len(), 2, "{boxes:?}");
        for b in &boxes {
            assert_eq!(b.points.len(), 100);
            assert!((b.centroid.z - 0.57).abs() < 1e-9);
            assert!(b.image[0] < b.image[2] && b.image[1] < b.image[3]);
            let f = b.features((640, 480));
            assert!(f[..4].iter().all(|v| (0.0..=1.0).contains(v)));
            assert!((b.colour[0] - 200.0 / 255.0).abs() < 1e-9 && b.colour[2] < 0.05);
        }
    }

    /// Why the boxes take the plane the workspace was cropped by: the workspace keeps only a rim of
    /// table around the objects, so there a large flat top holds more inliers than the table, and a
    /// plane refitted on it leaves the small object beside it below the cut (the test frames'
    /// refitted plane was wrong in 102 of 720: `examples/unreachable.rs`).
    #[test]
    fn the_whole_clouds_table_keeps_an_object_a_large_top_would_hide() {
        use mmgrasp_geometry::workspace::workspace_and_table;
        let k = camera();
        // A table 0.6 m from the camera (1 cm grid, 1 m square); a 16 cm square top 5 cm above
        // it (2 mm grid); beside it a 3 cm cube's top, 3 cm above the table.
        let mut cloud = grid(-0.5, -0.5, 100, 0.01, 0.6);
        cloud.extend(grid(-0.2, -0.08, 80, 0.002, 0.55));
        cloud.extend(grid(0.05, 0.0, 15, 0.002, 0.57));
        let (indices, table) = workspace_and_table(&cloud, 0);
        let table = table.expect("a table");
        assert!(
            (table.height(&Point3::new(0.0, 0.0, 0.6))).abs() < 1e-6,
            "{table:?}"
        );
        let workspace: Vec<Point3<f64>> = indices.into_iter().map(|i| cloud[i]).collect();
        let refitted = fit_table_plane(&workspace, 0).expect("a plane");
        assert!(
            refitted.height(&Point3::new(0.0, 0.0, 0.55)).abs() < 1e-6,
            "the workspace's own plane is the large top: {refitted:?}"
        );
        let cut = |p: &Plane| object_boxes_above(&workspace, Some(p), &k, None);
        let boxes = cut(&table);
        assert_eq!(boxes.len(), 2, "{boxes:?}");
        assert_eq!(boxes[1].points.len(), 225);
        assert!(cut(&refitted).iter().all(|b| b.points.len() != 225));
    }
}
