//! Load test of `mmgrasp serve` on loopback (bounded: ~60 requests): the sample RGB-D frame posted
//! by 1, 2 and 4 concurrent clients, throughput and latency percentiles, `/health` latency while
//! they run, and, side by side, one `mmgrasp predict` process per frame (model load included),
//! which is what a server saves. `cargo bench -p mmgrasp --bench serve_load`.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

#[path = "../tests/support/loopback.rs"]
#[allow(dead_code)]
mod loopback;

use loopback::{post_grasps, request};
use mmgrasp::serve::{spawn, ServerConfig};
use mmgrasp::service::Predictor;

const DEPTH: &[u8] = include_bytes!("../../../docs/sample/depth.png");
const RGB: &[u8] = include_bytes!("../../../docs/sample/rgb.png");
const CAMERA: &str = include_str!("../../../docs/sample/camera.toml");
/// Requests each client sends.
const PER_CLIENT: usize = 6;

/// The instruction of the instructed rows.
const INSTRUCTION: &str = "I need a container";

fn post(addr: SocketAddr) -> Duration {
    post_with(addr, None)
}

fn post_with(addr: SocketAddr, instruction: Option<&str>) -> Duration {
    let start = Instant::now();
    let mut parts: Vec<(&str, &[u8])> = vec![
        ("depth", DEPTH),
        ("rgb", RGB),
        ("camera", CAMERA.as_bytes()),
        ("options", br#"{"top_k": 50}"#),
    ];
    if let Some(text) = instruction {
        parts.push(("instruction", text.as_bytes()));
    }
    let (status, body) = post_grasps(addr, &parts).unwrap();
    assert_eq!(status, 200, "{body}");
    start.elapsed()
}

fn percentile(v: &mut [Duration], q: f64) -> f64 {
    v.sort();
    let i = ((v.len() as f64 - 1.0) * q).round() as usize;
    v[i].as_secs_f64() * 1e3
}

fn main() {
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    let config = ServerConfig {
        addr: "127.0.0.1:0".parse().unwrap(),
        max_concurrent: cores,
        ..ServerConfig::default()
    };
    let server = spawn(Predictor::load(None, None).unwrap(), config).unwrap();
    let addr = server.addr;
    post(addr); // warm up
    println!("mmgrasp serve on loopback, sample frame 640x480 RGB-D (156 k points), {cores} cores, max_concurrent {cores}");
    println!("| clients | requests | throughput (req/s) | p50 (ms) | p95 (ms) | /health p50 / max under load (ms) |");
    println!("|---|---|---|---|---|---|");
    for clients in [1usize, 2, 4] {
        let start = Instant::now();
        let workers: Vec<_> = (0..clients)
            .map(|_| {
                std::thread::spawn(move || (0..PER_CLIENT).map(|_| post(addr)).collect::<Vec<_>>())
            })
            .collect();
        let mut health = Vec::new();
        while !workers.iter().all(|w| w.is_finished()) {
            let t = Instant::now();
            let (status, _) = request(addr, "GET", "/health", "text/plain", b"").unwrap();
            assert_eq!(status, 200);
            health.push(t.elapsed());
            std::thread::sleep(Duration::from_millis(50));
        }
        let mut lat: Vec<Duration> = workers
            .into_iter()
            .flat_map(|w| w.join().unwrap())
            .collect();
        let wall = start.elapsed().as_secs_f64();
        let n = lat.len();
        let hmax = health
            .iter()
            .max()
            .copied()
            .unwrap_or_default()
            .as_secs_f64()
            * 1e3;
        println!(
            "| {clients} | {n} | {:.2} | {:.0} | {:.0} | {:.1} / {:.1} |",
            n as f64 / wall,
            percentile(&mut lat, 0.5),
            percentile(&mut lat, 0.95),
            percentile(&mut health, 0.5),
            hmax
        );
    }
    let instructed = mmgrasp::semantic::assets::ModelHome::from_env()
        .text_model()
        .exists();
    if instructed {
        let first = post_with(addr, Some(INSTRUCTION));
        let mut next: Vec<Duration> = (0..3).map(|_| post_with(addr, Some(INSTRUCTION))).collect();
        println!(
            "with the instruction {INSTRUCTION:?}: first request (loads the encoders) {:.0} ms, then p50 {:.0} ms",
            first.as_secs_f64() * 1e3,
            percentile(&mut next, 0.5)
        );
    }
    // Side by side: a process per frame.
    let exe = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/release/mmgrasp");
    if !exe.exists() {
        println!("(build target/release/mmgrasp to compare with a process per frame)");
        return;
    }
    println!(
        "one `mmgrasp predict` process per frame (model load, PNG written): p50 {:.0} ms",
        time_process(&exe, &[])
    );
    if instructed {
        println!(
            "one `mmgrasp predict --text` process per frame: p50 {:.0} ms",
            time_process(&exe, &["--text", INSTRUCTION])
        );
    }
}

/// Median wall time of three `mmgrasp predict` processes on the sample frame, ms.
fn time_process(exe: &std::path::Path, extra: &[&str]) -> f64 {
    let dir = tempfile::tempdir().unwrap();
    let sample = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/sample");
    let mut times: Vec<Duration> = (0..3)
        .map(|_| {
            let t = Instant::now();
            let o = std::process::Command::new(exe)
                .args(["predict", "--depth"])
                .arg(sample.join("depth.png"))
                .arg("--rgb")
                .arg(sample.join("rgb.png"))
                .arg("--camera")
                .arg(sample.join("camera.toml"))
                .args(extra)
                .arg("--out")
                .arg(dir.path().join("g.npy"))
                .arg("--picture")
                .arg(dir.path().join("g.png"))
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            t.elapsed()
        })
        .collect();
    percentile(&mut times, 0.5)
}
