//! An RGB-D frame on disk as a folder (`mmgrasp predict --rgbd DIR`): flat (`depth.png`, optional
//! `rgb.png`, and `camK.npy` or a camera file), or GraspNet-1Billion's own layout, a camera folder
//! `scene_xxxx/realsense` (`depth/NNNN.png`, `rgb/NNNN.png`, `camK.npy`) or its scene folder, with the
//! frame number chosen. The camera goes through the same checks as a camera file
//! ([`CameraFile::check`]); a bare `camK.npy` means depth in millimetres (GraspNet's `factor_depth`
//! 1000, ROS's REP 118).

use std::path::{Path, PathBuf};

use crate::camera::{Camera, CameraFile, IntrinsicMatrix};
use crate::error::{read_bounded, SensorError};
use crate::limits::{MAX_CONFIG_BYTES, MAX_IMAGE_BYTES};
use crate::rgbd::{decode_images, RgbdImages};

/// Camera files a flat folder may hold instead of `camK.npy`, looked for in this order.
pub const CAMERA_FILES: [&str; 4] = ["camera.toml", "camera.json", "camera_info.yaml", "camK.npy"];

/// Depth units per metre of a bare intrinsic matrix: millimetres (GraspNet, REP 118).
pub const MILLIMETRE_FACTOR_DEPTH: f64 = 1000.0;

/// The files of one frame of a folder.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbdFiles {
    /// The depth image.
    pub depth: PathBuf,
    /// The registered RGB image, when the folder has it.
    pub rgb: Option<PathBuf>,
    /// The camera: a camera file (TOML, JSON, camera_info YAML) or a `(3, 3)` `camK.npy`.
    pub camera: PathBuf,
    /// The frame's segmentation map when the folder has one (`label.png`, GraspNet's
    /// `label/NNNN.png`).
    pub label: Option<PathBuf>,
}

fn missing(path: &Path, what: &str) -> SensorError {
    SensorError::new(
        path.display().to_string(),
        crate::ErrorKind::NotFound,
        format!("{what} is not there"),
    )
}

impl RgbdFiles {
    /// Finds the frame's files in `dir`; `image` picks the frame of GraspNet's layout and must be
    /// absent for a flat folder.
    pub fn locate(dir: &Path, image: Option<usize>) -> Result<Self, SensorError> {
        let input = dir.display().to_string();
        let flat = dir.join("depth.png");
        if flat.is_file() {
            if image.is_some() {
                return Err(SensorError::invalid(
                    input,
                    "holds one frame (depth.png): a frame number is for GraspNet's layout",
                ));
            }
            let camera = CAMERA_FILES
                .iter()
                .map(|f| dir.join(f))
                .find(|p| p.is_file())
                .ok_or_else(|| {
                    missing(
                        dir,
                        &format!("a camera file (one of {})", CAMERA_FILES.join(", ")),
                    )
                })?;
            let (rgb, label) = (dir.join("rgb.png"), dir.join("label.png"));
            return Ok(Self {
                depth: flat,
                rgb: rgb.is_file().then_some(rgb),
                camera,
                label: label.is_file().then_some(label),
            });
        }
        let camera_dir = if dir.join("depth").is_dir() {
            dir.to_path_buf()
        } else if dir.join("realsense").join("depth").is_dir() {
            dir.join("realsense")
        } else {
            return Err(SensorError::invalid(
                input,
                "neither depth.png nor GraspNet's depth/NNNN.png (a scene_xxxx/realsense folder) is there",
            ));
        };
        let Some(i) = image else {
            return Err(SensorError::invalid(
                camera_dir.display().to_string(),
                "a GraspNet camera folder: choose the frame (--image N, depth/NNNN.png)",
            ));
        };
        let frame = |kind: &str| camera_dir.join(kind).join(format!("{i:04}.png"));
        let depth = frame("depth");
        if !depth.is_file() {
            return Err(missing(&depth, "the frame's depth image"));
        }
        let camera = camera_dir.join("camK.npy");
        if !camera.is_file() {
            return Err(missing(&camera, "the intrinsics"));
        }
        let (rgb, label) = (frame("rgb"), frame("label"));
        Ok(Self {
            depth,
            rgb: rgb.is_file().then_some(rgb),
            camera,
            label: label.is_file().then_some(label),
        })
    }

    /// Reads and checks the frame: the images (with `mask`, bytes of a mask PNG) and the camera,
    /// which must be for the depth image's size. `need_rgb`: refuse a frame without its RGB image.
    pub fn read(
        &self,
        mask: Option<&[u8]>,
        need_rgb: bool,
    ) -> Result<(RgbdImages, Camera), SensorError> {
        if need_rgb && self.rgb.is_none() {
            return Err(missing(
                &self.depth,
                "the RGB image beside this depth image (rgb.png; rgb/NNNN.png in GraspNet's layout), which an instruction needs,",
            ));
        }
        let depth = read_bounded(&self.depth, MAX_IMAGE_BYTES)?;
        let rgb = self
            .rgb
            .as_deref()
            .map(|p| read_bounded(p, MAX_IMAGE_BYTES))
            .transpose()?;
        let images = decode_images(&depth, rgb.as_deref(), mask).map_err(|e| SensorError {
            input: format!("{} ({})", self.depth.display(), e.input),
            ..e
        })?;
        let size = (images.depth.width, images.depth.height);
        let camera = read_camera_for(&self.camera, size)?;
        Ok((images, camera))
    }
}

/// A checked camera for a bare intrinsic matrix: the image size given, depth in millimetres.
pub fn camera_from_k(
    input: &str,
    k: [[f64; 3]; 3],
    size: (u32, u32),
) -> Result<Camera, SensorError> {
    let mut file = CameraFile::empty();
    file.width = size.0;
    file.height = size.1;
    file.k = Some(IntrinsicMatrix::Rows(k));
    file.factor_depth = Some(MILLIMETRE_FACTOR_DEPTH);
    file.check(input)
}

/// Parses a `(3, 3)` `camK.npy`.
pub fn parse_k_npy(input: &str, bytes: &[u8]) -> Result<[[f64; 3]; 3], SensorError> {
    let a = mmgrasp_data::npy::parse_f64_array(bytes)
        .map_err(|e| SensorError::format(input, format!("camK .npy: {e}")))?;
    if a.shape() != [3, 3] {
        return Err(SensorError::invalid(
            input,
            format!("an intrinsic matrix must be (3, 3), found {:?}", a.shape()),
        ));
    }
    Ok(std::array::from_fn(|r| std::array::from_fn(|c| a[[r, c]])))
}

/// Reads a camera (a camera file, or a `camK.npy` with depth in mm) and checks that it is for an
/// image of `size`.
pub fn read_camera_for(path: &Path, size: (u32, u32)) -> Result<Camera, SensorError> {
    let input = path.display().to_string();
    let bytes = read_bounded(path, MAX_CONFIG_BYTES)?;
    let camera = if crate::depth_npy::is_npy(&bytes) {
        camera_from_k(&input, parse_k_npy(&input, &bytes)?, size)?
    } else {
        crate::camera::parse_camera(&input, crate::config::utf8(&input, &bytes)?)?
    };
    if camera.size != size {
        return Err(SensorError::invalid(
            input,
            format!(
                "the camera is for {}x{} images, the depth image is {}x{}",
                camera.size.0, camera.size.1, size.0, size.1
            ),
        ));
    }
    Ok(camera)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_png16(path: &Path, w: u32, h: u32, v: u16) {
        let img = mmgrasp_data::image::Image {
            width: w,
            height: h,
            data: vec![v; (w * h) as usize],
        };
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        mmgrasp_data::image::write_depth(path, &img).unwrap();
    }

    fn write_k(path: &Path, k: [[f64; 3]; 3]) {
        let a = ndarray::Array2::from_shape_fn((3, 3), |(r, c)| k[r][c]);
        let mut out = Vec::new();
        ndarray_npy::WriteNpyExt::write_npy(&a, &mut out).unwrap();
        std::fs::write(path, out).unwrap();
    }

    const K: [[f64; 3]; 3] = [[60.0, 0.0, 4.0], [0.0, 60.0, 3.0], [0.0, 0.0, 1.0]];

    #[test]
    fn graspnet_layout_and_flat_folders_read_with_checked_cameras() {
        let root = tempfile::tempdir().unwrap();
        let cam = root.path().join("scene_0100/realsense");
        write_png16(&cam.join("depth/0003.png"), 8, 6, 600);
        write_k(&cam.join("camK.npy"), K);
        for dir in [cam.clone(), root.path().join("scene_0100")] {
            let files = RgbdFiles::locate(&dir, Some(3)).unwrap();
            assert_eq!(files.depth, cam.join("depth/0003.png"));
            assert_eq!(files.rgb, None);
            let (images, camera) = files.read(None, false).unwrap();
            assert_eq!((images.depth.width, camera.factor_depth), (8, 1000.0));
            let e = files.read(None, true).unwrap_err();
            assert!(e.message.contains("RGB image"), "{e}");
        }
        let e = RgbdFiles::locate(&cam, None).unwrap_err();
        assert!(e.message.contains("--image"), "{e}");
        let e = RgbdFiles::locate(&cam, Some(4)).unwrap_err();
        assert!(e.input.ends_with("0004.png"), "{e}");

        // A flat folder with a camera file; the file must be for the image's size.
        let flat = root.path().join("flat");
        write_png16(&flat.join("depth.png"), 8, 6, 600);
        let toml = "width = 8\nheight = 6\nfx = 60.0\nfy = 60.0\ncx = 4.0\ncy = 3.0\ndepth_scale = 0.001\n";
        std::fs::write(flat.join("camera.toml"), toml).unwrap();
        let (_, camera) = RgbdFiles::locate(&flat, None)
            .unwrap()
            .read(None, false)
            .unwrap();
        assert_eq!(camera.intrinsics.fx, 60.0);
        std::fs::write(
            flat.join("camera.toml"),
            toml.replace("width = 8", "width = 16"),
        )
        .unwrap();
        let e = RgbdFiles::locate(&flat, None)
            .unwrap()
            .read(None, false)
            .unwrap_err();
        assert!(e.message.contains("16x6 images"), "{e}");
    }

    #[test]
    fn a_bad_intrinsic_matrix_gets_the_camera_checks() {
        let root = tempfile::tempdir().unwrap();
        write_png16(&root.path().join("depth.png"), 8, 6, 600);
        // The principal point of a 1280x720 camera, outside this 8x6 image.
        write_k(
            &root.path().join("camK.npy"),
            [[927.0, 0.0, 651.0], [0.0, 927.0, 349.0], [0.0, 0.0, 1.0]],
        );
        let e = RgbdFiles::locate(root.path(), None)
            .unwrap()
            .read(None, false)
            .unwrap_err();
        assert!(e.message.contains("outside the 8x6 image"), "{e}");
        let e = RgbdFiles::locate(root.path(), Some(0)).unwrap_err();
        assert!(e.message.contains("one frame"), "{e}");
    }
}
