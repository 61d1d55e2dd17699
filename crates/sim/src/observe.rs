//! What the robot sees: the three fixed cameras render RGB-D and segmentation by ray casting (the
//! synthetic benchmark's renderer, with its sensor noise), and their clouds are fused in the robot
//! base frame; the front camera's RGB image is what the semantic branch grounds the instruction in.

use mmgrasp_data::camera::{depth_to_cloud, GRASPNET_FACTOR_DEPTH};
use mmgrasp_data::Intrinsics;
use mmgrasp_geometry::{Isometry3, Point3};
use mmgrasp_synth::objects::ObjectLibrary;
use mmgrasp_synth::render::{render_sized, Frame, RenderScene};
use mmgrasp_synth::scene::{Placement, SettledScene};

use crate::cameras::{spec_cameras, SimCamera, FOCAL_PX, HEIGHT, WIDTH};
use crate::gripper::{World, TABLE_CENTRE_X_M};
use crate::scene::SimObject;

/// The cameras' intrinsics.
pub const INTRINSICS: Intrinsics = Intrinsics {
    fx: FOCAL_PX,
    fy: FOCAL_PX,
    cx: WIDTH as f64 / 2.0,
    cy: HEIGHT as f64 / 2.0,
};

/// One observation of the scene.
#[derive(Debug, Clone)]
pub struct Observation {
    /// The three cameras' points fused, base frame, m.
    pub cloud: Vec<Point3<f64>>,
    /// Per point, the label image's value (object id + 1, 0 = table / background): ground truth,
    /// for the oracle policy only.
    pub labels: Vec<u8>,
    /// Per camera: its pose and rendered frame (RGB, depth in mm, label = object id + 1).
    pub views: Vec<(SimCamera, Frame)>,
}

impl Observation {
    /// The front camera and its frame.
    pub fn front(&self) -> &(SimCamera, Frame) {
        &self.views[0]
    }
}

/// The renderer's table frame is centred under the workspace: base → render is this shift.
fn base_to_render() -> Isometry3<f64> {
    Isometry3::translation(-f64::from(TABLE_CENTRE_X_M), 0.0, 0.0)
}

/// Renders the three cameras and fuses their clouds; `seed` drives the sensor noise.
pub fn observe(
    world: &World,
    objects: &[SimObject],
    library: &ObjectLibrary,
    seed: u64,
) -> Result<Observation, mmgrasp_data::DataError> {
    let to_render = base_to_render();
    let scene = SettledScene {
        placements: objects
            .iter()
            .map(|o| Placement {
                object_id: o.info.id,
                pose: to_render * world.pose(o.body),
            })
            .collect(),
        settle_time_s: 0.0,
        settled: true,
    };
    let render_scene = RenderScene::new(&scene, &library.objects)?;
    let mut cloud = Vec::new();
    let mut labels = Vec::new();
    let mut views = Vec::new();
    for (i, cam) in spec_cameras().into_iter().enumerate() {
        let cam_to_render = (to_render * cam.pose).to_homogeneous();
        let frame = render_sized(
            &render_scene,
            &cam_to_render,
            &INTRINSICS,
            (WIDTH, HEIGHT),
            seed ^ i as u64,
        );
        for (i, p) in depth_to_cloud(&frame.depth, &INTRINSICS, GRASPNET_FACTOR_DEPTH) {
            cloud.push(cam.pose * p);
            labels.push(frame.label.data[i]);
        }
        views.push((cam, frame));
    }
    Ok(Observation {
        cloud,
        labels,
        views,
    })
}

/// The fused cloud in a camera's frame (what a detector trained on camera-frame clouds takes).
pub fn in_camera(cloud: &[Point3<f64>], camera: &SimCamera) -> Vec<Point3<f64>> {
    cloud
        .iter()
        .map(|p| camera.pose.inverse_transform_point(p))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::drop_clutter;
    use mmgrasp_synth::objects::LibraryConfig;

    #[test]
    fn three_cameras_see_the_objects_where_they_are() {
        let lib = ObjectLibrary::generate(&LibraryConfig::quick(), 0);
        let mut w = World::new();
        let c = drop_clutter(&mut w, &lib, 5, 1).unwrap();
        let obs = observe(&w, &c.objects, &lib, 0).unwrap();
        assert_eq!(obs.views.len(), 3);
        assert!(obs.cloud.len() > 100_000, "{} points", obs.cloud.len());
        let (cam, front) = obs.front();
        assert_eq!((front.rgb.width, front.rgb.height), (WIDTH, HEIGHT));
        // Pixels labelled as an object back-project near that object's body.
        for o in &c.objects {
            let centre = w.pose(o.body).translation.vector;
            let label = (o.info.id + 1) as u8;
            let pts: Vec<Point3<f64>> = depth_to_cloud(&front.depth, &INTRINSICS, 1000.0)
                .into_iter()
                .filter(|(i, _)| front.label.data[*i] == label)
                .map(|(_, p)| cam.pose * p)
                .collect();
            for p in pts.iter().take(200) {
                assert!(
                    (p.coords - centre).norm() < 0.3,
                    "object {} point {p:?}",
                    o.info.id
                );
            }
        }
        // Table points lie on z = 0.
        let near_table = obs.cloud.iter().filter(|p| p.z.abs() < 0.01).count();
        assert!(near_table > obs.cloud.len() / 2, "{near_table}");
        let down = cam
            .pose
            .inverse_transform_vector(&-mmgrasp_geometry::Vector3::z());
        assert!(down.y > 0.3, "down is roughly image-down");
    }
}
