//! PLY / PCD / NPY clouds: parse, then validate.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(c) = mmgrasp_sensor::cloud::parse_cloud("fuzz", data) {
        let _ = c.validated("fuzz", mmgrasp_sensor::NonFinite::Drop);
    }
});
