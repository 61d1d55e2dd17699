//! Cameras on a hemisphere arc and ray-cast RGB, depth and segmentation, with a depth noise model.

use mmgrasp_data::camera::look_at;
use mmgrasp_data::image::{DepthImage, Image, LabelImage, RgbImage};
use mmgrasp_data::{DataError, Intrinsics};
use mmgrasp_geometry::{Matrix4, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_distr_normal::normal;
use rapier3d::parry::query::{Ray, RayCast};
use rapier3d::parry::shape::TriMesh as ParryMesh;
use rapier3d::prelude::{Pose, Vector};
use rayon::prelude::*;

use crate::objects::ObjectInfo;
use crate::scene::SettledScene;

/// Image size (half of GraspNet's RealSense 1280 x 720).
pub const WIDTH: u32 = 640;
/// Image height.
pub const HEIGHT: u32 = 360;
/// GraspNet's RealSense intrinsics halved.
pub const INTRINSICS: Intrinsics = Intrinsics {
    fx: 631.5 / 2.0,
    fy: 631.2 / 2.0,
    cx: 638.4 / 2.0,
    cy: 366.5 / 2.0,
};
/// Camera distance range to the look-at point, m.
pub const CAMERA_DISTANCE_M: (f64, f64) = (0.45, 0.75);
/// Camera elevation range, degrees.
pub const CAMERA_ELEVATION_DEG: (f64, f64) = (20.0, 70.0);
/// Farthest depth the sensor reports, m.
const MAX_DEPTH_M: f64 = 3.0;
/// Table colour.
const TABLE_RGB: [f64; 3] = [190.0, 160.0, 120.0];
/// Half size of the rendered table, m.
const TABLE_HALF_M: f64 = 0.5;
/// Axial noise σ(z) = a + b (z - c)² (Nguyen et al.'s structured-light model), m.
const NOISE_A: f64 = 0.0012;
const NOISE_B: f64 = 0.0019;
const NOISE_C: f64 = 0.4;
/// Readings at grazing angles beyond this (normal vs ray) are dropped, degrees.
const GRAZING_DEG: f64 = 80.0;
/// A depth jump larger than this to a neighbour makes an edge pixel, m.
const EDGE_JUMP_M: f64 = 0.02;
/// Probability that an edge pixel reads nothing.
const EDGE_DROPOUT: f64 = 0.5;

mod rand_distr_normal {
    /// A standard normal draw (Box-Muller), so no extra crate is needed for one distribution.
    pub fn normal(rng: &mut impl rand::Rng) -> f64 {
        let u1: f64 = rng.random::<f64>().max(1e-300);
        let u2: f64 = rng.random();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

/// Camera → table poses of `views` cameras on a hemisphere arc around the table centre: azimuth
/// sweeps the circle, elevation and distance vary within their ranges (low-discrepancy, seeded).
pub fn camera_arc(views: usize, seed: u64) -> Vec<Matrix4<f64>> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let az0: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let target = Point3::new(0.0, 0.0, 0.03);
    (0..views)
        .map(|i| {
            let f = |k: f64| (i as f64 * k + 0.5).fract();
            let az = az0 + std::f64::consts::TAU * i as f64 / views.max(1) as f64;
            let el = (CAMERA_ELEVATION_DEG.0
                + (CAMERA_ELEVATION_DEG.1 - CAMERA_ELEVATION_DEG.0) * f(0.618_034))
            .to_radians();
            let d =
                CAMERA_DISTANCE_M.0 + (CAMERA_DISTANCE_M.1 - CAMERA_DISTANCE_M.0) * f(0.381_966);
            let eye = target + d * Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            look_at(&eye, &target, &Vector3::z()).expect("elevation below 90°")
        })
        .collect()
}

/// One object ready for ray casting: mesh and bounds in the table frame.
struct RenderMesh {
    object_id: u32,
    rgb: [f64; 3],
    mesh: ParryMesh,
    lo: Point3<f64>,
    hi: Point3<f64>,
}

/// The scene's objects as ray-castable meshes in the table frame.
pub struct RenderScene {
    meshes: Vec<RenderMesh>,
}

impl RenderScene {
    /// Posed meshes of the settled objects. An object that cannot be meshed is an error (rather than
    /// missing from the images while present in the annotations).
    pub fn new(scene: &SettledScene, library: &[ObjectInfo]) -> Result<Self, DataError> {
        let meshes = scene
            .placements
            .iter()
            .map(|p| {
                let info = &library[p.object_id as usize];
                let mesh = info.object()?.mesh();
                let verts: Vec<Point3<f64>> = mesh.vertices.iter().map(|v| p.pose * v).collect();
                let (mut lo, mut hi) = (verts[0], verts[0]);
                for v in &verts {
                    lo = lo.inf(v);
                    hi = hi.sup(v);
                }
                let pv: Vec<Vector> = verts
                    .iter()
                    .map(|v| Vector::new(v.x as f32, v.y as f32, v.z as f32))
                    .collect();
                let m = ParryMesh::new(pv, mesh.faces.clone()).map_err(|e| {
                    DataError::format(
                        format!("object {}", p.object_id),
                        format!("cannot ray-cast its mesh: {e:?}"),
                    )
                })?;
                Ok(RenderMesh {
                    object_id: p.object_id,
                    rgb: info.rgb.map(f64::from),
                    mesh: m,
                    lo,
                    hi,
                })
            })
            .collect::<Result<_, DataError>>()?;
        Ok(Self { meshes })
    }
}

/// One rendered view.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Shaded colour.
    pub rgb: RgbImage,
    /// Depth with sensor noise, mm.
    pub depth: DepthImage,
    /// Object id + 1 per pixel, 0 for table and background.
    pub label: LabelImage,
}

struct Hit {
    depth: f64,
    normal: Vector3<f64>,
    rgb: [f64; 3],
    label: u8,
}

fn cast(
    scene: &RenderScene,
    eye: &Point3<f64>,
    dir: &Vector3<f64>,
    candidates: &[usize],
) -> Option<Hit> {
    let mut best: Option<Hit> = None;
    // Table top z = 0.
    if dir.z < 0.0 {
        let t = -eye.z / dir.z;
        let p = eye + t * dir;
        if p.x.abs() < TABLE_HALF_M && p.y.abs() < TABLE_HALF_M {
            let checker = if ((p.x / 0.05).floor() + (p.y / 0.05).floor()) as i64 % 2 == 0 {
                1.0
            } else {
                0.93
            };
            best = Some(Hit {
                depth: t,
                normal: Vector3::z(),
                rgb: TABLE_RGB.map(|c| c * checker),
                label: 0,
            });
        }
    }
    let ray = Ray::new(
        Vector::new(eye.x as f32, eye.y as f32, eye.z as f32),
        Vector::new(dir.x as f32, dir.y as f32, dir.z as f32),
    );
    for &i in candidates {
        let RenderMesh {
            object_id: id,
            rgb,
            mesh,
            ..
        } = &scene.meshes[i];
        let max = best.as_ref().map_or(MAX_DEPTH_M, |b| b.depth) as f32;
        if let Some(hit) = mesh.cast_ray_and_get_normal(&Pose::IDENTITY, &ray, max, false) {
            let n = Vector3::new(
                f64::from(hit.normal.x),
                f64::from(hit.normal.y),
                f64::from(hit.normal.z),
            );
            best = Some(Hit {
                depth: f64::from(hit.time_of_impact),
                normal: n,
                rgb: *rgb,
                label: (*id + 1).min(255) as u8,
            });
        }
    }
    best
}

/// Renders a [`WIDTH`] x [`HEIGHT`] view from a camera → table pose.
pub fn render(
    scene: &RenderScene,
    camera_to_table: &Matrix4<f64>,
    k: &Intrinsics,
    noise_seed: u64,
) -> Frame {
    render_sized(scene, camera_to_table, k, (WIDTH, HEIGHT), noise_seed)
}

/// Renders a `(width, height)` view from a camera → table pose. `dir` uses a camera-z of 1, so hit
/// times are depths.
pub fn render_sized(
    scene: &RenderScene,
    camera_to_table: &Matrix4<f64>,
    k: &Intrinsics,
    (width, height): (u32, u32),
    noise_seed: u64,
) -> Frame {
    let r = camera_to_table.fixed_view::<3, 3>(0, 0).into_owned();
    let eye = Point3::new(
        camera_to_table[(0, 3)],
        camera_to_table[(1, 3)],
        camera_to_table[(2, 3)],
    );
    let table_to_camera = camera_to_table.try_inverse().expect("rigid camera pose");
    // Screen boxes of the objects: only rays inside one are cast against that mesh.
    let boxes: Vec<Option<[f64; 4]>> = scene
        .meshes
        .iter()
        .map(|RenderMesh { lo, hi, .. }| {
            let mut b = [
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ];
            for c in 0..8 {
                let p = Point3::new(
                    if c & 1 == 0 { lo.x } else { hi.x },
                    if c & 2 == 0 { lo.y } else { hi.y },
                    if c & 4 == 0 { lo.z } else { hi.z },
                );
                let q = table_to_camera.transform_point(&p);
                let (u, v) = k.project(&q)?;
                b = [b[0].min(u), b[1].min(v), b[2].max(u), b[3].max(v)];
            }
            Some(b)
        })
        .collect();
    let light = (Vector3::new(0.3, 0.2, 1.0)).normalize();
    let (w, h) = (width as usize, height as usize);
    let pixels: Vec<(f64, [u8; 3], u8, f64)> = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (u, v) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
            let cands: Vec<usize> = boxes
                .iter()
                .enumerate()
                .filter(|(_, b)| {
                    b.is_some_and(|b| {
                        u >= b[0] - 1.0 && u <= b[2] + 1.0 && v >= b[1] - 1.0 && v <= b[3] + 1.0
                    })
                })
                .map(|(j, _)| j)
                .collect();
            let dir_cam = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
            let dir = r * dir_cam;
            match cast(scene, &eye, &dir, &cands) {
                Some(hit) => {
                    let n = if hit.normal.dot(&dir) > 0.0 {
                        -hit.normal
                    } else {
                        hit.normal
                    };
                    let shade = 0.35 + 0.65 * n.dot(&light).max(0.0);
                    let cos_view = n.dot(&(-dir.normalize())).clamp(0.0, 1.0);
                    (
                        hit.depth,
                        hit.rgb.map(|c| (c * shade).clamp(0.0, 255.0) as u8),
                        hit.label,
                        cos_view,
                    )
                }
                None => (0.0, [25, 25, 30], 0, 0.0),
            }
        })
        .collect();
    // Sensor: axial noise, grazing-angle and depth-edge dropout.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(noise_seed);
    let grazing = GRAZING_DEG.to_radians().cos();
    let mut depth = vec![0u16; w * h];
    for i in 0..w * h {
        let z = pixels[i].0;
        if z <= 0.0 {
            continue;
        }
        let (x, y) = (i % w, i / w);
        let edge = [(1i64, 0i64), (-1, 0), (0, 1), (0, -1)]
            .iter()
            .any(|(dx, dy)| {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                nx >= 0
                    && ny >= 0
                    && (nx as usize) < w
                    && (ny as usize) < h
                    && (pixels[ny as usize * w + nx as usize].0 - z).abs() > EDGE_JUMP_M
            });
        let sigma = NOISE_A + NOISE_B * (z - NOISE_C).powi(2);
        let noisy = z + sigma * normal(&mut rng);
        let drop = pixels[i].3 < grazing || (edge && rng.random::<f64>() < EDGE_DROPOUT);
        if !drop {
            depth[i] = (noisy * 1000.0).round().clamp(0.0, 65535.0) as u16;
        }
    }
    Frame {
        rgb: Image {
            width,
            height,
            data: pixels.iter().flat_map(|p| p.1).collect(),
        },
        depth: Image {
            width,
            height,
            data: depth,
        },
        label: Image {
            width,
            height,
            data: pixels.iter().map(|p| p.2).collect(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::objects::{LibraryConfig, ObjectLibrary};
    use crate::scene::settle;

    #[test]
    fn cameras_are_on_the_arc_and_look_at_the_table() {
        for pose in camera_arc(8, 2) {
            let eye = Point3::new(pose[(0, 3)], pose[(1, 3)], pose[(2, 3)]);
            let d = (eye - Point3::new(0.0, 0.0, 0.03)).norm();
            assert!((0.449..=0.751).contains(&d), "distance {d}");
            let el = ((eye.z - 0.03) / d).asin().to_degrees();
            assert!((19.9..=70.1).contains(&el), "elevation {el}");
        }
    }

    #[test]
    fn depth_matches_geometry_and_labels_cover_objects() {
        let lib = ObjectLibrary::generate(&LibraryConfig::quick(), 3);
        let chosen: Vec<_> = lib
            .objects
            .iter()
            .take(5)
            .map(|o| (o, o.object().unwrap()))
            .collect();
        let scene = settle(&chosen, 4);
        let rs = RenderScene::new(&scene, &lib.objects).unwrap();
        let cam = camera_arc(1, 5)[0];
        let f = render(&rs, &cam, &INTRINSICS, 9);
        let labelled = f.label.data.iter().filter(|&&l| l > 0).count();
        assert!(labelled > 500, "objects visible: {labelled} pixels");
        // Table pixels: depth of the plane z = 0 within the noise.
        let mut checked = 0;
        for (i, &d) in f.depth.data.iter().enumerate().step_by(97) {
            if d == 0 || f.label.data[i] != 0 {
                continue;
            }
            let (u, v) = ((i % 640) as f64 + 0.5, (i / 640) as f64 + 0.5);
            let p_cam = INTRINSICS.unproject(u, v, f64::from(d) / 1000.0);
            let p_table = cam.transform_point(&p_cam);
            if p_table.x.abs() < 0.45 && p_table.y.abs() < 0.45 {
                assert!(p_table.z.abs() < 0.012, "table point at z = {}", p_table.z);
                checked += 1;
            }
        }
        assert!(checked > 50);
    }
}
