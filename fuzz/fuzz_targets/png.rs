//! Depth, RGB and mask PNGs, and a depth frame's back-projection.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = mmgrasp_data::image::parse_rgb(data);
    let _ = mmgrasp_data::image::parse_label(data);
    if let Ok(images) = mmgrasp_sensor::rgbd::decode_images(data, None, None) {
        let camera = mmgrasp_sensor::camera::Camera {
            size: (images.depth.width, images.depth.height),
            ..mmgrasp_sensor::camera::graspnet_realsense()
        };
        let _ = images.cloud(&camera);
    }
});
