//! Vendors three.js for the viewer of `mmgrasp serve`: `scripts/setup.sh` installs it from npm
//! into `web/node_modules`; the file is copied into the build so the binary serves it itself (no
//! CDN, no files beside the binary). Without it the viewer answers 503 with what to run.

use std::path::Path;

fn main() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../web/node_modules/three/build/three.module.min.js");
    println!("cargo:rerun-if-changed={}", src.display());
    let out = Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"))
        .join("three.module.min.js");
    let bytes = std::fs::read(&src).unwrap_or_default();
    std::fs::write(&out, bytes).expect("write into OUT_DIR");
}
