//! Per-object grasps from a segmentation map: which object a grasp lies on. The map is an 8-bit
//! label image registered to the depth image (GraspNet's `label/NNNN.png`: 0 = background, k = the
//! scene's object k; any instance segmentation written so works).

use mmgrasp_data::image::LabelImage;
use mmgrasp_data::Intrinsics;
use mmgrasp_geometry::Point3;

use crate::error::SensorError;

/// Half the side of the square of pixels about a grasp point's projection that votes for its
/// object, px: grasp points lie on the surface between the jaws, often on an object's rim where
/// the projection itself may fall just off the object.
pub const VOTE_RADIUS_PX: i64 = 3;

/// Checks that a segmentation map is registered to a `width` x `height` depth image.
pub fn check_segmentation(labels: &LabelImage, width: u32, height: u32) -> Result<(), SensorError> {
    if (labels.width, labels.height) != (width, height) {
        return Err(SensorError::invalid(
            "segmentation",
            format!(
                "{}x{} pixels, but the depth image is {width}x{height}: it must be registered (aligned) to the depth image",
                labels.width, labels.height
            ),
        ));
    }
    Ok(())
}

/// The object under camera-frame point `p`: the non-zero label most frequent within
/// [`VOTE_RADIUS_PX`] of `p`'s pixel (ties to the smaller label); `None` when `p` is behind the
/// camera, projects outside the image, or only background is near.
pub fn segment_at(labels: &LabelImage, k: &Intrinsics, p: &Point3<f64>) -> Option<u8> {
    if p.z.is_nan() || p.z <= 0.0 {
        return None;
    }
    let u = (k.fx * p.x / p.z + k.cx).round();
    let v = (k.fy * p.y / p.z + k.cy).round();
    if !(u.is_finite() && v.is_finite()) {
        return None;
    }
    let (u, v) = (u as i64, v as i64);
    let mut votes = [0u32; 256];
    for y in v - VOTE_RADIUS_PX..=v + VOTE_RADIUS_PX {
        for x in u - VOTE_RADIUS_PX..=u + VOTE_RADIUS_PX {
            if (0..i64::from(labels.width)).contains(&x)
                && (0..i64::from(labels.height)).contains(&y)
            {
                let l = labels.data[y as usize * labels.width as usize + x as usize];
                votes[l as usize] += 1;
            }
        }
    }
    // The first maximum over labels 1..=255 is the smallest label among the most voted.
    (1..=255u8)
        .filter(|&l| votes[l as usize] > 0)
        .max_by_key(|&l| (votes[l as usize], std::cmp::Reverse(l)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mmgrasp_data::image::Image;

    fn k() -> Intrinsics {
        Intrinsics {
            fx: 100.0,
            fy: 100.0,
            cx: 10.0,
            cy: 10.0,
        }
    }

    /// A 20 x 20 map: object 2 on the left half of rows 5-14, object 7 on the right half.
    fn labels() -> LabelImage {
        let data = (0..400)
            .map(|i| {
                let (x, y) = (i % 20, i / 20);
                match ((5..15).contains(&y), x < 10) {
                    (true, true) => 2,
                    (true, false) => 7,
                    _ => 0,
                }
            })
            .collect();
        Image {
            width: 20,
            height: 20,
            data,
        }
    }

    #[test]
    fn grasp_points_take_the_label_they_project_near() {
        let l = labels();
        // Pixel (5, 10) and (15, 10) at 0.5 m.
        assert_eq!(
            segment_at(&l, &k(), &Point3::new(-0.025, 0.0, 0.5)),
            Some(2)
        );
        assert_eq!(segment_at(&l, &k(), &Point3::new(0.025, 0.0, 0.5)), Some(7));
        // Row 3, two pixels above object 2's top: the square about it reaches the object.
        assert_eq!(
            segment_at(&l, &k(), &Point3::new(-0.025, -0.035, 0.5)),
            Some(2)
        );
        // Far from every object, behind the camera, outside the image.
        assert_eq!(segment_at(&l, &k(), &Point3::new(-0.025, -0.1, 1.0)), None);
        assert_eq!(segment_at(&l, &k(), &Point3::new(0.0, 0.0, -0.5)), None);
        assert_eq!(segment_at(&l, &k(), &Point3::new(5.0, 0.0, 0.5)), None);
        // On the border of the two (pixels 9 and 10), the majority of the square decides.
        assert_eq!(
            segment_at(&l, &k(), &Point3::new(-0.003, 0.0, 0.5)),
            Some(2)
        );
        assert_eq!(segment_at(&l, &k(), &Point3::new(0.001, 0.0, 0.5)), Some(7));
        assert!(check_segmentation(&l, 20, 20).is_ok());
        let e = check_segmentation(&l, 640, 480).unwrap_err();
        assert!(e.message.contains("registered"), "{e}");
    }
}
