//! Bounds on what an input may ask for, checked before anything that size is allocated.

/// Most points a cloud may have. A 1280x720 RGB-D frame has 0.9 M; 5 M leaves room for fused or
/// organised lidar clouds, and keeps a request under ~1 GB of working memory (the readers' f64
/// points, colours and the sampler's indices).
pub const MAX_CLOUD_POINTS: usize = 5_000_000;
/// Largest cloud file read, bytes (5 M points of PCD `x y z rgb` float32 are 80 MB; ASCII is
/// larger).
pub const MAX_CLOUD_BYTES: u64 = 400 << 20;
/// Largest image accepted, pixels (the PNG decoder's bound, 4096 x 4096).
pub const MAX_IMAGE_PIXELS: u64 = mmgrasp_data::image::MAX_PIXELS;
/// Largest image file read, bytes.
pub const MAX_IMAGE_BYTES: u64 = 64 << 20;
/// Largest camera / gripper / workspace file read, bytes.
pub const MAX_CONFIG_BYTES: u64 = 1 << 20;
