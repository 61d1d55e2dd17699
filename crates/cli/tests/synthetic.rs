//! The synthetic benchmark end to end at a tiny size: generate, run the baseline and the oracle,
//! evaluate both with the official protocol. The oracle must clear the baseline.

use mmgrasp::data::Camera;
use mmgrasp::detect::{run_detector, Detector};
use mmgrasp::eval::{evaluate_dataset, EvalOptions, EvalRequest};
use mmgrasp::synth::generate::{generate, GenerateConfig};

#[test]
fn oracle_clears_the_antipodal_baseline() {
    let tmp = tempfile::tempdir().unwrap();
    let root = tmp.path().join("bench");
    let cfg = GenerateConfig::tiny(root.clone(), vec![100], 2, 8, 1);
    generate(&cfg).unwrap();
    let mut ap = Vec::new();
    for (name, det) in [
        ("antipodal", Detector::Antipodal { net_filters: None }),
        ("oracle", Detector::Oracle),
        (
            "antipodal-filtered",
            Detector::Antipodal {
                net_filters: Some(mmgrasp::net::collision::WIDTH_MARGIN_M),
            },
        ),
    ] {
        let dump = tmp.path().join(name);
        assert_eq!(
            run_detector(&root, &dump, Camera::Realsense, &[100], det, 0).unwrap(),
            2
        );
        let req = EvalRequest {
            root: root.clone(),
            dump,
            camera: Camera::Realsense,
            scenes: vec![100],
            options: EvalOptions::default(),
            cache_dir: None,
            progress: false,
            grasp_log: None,
        };
        ap.push(evaluate_dataset(&req).unwrap().splits["seen"].ap);
    }
    let (baseline, oracle) = (ap[0], ap[1]);
    // The network's filters only drop grasps (and open jaws wider): never more than unfiltered.
    for f in 0..2 {
        let n = |name: &str| {
            let p =
                mmgrasp::data::layout::dump_path(&tmp.path().join(name), 100, Camera::Realsense, f);
            mmgrasp::geometry::GraspGroup::read_npy(&p).unwrap().len()
        };
        assert!(n("antipodal-filtered") <= n("antipodal"));
    }
    assert!(
        oracle > ap[2] + 10.0,
        "oracle {oracle} vs filtered baseline {}",
        ap[2]
    );
    assert!(oracle > 40.0, "oracle AP {oracle}");
    assert!(
        oracle > baseline + 10.0,
        "oracle {oracle} vs baseline {baseline}"
    );
}
