//! The hostile-input corpus (tests/corpus, written by scripts/make_corpus.py, plus fuzzer finds):
//! every reader must refuse every file of its folder with an error: no panic, no abort, no hang,
//! no allocation the input did not pay for. The server answers the cloud and image cases 4xx.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use mmgrasp::geometry::gripper_spec::GripperSpec;

fn corpus(kind: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/corpus")
        .join(kind);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    assert!(!files.is_empty(), "{} is empty", dir.display());
    files
}

/// Runs `read` on every file of `kind`; each must return an error (its message is not empty).
fn every_file_is_refused(kind: &str, read: impl Fn(&[u8]) -> Result<(), String>) {
    for path in corpus(kind) {
        let bytes = std::fs::read(&path).unwrap();
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        match catch_unwind(AssertUnwindSafe(|| read(&bytes))) {
            Ok(Ok(())) => panic!("{kind}/{name} was accepted"),
            Ok(Err(m)) => assert!(!m.trim().is_empty(), "{kind}/{name}: empty message"),
            Err(_) => panic!("{kind}/{name} panicked"),
        }
    }
}

#[test]
fn clouds() {
    every_file_is_refused("cloud", |b| {
        let c = mmgrasp::sensor::cloud::parse_cloud("cloud", b).map_err(|e| e.to_string())?;
        c.validated("cloud", mmgrasp::sensor::NonFinite::Reject)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}

#[test]
fn images() {
    every_file_is_refused("png", |b| {
        // None of them is a valid image of any kind.
        let d = mmgrasp::data::image::parse_depth(b).map(|_| ());
        let r = mmgrasp::data::image::parse_rgb(b).map(|_| ());
        let l = mmgrasp::data::image::parse_label(b).map(|_| ());
        match (d, r, l) {
            (Err(e), Err(_), Err(_)) => Err(e.to_string()),
            _ => Ok(()),
        }
    });
}

#[test]
fn sdf_files() {
    every_file_is_refused("sdf", |b| {
        let text = String::from_utf8_lossy(b);
        mmgrasp::geometry::Sdf::parse_text(
            &text,
            mmgrasp::geometry::OutOfGrid::SampledSurface { seed: 0 },
        )
        .map(|_| ())
    });
}

#[test]
fn annotation_xml() {
    every_file_is_refused("xml", |b| {
        let text = std::str::from_utf8(b).map_err(|e| e.to_string())?;
        let objects = mmgrasp::data::annotation::parse_annotation(text)?;
        if objects.is_empty() {
            return Err("no objects".into());
        }
        Ok(())
    });
}

#[test]
fn float_depth_images() {
    use mmgrasp::sensor::depth_float::{is_exr, is_tiff, parse_depth_exr, parse_depth_tiff};
    every_file_is_refused("depth_float", |b| {
        let e = if is_tiff(b) {
            parse_depth_tiff(b).map(|_| ())
        } else if is_exr(b) {
            parse_depth_exr(b).map(|_| ())
        } else {
            return Err("neither TIFF nor OpenEXR".into());
        };
        e.map_err(|e| e.to_string())
    });
}

#[test]
fn camera_files() {
    every_file_is_refused("camera", |b| {
        let text = std::str::from_utf8(b).map_err(|e| e.to_string())?;
        mmgrasp::sensor::camera::parse_camera("camera", text)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}

#[test]
fn gripper_files() {
    every_file_is_refused("gripper", |b| {
        let text = std::str::from_utf8(b).map_err(|e| e.to_string())?;
        let g: GripperSpec =
            mmgrasp::sensor::config::parse_config("gripper", text).map_err(|e| e.to_string())?;
        g.check()
    });
}

#[test]
fn instructions() {
    every_file_is_refused("instruction", |b| {
        let text = std::str::from_utf8(b).map_err(|e| e.to_string())?;
        mmgrasp::serve::request::check_instruction(text)
            .map(|_| ())
            .map_err(|e| e.to_string())
    });
}

/// Ten million real points are refused by the header, before the data is widened.
#[test]
fn ten_million_points() {
    let n = 10_000_000usize;
    let mut bytes = Vec::new();
    ndarray_npy::WriteNpyExt::write_npy(&ndarray::Array2::<f32>::zeros((n, 3)), &mut bytes)
        .unwrap();
    let e = mmgrasp::sensor::cloud::parse_cloud("big.npy", &bytes).unwrap_err();
    assert_eq!(e.kind, mmgrasp::sensor::ErrorKind::TooLarge, "{e}");
}
