//! `mmgrasp data show`: one frame as a picture — RGB, depth, segmentation, and the cloud seen from a
//! second viewpoint with the best label grasps drawn as grippers (green: low μ, red: high μ).

use std::path::Path;

use anyhow::{Context, Result};
use mmgrasp_baseline::oracle::oracle_grasps;
use mmgrasp_data::camera::depth_to_cloud;
use mmgrasp_data::image::{read_depth, read_label, read_rgb, write_rgb, Image, RgbImage};
use mmgrasp_data::{Camera, GraspNetRoot};
use mmgrasp_geometry::{Grasp, Point3, Rotation3, Vector3};

/// Label grasps drawn per object.
const GRASPS_PER_OBJECT: usize = 3;

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<[u8; 3]>,
}

impl Canvas {
    fn new(w: usize, h: usize) -> Self {
        Self {
            w,
            h,
            px: vec![[20, 20, 24]; w * h],
        }
    }

    fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            self.px[y as usize * self.w + x as usize] = c;
        }
    }

    fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 4000);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            for (dx, dy) in [(0, 0), (1, 0), (0, 1)] {
                self.set(x as i64 + dx, y as i64 + dy, c);
            }
        }
    }

    fn blit(&mut self, img: &RgbImage, ox: usize, oy: usize) {
        for y in 0..img.height as usize {
            for x in 0..img.width as usize {
                let i = 3 * (y * img.width as usize + x);
                self.set(
                    (ox + x) as i64,
                    (oy + y) as i64,
                    [img.data[i], img.data[i + 1], img.data[i + 2]],
                );
            }
        }
    }
}

fn colour_of(id: u8) -> [u8; 3] {
    if id == 0 {
        return [40, 40, 40];
    }
    let h = (f64::from(id) * 0.618_034).fract();
    let f = |k: f64| ((((h + k) * 6.0) % 6.0 - 3.0).abs() - 1.0).clamp(0.0, 1.0);
    [
        (255.0 * f(0.0)) as u8,
        (255.0 * f(2.0 / 3.0)) as u8,
        (255.0 * f(1.0 / 3.0)) as u8,
    ]
}

/// A depth buffer for drawing points as 2x2 splats, nearest wins (sparse clouds read as surfaces).
struct ZBuffer {
    w: usize,
    h: usize,
    depth: Vec<f64>,
}

impl ZBuffer {
    fn new(w: usize, h: usize) -> Self {
        Self {
            w,
            h,
            depth: vec![f64::INFINITY; w * h],
        }
    }

    /// The pixels (x, y) of the splat at `(u, v)` that a point at depth `z` wins.
    fn splat(&mut self, u: f64, v: f64, z: f64) -> Vec<(usize, usize)> {
        let mut won = Vec::with_capacity(4);
        for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let (x, y) = (u as i64 + du, v as i64 + dv);
            if x < 0 || y < 0 || x as usize >= self.w || y as usize >= self.h {
                continue;
            }
            let j = y as usize * self.w + x as usize;
            if z < self.depth[j] {
                self.depth[j] = z;
                won.push((x as usize, y as usize));
            }
        }
        won
    }
}

/// Gripper wireframe segments in the gripper frame, m.
fn gripper_segments(g: &Grasp) -> Vec<(Vector3<f64>, Vector3<f64>)> {
    let (w, d) = (g.width / 2.0, g.depth);
    let v = Vector3::new;
    vec![
        (v(-0.02, -w, 0.0), v(-0.02, w, 0.0)),
        (v(-0.02, -w, 0.0), v(d, -w, 0.0)),
        (v(-0.02, w, 0.0), v(d, w, 0.0)),
        (v(-0.06, 0.0, 0.0), v(-0.02, 0.0, 0.0)),
    ]
}

/// Writes the four-panel picture of a frame with its best label grasps (green: low μ, red: high μ).
pub fn show_frame(root: &Path, scene: u32, frame: usize, out: &Path) -> Result<()> {
    let ds = GraspNetRoot::new(root);
    let grasps = oracle_grasps(&ds, scene, Camera::Realsense, frame, GRASPS_PER_OBJECT)
        .context("reading the labels for the grasp overlay")?;
    let overlay: Vec<(Grasp, [u8; 3])> = grasps
        .grasps
        .iter()
        .map(|g| {
            let mu = 1.1 - g.score;
            let c = [
                (255.0 * (mu / 1.2).clamp(0.0, 1.0)) as u8,
                (255.0 * (1.0 - mu / 1.2).clamp(0.0, 1.0)) as u8,
                40,
            ];
            (*g, c)
        })
        .collect();
    draw_frame(root, scene, frame, &overlay, out)
}

/// Writes the four-panel picture of a frame (RGB, depth, segmentation, the cloud from a second
/// viewpoint) with `grasps` drawn as coloured gripper wireframes on the RGB image and the cloud; the
/// first grasp is drawn last, on top.
pub fn draw_frame(
    root: &Path,
    scene: u32,
    frame: usize,
    grasps: &[(Grasp, [u8; 3])],
    out: &Path,
) -> Result<()> {
    let ds = GraspNetRoot::new(root);
    let cam = Camera::Realsense;
    let rgb = read_rgb(&ds.frame_file(scene, cam, "rgb", frame, "png"))?;
    let depth = read_depth(&ds.frame_file(scene, cam, "depth", frame, "png"))?;
    let label = read_label(&ds.frame_file(scene, cam, "label", frame, "png"))?;
    let k = ds.intrinsics(scene, cam)?;
    let (w, h) = (rgb.width as usize, rgb.height as usize);
    let mut canvas = Canvas::new(2 * w, 2 * h);
    canvas.blit(&rgb, 0, 0);
    let valid: Vec<u16> = depth.data.iter().copied().filter(|&d| d > 0).collect();
    let (dmin, dmax) = (
        valid.iter().min().copied().unwrap_or(0),
        valid.iter().max().copied().unwrap_or(1),
    );
    let depth_rgb: Vec<u8> = depth
        .data
        .iter()
        .flat_map(|&d| {
            if d == 0 {
                [0, 0, 0]
            } else {
                let t = f64::from(d - dmin) / f64::from((dmax - dmin).max(1));
                [
                    (255.0 * (1.0 - t)) as u8,
                    (200.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8,
                    (255.0 * t) as u8,
                ]
            }
        })
        .collect();
    canvas.blit(
        &Image {
            width: depth.width,
            height: depth.height,
            data: depth_rgb,
        },
        w,
        0,
    );
    let seg: Vec<u8> = label.data.iter().flat_map(|&l| colour_of(l)).collect();
    canvas.blit(
        &Image {
            width: label.width,
            height: label.height,
            data: seg,
        },
        0,
        h,
    );

    // The cloud from a second viewpoint: rotated 35° about the cloud's vertical through its centre.
    let cloud: Vec<(usize, Point3<f64>)> = depth_to_cloud(&depth, &k, 1000.0);
    let center = cloud
        .iter()
        .fold(Vector3::zeros(), |a, (_, p)| a + p.coords)
        / cloud.len().max(1) as f64;
    let rot = Rotation3::from_axis_angle(&Vector3::y_axis(), 35f64.to_radians())
        * Rotation3::from_axis_angle(&Vector3::x_axis(), -20f64.to_radians());
    let view = |p: &Point3<f64>| -> Option<(f64, f64, f64)> {
        let q = rot * (p.coords - center) + Vector3::new(0.0, 0.0, 0.7 * center.norm());
        let (u, v) = k.project(&Point3::from(q))?;
        Some((u + w as f64, v + h as f64, q.z))
    };
    let mut zbuf = ZBuffer::new(w, h);
    for (i, p) in &cloud {
        let Some((u, v, z)) = view(p) else { continue };
        for (x, y) in zbuf.splat(u - w as f64, v - h as f64, z) {
            canvas.set(
                (x + w) as i64,
                (y + h) as i64,
                [rgb.data[3 * i], rgb.data[3 * i + 1], rgb.data[3 * i + 2]],
            );
        }
    }
    let direct = |p: &Point3<f64>| -> Option<(f64, f64, f64)> {
        let (u, v) = k.project(p)?;
        Some((u, v, p.z))
    };
    for (g, c) in grasps.iter().rev() {
        for (a, b) in gripper_segments(g) {
            let pa = g.translation + g.rotation * a;
            let pb = g.translation + g.rotation * b;
            if let (Some(a), Some(b)) = (view(&pa), view(&pb)) {
                canvas.line((a.0, a.1), (b.0, b.1), *c);
            }
            if let (Some(a), Some(b)) = (direct(&pa), direct(&pb)) {
                if a.0.max(b.0) < w as f64 && a.1.max(b.1) < h as f64 {
                    canvas.line((a.0, a.1), (b.0, b.1), *c);
                }
            }
        }
    }
    let img = Image {
        width: (2 * w) as u32,
        height: (2 * h) as u32,
        data: canvas.px.iter().flatten().copied().collect(),
    };
    write_rgb(out, &img)?;
    Ok(())
}

/// Writes `rgb` with `rects` (pixel boxes `[u0, v0, u1, v1]`) outlined and `grasps` drawn as gripper
/// wireframes projected by `k` (the first grasp on top): the picture of an instructed prediction.
pub fn draw_on_image(
    rgb: &RgbImage,
    k: &mmgrasp_data::Intrinsics,
    rects: &[([f64; 4], [u8; 3])],
    grasps: &[(Grasp, [u8; 3])],
    out: &Path,
) -> Result<()> {
    write_rgb(out, &render_on_image(rgb, k, rects, grasps))
        .with_context(|| format!("writing {}", out.display()))
}

/// [`draw_on_image`]'s picture, in memory.
pub fn render_on_image(
    rgb: &RgbImage,
    k: &mmgrasp_data::Intrinsics,
    rects: &[([f64; 4], [u8; 3])],
    grasps: &[(Grasp, [u8; 3])],
) -> RgbImage {
    let (w, h) = (rgb.width as usize, rgb.height as usize);
    let mut canvas = Canvas::new(w, h);
    canvas.blit(rgb, 0, 0);
    for ([u0, v0, u1, v1], c) in rects {
        for (a, b) in [
            ((*u0, *v0), (*u1, *v0)),
            ((*u1, *v0), (*u1, *v1)),
            ((*u1, *v1), (*u0, *v1)),
            ((*u0, *v1), (*u0, *v0)),
        ] {
            canvas.line(a, b, *c);
        }
    }
    for (g, c) in grasps.iter().rev() {
        for (a, b) in gripper_segments(g) {
            let pa = g.translation + g.rotation * a;
            let pb = g.translation + g.rotation * b;
            if let (Some(a), Some(b)) = (k.project(&pa), k.project(&pb)) {
                canvas.line(a, b, *c);
            }
        }
    }
    Image {
        width: rgb.width,
        height: rgb.height,
        data: canvas.px.iter().flatten().copied().collect(),
    }
}

/// Pixels of a cloud picture without a camera image.
pub const SPLAT_SIZE: (u32, u32) = (640, 480);
/// Margin around the cloud in a splat picture, as a fraction of the image.
const SPLAT_MARGIN: f64 = 0.08;

/// A picture of a camera-frame cloud seen from the camera (its colours, or shaded by depth: near
/// light, far dark), z-buffered, with the intrinsics of the virtual camera that fits it into
/// [`SPLAT_SIZE`]; grasps can then be drawn on it with [`render_on_image`].
pub fn splat_cloud(
    points: &[Point3<f64>],
    colors: Option<&[[u8; 3]]>,
) -> (RgbImage, mmgrasp_data::Intrinsics) {
    let (w, h) = (f64::from(SPLAT_SIZE.0), f64::from(SPLAT_SIZE.1));
    let front: Vec<usize> = (0..points.len()).filter(|&i| points[i].z > 1e-3).collect();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let (mut zmin, mut zmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for &i in &front {
        let p = points[i];
        for (a, v) in [p.x / p.z, p.y / p.z].into_iter().enumerate() {
            lo[a] = lo[a].min(v);
            hi[a] = hi[a].max(v);
        }
        zmin = zmin.min(p.z);
        zmax = zmax.max(p.z);
    }
    let span = ((hi[0] - lo[0]) / w).max((hi[1] - lo[1]) / h).max(1e-6);
    let f = (1.0 - 2.0 * SPLAT_MARGIN) / span;
    let k = mmgrasp_data::Intrinsics {
        fx: f,
        fy: f,
        cx: w / 2.0 - f * (lo[0] + hi[0]) / 2.0,
        cy: h / 2.0 - f * (lo[1] + hi[1]) / 2.0,
    };
    let (wi, hi_px) = (SPLAT_SIZE.0 as usize, SPLAT_SIZE.1 as usize);
    let mut zbuf = ZBuffer::new(wi, hi_px);
    let mut px = vec![[20u8, 20, 24]; wi * hi_px];
    for &i in &front {
        let p = points[i];
        let Some((u, v)) = k.project(&p) else {
            continue;
        };
        let c = colors.map_or_else(
            || {
                let t = if zmax > zmin {
                    (p.z - zmin) / (zmax - zmin)
                } else {
                    0.0
                };
                let g = (230.0 - 160.0 * t) as u8;
                [g, g, g]
            },
            |c| c[i],
        );
        for (x, y) in zbuf.splat(u, v, p.z) {
            px[y * wi + x] = c;
        }
    }
    let img = Image {
        width: SPLAT_SIZE.0,
        height: SPLAT_SIZE.1,
        data: px.into_iter().flatten().collect(),
    };
    (img, k)
}
