//! `mmgrasp serve` over real HTTP on loopback: the routes, the answers, the 4xx reasons, the
//! limits, concurrency, and the viewer in headless Chromium.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

#[path = "support/loopback.rs"]
#[allow(dead_code)]
mod loopback;
#[path = "support/ranking.rs"]
mod ranking;

use loopback::BOUNDARY;
use mmgrasp::serve::{spawn, Running, ServerConfig};
use mmgrasp::service::Predictor;

const SAMPLE_DEPTH: &[u8] = include_bytes!("../../../docs/sample/depth.png");
const SAMPLE_RGB: &[u8] = include_bytes!("../../../docs/sample/rgb.png");
const SAMPLE_CAMERA: &str = include_str!("../../../docs/sample/camera.toml");

fn server() -> SocketAddr {
    static SERVER: OnceLock<Running> = OnceLock::new();
    SERVER
        .get_or_init(|| {
            let config = ServerConfig {
                addr: "127.0.0.1:0".parse().unwrap(),
                ..ServerConfig::default()
            };
            spawn(Predictor::load(None, None).unwrap(), config).unwrap()
        })
        .addr
}

fn request(
    addr: SocketAddr,
    method: &str,
    path: &str,
    content_type: &str,
    body: &[u8],
) -> (u16, serde_json::Value) {
    loopback::request(addr, method, path, content_type, body).unwrap()
}

fn get(addr: SocketAddr, path: &str) -> (u16, serde_json::Value) {
    request(addr, "GET", path, "text/plain", b"")
}

fn post_parts(addr: SocketAddr, parts: &[(&str, &[u8])]) -> (u16, serde_json::Value) {
    loopback::post_grasps(addr, parts).unwrap()
}

fn sample_parts(options: &str) -> Vec<(&str, &[u8])> {
    vec![
        ("depth", SAMPLE_DEPTH),
        ("rgb", SAMPLE_RGB),
        ("camera", SAMPLE_CAMERA.as_bytes()),
        ("options", options.as_bytes()),
    ]
}

/// The sample frame's cloud (camera frame) as an (N, 3) float32 `.npy`.
fn sample_cloud_npy(nan_at: Option<usize>) -> (Vec<u8>, Vec<[f64; 3]>) {
    let camera = mmgrasp::sensor::camera::parse_camera("camera", SAMPLE_CAMERA).unwrap();
    let images = mmgrasp::sensor::rgbd::decode_images(SAMPLE_DEPTH, None, None).unwrap();
    let mut pts: Vec<[f64; 3]> = images
        .cloud(&camera)
        .unwrap()
        .cloud
        .points
        .iter()
        .map(|p| [p.x, p.y, p.z])
        .collect();
    if let Some(i) = nan_at {
        pts[i][1] = f64::NAN;
    }
    let a = ndarray::Array2::from_shape_fn((pts.len(), 3), |(i, j)| pts[i][j]);
    let mut bytes = Vec::new();
    ndarray_npy::WriteNpyExt::write_npy(&a, &mut bytes).unwrap();
    (bytes, pts)
}

/// An all-ones 8-bit mask PNG.
fn mask_png(w: u32, h: u32) -> Vec<u8> {
    label_png(w, h, |_| 1)
}

/// An 8-bit label PNG with `label(pixel index)` at each pixel.
fn label_png(w: u32, h: u32, label: impl Fn(usize) -> u8) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.png");
    mmgrasp::data::image::write_label(
        &p,
        &mmgrasp::data::image::Image {
            width: w,
            height: h,
            data: (0..(w * h) as usize).map(label).collect(),
        },
    )
    .unwrap();
    std::fs::read(p).unwrap()
}

#[test]
fn a_segmentation_part_gives_per_object_grasps() {
    let addr = server();
    // Two "objects": the left and the right half of the image.
    let halves = label_png(640, 480, |i| if i % 640 < 320 { 1 } else { 2 });
    let mut parts = sample_parts(r#"{"per_object": 3}"#);
    parts.push(("segmentation", &halves));
    let (status, r) = post_parts(addr, &parts);
    assert_eq!(status, 200, "{r}");
    let camera = mmgrasp::sensor::camera::parse_camera("camera", SAMPLE_CAMERA).unwrap();
    let k = camera.intrinsics;
    let mut count = [0; 3];
    for g in r["grasps"].as_array().unwrap() {
        let s = g["segment"].as_u64().unwrap() as usize;
        count[s] += 1;
        let p: [f64; 3] = serde_json::from_value(g["position_m"].clone()).unwrap();
        let u = k.fx * p[0] / p[2] + k.cx;
        if (u - 320.0).abs() > 4.0 {
            assert_eq!(s, if u < 320.0 { 1 } else { 2 }, "grasp at u = {u}");
        }
    }
    assert!(
        count[1] > 0 && count[2] > 0 && count[1] <= 3 && count[2] <= 3,
        "{count:?}"
    );
    // Per object without a map, and a map of the wrong size, are named.
    let (status, r) = post_parts(addr, &sample_parts(r#"{"per_object": 3}"#));
    assert_eq!(status, 422, "{r}");
    assert!(
        r["message"].as_str().unwrap().contains("segmentation map"),
        "{r}"
    );
    let small = label_png(64, 48, |_| 1);
    let mut parts = sample_parts("{}");
    parts.push(("segmentation", &small));
    let (status, r) = post_parts(addr, &parts);
    assert_eq!(status, 422, "{r}");
    assert!(r["message"].as_str().unwrap().contains("registered"), "{r}");
}

#[test]
fn health_and_openapi_describe_the_routes() {
    let addr = server();
    let (status, h) = get(addr, "/health");
    assert_eq!(status, 200);
    assert_eq!(h["status"], "ok");
    assert!(
        ["loaded", "not loaded yet", "missing"].contains(&h["instructions"].as_str().unwrap()),
        "{h}"
    );
    let (status, spec) = get(addr, "/openapi.json");
    assert_eq!(status, 200);
    assert_eq!(spec["openapi"], "3.0.3");
    let paths = spec["paths"].as_object().unwrap();
    for route in ["/health", "/openapi.json", "/v1/grasps", "/v1/sample", "/"] {
        assert!(paths.contains_key(route), "{route} described");
    }
    // Every described GET route answers, every POST one refuses a GET with 405, nothing else is routed.
    for (route, methods) in paths {
        if methods.get("get").is_some() && route != "/v1/sample" {
            assert_eq!(get(addr, route).0, 200, "GET {route}");
        }
        if methods.get("post").is_some() {
            let (status, e) = get(addr, route);
            assert_eq!(status, 405, "GET {route}");
            assert_eq!(e["error"], "method_not_allowed", "GET {route}: {e}");
            assert!(e["message"].as_str().unwrap().contains("POST"), "{e}");
        }
    }
    let (status, e) = get(addr, "/v2/nothing");
    assert_eq!(status, 404);
    assert!(e["message"].as_str().unwrap().contains("/v2/nothing"));
}

#[test]
fn an_rgbd_frame_gives_rigid_base_frame_poses_and_a_picture() {
    let addr = server();
    let (status, r) = post_parts(
        addr,
        &sample_parts(
            r#"{"frame": "base", "include_picture": true, "gripper": {"tcp_offset_m": 0.1}}"#,
        ),
    );
    assert_eq!(status, 200, "{r}");
    assert_eq!(r["frame"], "base");
    let grasps = r["grasps"].as_array().unwrap();
    assert!(!grasps.is_empty(), "{r}");
    for g in grasps {
        let m: Vec<Vec<f64>> = serde_json::from_value(g["pose"].clone()).unwrap();
        let r3 = nalgebra::Matrix3::from_fn(|i, j| m[i][j]);
        assert!(
            (r3.transpose() * r3 - nalgebra::Matrix3::identity())
                .abs()
                .max()
                < 1e-9
        );
        assert!((r3.determinant() - 1.0).abs() < 1e-9);
        // The objects lie on the table (base z = 0): grasp points a few cm above it.
        assert!((-0.02..0.3).contains(&m[2][3]), "base z {}", m[2][3]);
        // The TCP 10 cm back along the approach.
        let tcp: Vec<Vec<f64>> = serde_json::from_value(g["tcp_pose"].clone()).unwrap();
        let d: f64 = (0..3)
            .map(|i| (tcp[i][3] - m[i][3]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!((d - 0.1).abs() < 1e-9);
        let [x, y, z, w]: [f64; 4] = serde_json::from_value(g["quaternion_xyzw"].clone()).unwrap();
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        assert!((q.to_rotation_matrix().into_inner() - r3).abs().max() < 1e-9);
    }
    use base64::Engine;
    let png = base64::engine::general_purpose::STANDARD
        .decode(r["picture_png_base64"].as_str().unwrap())
        .unwrap();
    assert_eq!(&png[1..4], b"PNG");
}

#[test]
fn a_cloud_as_npy_part_and_as_json_points_give_the_same_grasps() {
    let addr = server();
    let (npy, pts) = sample_cloud_npy(None);
    let (status, a) = post_parts(addr, &[("cloud", &npy), ("options", br#"{"top_k": 10}"#)]);
    assert_eq!(status, 200, "{a}");
    let body = serde_json::json!({"points": pts, "options": {"top_k": 10}});
    let (status, b) = request(
        addr,
        "POST",
        "/v1/grasps",
        "application/json",
        &serde_json::to_vec(&body).unwrap(),
    );
    assert_eq!(status, 200, "{b}");
    assert_eq!(a["grasps"], b["grasps"]);
    assert_eq!(a["grasps"].as_array().unwrap().len(), 10);
}

#[test]
fn bad_requests_get_a_4xx_that_names_the_problem() {
    let addr = server();
    let cases: Vec<(u16, (u16, serde_json::Value), &str)> = vec![
        (
            415,
            request(addr, "POST", "/v1/grasps", "text/plain", b"hello"),
            "multipart/form-data",
        ),
        (
            400,
            post_parts(addr, &[("clowd", b"x")]),
            "unknown part \"clowd\"",
        ),
        (
            422,
            post_parts(addr, &[("depth", SAMPLE_DEPTH)]),
            "camera part",
        ),
        (
            400,
            post_parts(
                addr,
                &[("cloud", b"ply\nformat ascii 1.0\nelement vertex 9\n")],
            ),
            "cloud",
        ),
        (
            400,
            post_parts(
                addr,
                &[
                    ("depth", SAMPLE_DEPTH),
                    ("camera", b"width = 640\nfxx = 1\n"),
                ],
            ),
            "unknown field `fxx`",
        ),
        (
            422,
            post_parts(
                addr,
                &[
                    ("depth", SAMPLE_DEPTH),
                    (
                        "camera",
                        SAMPLE_CAMERA
                            .replace("depth_scale = 0.001", "depth_scale = 1.0")
                            .as_bytes(),
                    ),
                ],
            ),
            "wrong depth unit",
        ),
        (
            400,
            post_parts(
                addr,
                &[("depth", SAMPLE_RGB), ("camera", SAMPLE_CAMERA.as_bytes())],
            ),
            "16-bit",
        ),
        (
            400,
            post_parts(
                addr,
                &[
                    ("depth", SAMPLE_DEPTH),
                    ("rgb", &SAMPLE_RGB[..SAMPLE_RGB.len() / 2]),
                    ("camera", SAMPLE_CAMERA.as_bytes()),
                ],
            ),
            "rgb",
        ),
        (
            422,
            post_parts(
                addr,
                &[
                    ("depth", SAMPLE_DEPTH),
                    ("mask", &mask_png(64, 48)),
                    ("camera", SAMPLE_CAMERA.as_bytes()),
                ],
            ),
            "registered",
        ),
        (
            400,
            post_parts(
                addr,
                &[
                    ("depth", SAMPLE_DEPTH),
                    ("camera", SAMPLE_CAMERA.as_bytes()),
                    ("options", br#"{"top": 3}"#),
                ],
            ),
            "unknown field `top`",
        ),
        (
            422,
            post_parts(
                addr,
                &[
                    ("depth", SAMPLE_DEPTH),
                    ("camera", SAMPLE_CAMERA.as_bytes()),
                    (
                        "options",
                        br#"{"workspace": {"min": [0, 0, 5], "max": [1, 1, 6]}}"#,
                    ),
                ],
            ),
            "no point",
        ),
        (
            422,
            post_parts(
                addr,
                &[
                    ("cloud", &sample_cloud_npy(None).0),
                    ("instruction", b"pick up the mug"),
                ],
            ),
            "RGB",
        ),
        (
            413,
            post_parts(
                addr,
                &[
                    ("cloud", &sample_cloud_npy(None).0),
                    ("instruction", "mug ".repeat(200).as_bytes()),
                ],
            ),
            "limit",
        ),
        (
            422,
            post_parts(
                addr,
                &[
                    ("cloud", &sample_cloud_npy(None).0),
                    ("instruction", b"pick\x07up"),
                ],
            ),
            "control character",
        ),
        (
            422,
            post_parts(
                addr,
                &[
                    ("cloud", &sample_cloud_npy(None).0),
                    ("options", br#"{"frame": "base"}"#),
                ],
            ),
            "base_from_camera",
        ),
        (
            422,
            request(
                addr,
                "POST",
                "/v1/grasps",
                "application/json",
                br#"{"points": []}"#,
            ),
            "no points",
        ),
        (
            400,
            request(
                addr,
                "POST",
                "/v1/grasps",
                "application/json",
                br#"{"points": [[0, 0]]}"#,
            ),
            "body",
        ),
    ];
    for (want, (status, body), needle) in cases {
        assert_eq!(status, want, "{body}");
        let message = body["message"].as_str().unwrap_or_default();
        assert!(
            message.contains(needle),
            "{want}: {message:?} lacks {needle:?}"
        );
    }
    // NaN points: refused with their count, or dropped on request.
    let (npy, _) = sample_cloud_npy(Some(5));
    let (status, e) = post_parts(addr, &[("cloud", &npy)]);
    assert_eq!(status, 422);
    assert!(
        e["message"]
            .as_str()
            .unwrap()
            .contains("the first is point 5"),
        "{e}"
    );
    let (status, ok) = post_parts(
        addr,
        &[
            ("cloud", &npy),
            ("options", br#"{"drop_non_finite": true, "top_k": 3}"#),
        ],
    );
    assert_eq!(status, 200, "{ok}");
    assert_eq!(ok["input"]["dropped_non_finite"], 1);
}

#[test]
fn limits_hold_a_lying_content_length_and_an_oversized_body() {
    let config = ServerConfig {
        addr: "127.0.0.1:0".parse().unwrap(),
        max_body_bytes: 1 << 20,
        ..ServerConfig::default()
    };
    let small = spawn(Predictor::load(None, None).unwrap(), config).unwrap();
    let (status, e) = post_parts(small.addr, &[("cloud", &vec![b'x'; 2 << 20])]);
    assert_eq!(status, 413, "{e}");
    // A body that stops short of its Content-Length: an error, not a hang.
    let head = format!(
        "POST /v1/grasps HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary={BOUNDARY}\r\nContent-Length: 5000\r\nConnection: close\r\n\r\n"
    );
    let mut s = TcpStream::connect(small.addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    s.write_all(head.as_bytes()).unwrap();
    s.write_all(
        format!("--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"cloud\"\r\n\r\nply")
            .as_bytes(),
    )
    .unwrap();
    s.shutdown(std::net::Shutdown::Write).unwrap();
    let mut out = Vec::new();
    let start = Instant::now();
    let _ = s.read_to_end(&mut out);
    assert!(start.elapsed() < Duration::from_secs(30));
    let text = String::from_utf8_lossy(&out);
    assert!(out.is_empty() || text.starts_with("HTTP/1.1 4"), "{text}");
    // The server still serves.
    assert_eq!(get(small.addr, "/health").0, 200);
}

#[test]
fn health_answers_while_requests_run_and_concurrent_requests_all_succeed() {
    let addr = server();
    let posts: Vec<_> = (0..3)
        .map(|seed| {
            std::thread::spawn(move || {
                let options = format!(r#"{{"seed": {seed}, "top_k": 5}}"#);
                post_parts(addr, &sample_parts(&options))
            })
        })
        .collect();
    std::thread::sleep(Duration::from_millis(300));
    let start = Instant::now();
    let (status, h) = get(addr, "/health");
    let health_latency = start.elapsed();
    assert_eq!(status, 200);
    assert!(
        health_latency < Duration::from_secs(2),
        "health took {health_latency:?} behind inference"
    );
    for p in posts {
        let (status, r) = p.join().unwrap();
        assert_eq!(status, 200, "{r}");
        assert_eq!(r["grasps"].as_array().unwrap().len(), 5);
    }
    let _ = h;
}

#[test]
fn an_instruction_on_the_sample_frame_is_grounded() {
    let home = mmgrasp::semantic::assets::ModelHome::from_env();
    if !home.text_model().exists() {
        // scripts/test.sh runs scripts/setup.sh first; only a bare `cargo test` gets here.
        eprintln!("skipped: the encoders are not installed (bash scripts/setup.sh)");
        return;
    }
    let addr = server();
    let mut parts = sample_parts(r#"{"top_k": 15}"#);
    parts.push(("instruction", b"I need a tool"));
    let (status, r) = post_parts(addr, &parts);
    assert_eq!(status, 200, "{r}");
    assert_eq!(r["instruction"]["text"], "I need a tool");
    assert_eq!(r["instruction"]["ungraspable"], false);
    let p: Vec<f64> = r["grasps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g["probability"].as_f64().unwrap())
        .collect();
    assert!(!p.is_empty());
    ranking::assert_box_first(r["grasps"].as_array().unwrap());
    assert_eq!(r["instruction"]["object_index"], r["grasps"][0]["object"]);
    assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-6, "{p:?}");
    // The sample's one container is the blue plate, flat on the table under the pink can: found,
    // with no grasp on it, and none on another object returned.
    let mut parts = sample_parts("{}");
    parts.push(("instruction", b"I need a container"));
    let (status, r) = post_parts(addr, &parts);
    assert_eq!(status, 200, "{r}");
    assert_eq!(r["instruction"]["ungraspable"], true, "{r}");
    assert!(r["grasps"].as_array().unwrap().is_empty());
    let i = r["instruction"]["object_index"].as_u64().unwrap() as usize;
    assert_eq!(r["instruction"]["objects"][i]["candidates"], 0);
    // Odd but valid instructions are served, their unknown words reported.
    for odd in [
        "🍎 pick up the apple",
        "أمسك الكوب",
        "MUG!!!",
        "the the the",
    ] {
        let mut parts = sample_parts("{}");
        parts.push(("instruction", odd.as_bytes()));
        let (status, r) = post_parts(addr, &parts);
        assert_eq!(status, 200, "{odd}: {r}");
        assert_eq!(r["instruction"]["text"], odd);
    }
}

/// The viewer in headless Chromium (Debian's `chromium`): the page loads three.js from the server,
/// asks for the sample frame and draws the cloud and the grasps. CI sets MMGRASP_REQUIRE_CHROMIUM=1
/// (`.ci/run` installs chromium); elsewhere the test is skipped when there is no browser.
#[test]
fn the_viewer_draws_the_sample_in_headless_chromium() {
    let chromium = std::path::Path::new("/usr/bin/chromium");
    if !chromium.exists() {
        assert!(
            std::env::var("MMGRASP_REQUIRE_CHROMIUM").is_err(),
            "MMGRASP_REQUIRE_CHROMIUM is set but /usr/bin/chromium is missing"
        );
        eprintln!("skipped: no /usr/bin/chromium (apt-get install chromium)");
        return;
    }
    let addr = server();
    assert_eq!(
        get(addr, "/health").1["viewer"],
        true,
        "three.js vendored (bash scripts/setup.sh before building)"
    );
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("viewer.png");
    let o = std::process::Command::new(chromium)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1280,800",
            "--virtual-time-budget=120000",
        ])
        .arg(format!(
            "--user-data-dir={}",
            dir.path().join("profile").display()
        ))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("http://{addr}/"))
        .output()
        .unwrap();
    assert!(
        shot.exists(),
        "no screenshot: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let img = mmgrasp::data::image::read_rgb(&shot).unwrap();
    if let Ok(keep) = std::env::var("MMGRASP_VIEWER_SCREENSHOT") {
        std::fs::copy(&shot, keep).unwrap();
    }
    // The 3-D canvas (left, below the header): cloud points drawn, and the best grasp in yellow.
    let (mut drawn, mut yellow) = (0usize, 0usize);
    for y in 200..640 {
        for x in 20..740 {
            let i = 3 * (y * img.width as usize + x);
            let p = &img.data[i..i + 3];
            if p.iter().map(|&c| u32::from(c)).sum::<u32>() > 120 {
                drawn += 1;
            }
            if p[0] > 200 && p[1] > 180 && p[2] < 80 {
                yellow += 1;
            }
        }
    }
    assert!(drawn > 50_000, "the cloud is drawn: {drawn} lit pixels");
    assert!(
        yellow > 20,
        "the best grasp is drawn: {yellow} yellow pixels"
    );
}

/// The hostile clouds and images of tests/corpus, posted: each answered 4xx, the server serving on.
#[test]
fn the_hostile_corpus_is_answered_4xx() {
    let addr = server();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/corpus");
    for (kind, part) in [("cloud", "cloud"), ("png", "depth")] {
        for f in std::fs::read_dir(dir.join(kind)).unwrap() {
            let path = f.unwrap().path();
            let bytes = std::fs::read(&path).unwrap();
            let (status, body) = if part == "cloud" {
                post_parts(addr, &[("cloud", &bytes)])
            } else {
                post_parts(
                    addr,
                    &[("depth", &bytes), ("camera", SAMPLE_CAMERA.as_bytes())],
                )
            };
            assert!(
                (400..500).contains(&status),
                "{}: {status} {body}",
                path.display()
            );
            assert!(
                body["message"].as_str().is_some_and(|m| !m.is_empty()),
                "{}: {body}",
                path.display()
            );
        }
    }
    assert_eq!(get(addr, "/health").0, 200);
}

/// A server whose semantic pipeline cannot load answers instructions 503 with what to do, every
/// time (a failed load is retried, not remembered), and still serves plain requests.
#[test]
fn instructions_without_the_pipeline_are_503_and_plain_requests_still_work() {
    let config = ServerConfig {
        addr: "127.0.0.1:0".parse().unwrap(),
        ..ServerConfig::default()
    };
    let predictor = Predictor::load(None, Some("/nonexistent/stage2".into())).unwrap();
    let s = spawn(predictor, config).unwrap();
    let mut parts = sample_parts(r#"{"top_k": 3}"#);
    parts.push(("instruction", b"pick up the mug"));
    for _ in 0..2 {
        let (status, e) = post_parts(s.addr, &parts);
        assert_eq!(status, 503, "{e}");
        assert!(
            e["message"]
                .as_str()
                .unwrap()
                .contains("/nonexistent/stage2"),
            "{e}"
        );
    }
    let (status, r) = post_parts(s.addr, &sample_parts(r#"{"top_k": 3}"#));
    assert_eq!(status, 200, "{r}");
}
