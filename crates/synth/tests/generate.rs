//! The generator end to end: a tiny benchmark in the GraspNet layout, read back by the data layer,
//! byte-identical for the same seed, and resumable.

use std::collections::BTreeMap;
use std::path::Path;

use mmgrasp_data::{Camera, GraspNetRoot};
use mmgrasp_synth::generate::{generate, GenerateConfig};

fn tiny(out: &Path) -> GenerateConfig {
    GenerateConfig::tiny(out.into(), vec![100], 2, 3, 5)
}

fn tree(root: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(dir: &Path, base: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, base, out);
            } else {
                out.insert(
                    p.strip_prefix(base).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    let mut m = BTreeMap::new();
    walk(root, root, &mut m);
    m
}

#[test]
fn tiny_benchmark_is_readable_deterministic_and_resumable() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let report = generate(&tiny(&a)).unwrap();
    assert_eq!(report.scenes_written, 1);
    assert!(report.objects_labelled >= 5);

    let ds = GraspNetRoot::new(&a);
    assert_eq!(ds.frame_count(100, Camera::Realsense).unwrap(), 2);
    let ann = ds.annotation(100, Camera::Realsense, 1).unwrap();
    assert!(ann.len() >= 5, "{} objects on the table", ann.len());
    for o in &ann {
        assert!(ds.model_dir(o.object_id).join("textured.sdf").exists());
        assert!(ds.grasp_label_path(o.object_id).exists());
    }
    assert!(ds.collision_label_path(100).exists());
    let depth =
        mmgrasp_data::image::read_depth(&ds.frame_file(100, Camera::Realsense, "depth", 0, "png"))
            .unwrap();
    assert!(depth.data.iter().filter(|&&d| d > 0).count() > depth.data.len() / 2);
    let sidecar: serde_json::Value =
        serde_json::from_slice(&std::fs::read(ds.scene_dir(100).join("objects.json")).unwrap())
            .unwrap();
    assert!(!sidecar["instructions"].as_array().unwrap().is_empty());

    generate(&tiny(&b)).unwrap();
    let (ta, tb) = (tree(&a), tree(&b));
    assert_eq!(ta.keys().collect::<Vec<_>>(), tb.keys().collect::<Vec<_>>());
    for (k, v) in &ta {
        assert!(
            tb[k] == *v,
            "{k} differs between two runs with the same seed"
        );
    }
    assert!(
        !ta.keys().any(|k| k.ends_with(".tmp")),
        "no temporary file left"
    );

    // A label cache: filled by one run, used by the next (same bytes), ignored where its key
    // does not fit.
    let cache = tmp.path().join("cache");
    let cached = |out: &Path| GenerateConfig {
        label_cache: Some(cache.clone()),
        ..tiny(out)
    };
    let (c, d) = (tmp.path().join("c"), tmp.path().join("d"));
    let r = generate(&cached(&c)).unwrap();
    assert_eq!(r.objects_from_cache, 0);
    let first_key = std::fs::read_dir(&cache)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "key"))
        .expect("keys written");
    std::fs::write(&first_key, "another object").unwrap();
    let r = generate(&cached(&d)).unwrap();
    assert_eq!(r.objects_from_cache, r.objects_labelled - 1);
    assert!(tree(&d) == ta, "labels from the cache are the same bytes");

    // Resume: a finished scene is skipped; an unfinished one (no marker, stale temp file) is redone.
    assert_eq!(generate(&tiny(&a)).unwrap().scenes_skipped, 1);
    std::fs::remove_file(ds.scene_dir(100).join(".complete")).unwrap();
    let depth0 = ds.frame_file(100, Camera::Realsense, "depth", 0, "png");
    std::fs::write(depth0.with_extension("png.tmp"), b"half-written").unwrap();
    std::fs::write(&depth0, b"corrupt").unwrap();
    let r = generate(&tiny(&a)).unwrap();
    assert_eq!((r.scenes_written, r.objects_labelled), (1, 0));
    assert_eq!(
        std::fs::read(&depth0).unwrap(),
        tb[&depth0.strip_prefix(&a).unwrap().display().to_string()]
    );
}
