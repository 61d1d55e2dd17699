//! The commands of the `mmgrasp` binary, one module each: its `#[derive(Args)]` struct and its
//! `run`. `mmgrasp predict` lives in the library (`mmgrasp::predict`), which the server shares.

use clap::ValueEnum;
use mmgrasp::data::Camera;

pub mod bench;
pub mod data;
pub mod demo;
pub mod detect;
pub mod eval;
pub mod serve;
pub mod sim;
pub mod train;

/// `--camera`.
#[derive(Clone, Copy, ValueEnum)]
pub enum CameraArg {
    Realsense,
    Kinect,
}

impl From<CameraArg> for Camera {
    fn from(c: CameraArg) -> Self {
        match c {
            CameraArg::Realsense => Camera::Realsense,
            CameraArg::Kinect => Camera::Kinect,
        }
    }
}
