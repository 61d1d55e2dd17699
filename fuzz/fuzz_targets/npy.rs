//! `.npy` arrays (grasp files, camera matrices) through the header guard.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = mmgrasp_data::npy::parse_f64_array(data);
});
