//! The reference sorts give the tie orders of the real numpy 1.23.5 `argsort` and of libstdc++'s
//! `std::sort` as `grasp_nms` calls it, on vectors with many ties (fixtures/sort_orders.json,
//! written by scripts/reference/sort_orders.py from the real sorts).

use mmgrasp_geometry::reference_sort::{grasp_nms_order, numpy_argsort};

#[derive(serde::Deserialize)]
struct Case {
    keys: Vec<f64>,
    numpy_argsort: Vec<usize>,
    numpy_argsort_of_negated: Vec<usize>,
    grasp_nms_order: Vec<usize>,
}

#[derive(serde::Deserialize)]
struct Golden {
    cases: Vec<Case>,
}

#[test]
fn tie_orders_match_numpy_and_libstdcxx() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/sort_orders.json"),
    )
    .unwrap();
    let golden: Golden = serde_json::from_str(&text).unwrap();
    assert!(golden.cases.len() > 300);
    for (i, c) in golden.cases.iter().enumerate() {
        assert_eq!(
            numpy_argsort(&c.keys),
            c.numpy_argsort,
            "case {i}: numpy argsort"
        );
        let negated: Vec<f64> = c.keys.iter().map(|k| -k).collect();
        assert_eq!(
            numpy_argsort(&negated),
            c.numpy_argsort_of_negated,
            "case {i}: numpy argsort of -keys"
        );
        assert_eq!(
            grasp_nms_order(&c.keys),
            c.grasp_nms_order,
            "case {i}: std::sort"
        );
    }
}
