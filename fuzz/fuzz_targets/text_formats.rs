//! The text formats: camera files (TOML / JSON), the SDF text, annotation XML, PCD headers.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = mmgrasp_sensor::camera::parse_camera("fuzz", text);
    let _ = mmgrasp_sensor::workspace::Workspace::parse(text);
    let _ = mmgrasp_geometry::Sdf::parse_text(text, mmgrasp_geometry::OutOfGrid::AllSurface);
    let _ = mmgrasp_data::annotation::parse_annotation(text);
});
