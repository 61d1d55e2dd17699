//! The order of an instructed answer's grasps (shared by the CLI and HTTP tests).

/// Asserts that `grasps` (the JSON answer's) come box first: each object's grasps together, each
/// object's by the policy's probability (the grounded object's first is checked by the callers).
pub fn assert_box_first(grasps: &[serde_json::Value]) {
    let on: Vec<(serde_json::Value, f64)> = grasps
        .iter()
        .map(|g| (g["object"].clone(), g["probability"].as_f64().unwrap()))
        .collect();
    let mut seen = Vec::new();
    for (i, (object, p)) in on.iter().enumerate() {
        if i > 0 && on[i - 1].0 == *object {
            assert!(on[i - 1].1 >= *p, "by probability within an object: {on:?}");
        } else {
            assert!(
                !seen.contains(object),
                "an object's grasps together: {on:?}"
            );
            seen.push(object.clone());
        }
    }
}
