//! EfficientNet-Lite0 on photographs with known ImageNet classes (the test images' README says where
//! they come from). Needs the weights: `bash scripts/setup.sh` (the test command runs it).

use std::path::Path;

use candle_core::{Device, D};
use mmgrasp_semantic::assets::ModelHome;
use mmgrasp_semantic::image_encoder::ImageEncoder;

fn top5(enc: &ImageEncoder, name: &str) -> Vec<(usize, f32)> {
    let img = mmgrasp_data::image::read_rgb(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/images")
            .join(name),
    )
    .unwrap();
    let x = enc.input_resized(&img, 224, 224).unwrap();
    let p: Vec<f32> = candle_nn::ops::softmax(&enc.classify(&x).unwrap(), D::Minus1)
        .unwrap()
        .squeeze(0)
        .unwrap()
        .to_vec1()
        .unwrap();
    let mut idx: Vec<usize> = (0..p.len()).collect();
    idx.sort_by(|a, b| p[*b].total_cmp(&p[*a]));
    idx[..5].iter().map(|&i| (i, p[i])).collect()
}

#[test]
fn classifies_a_coffee_cup_and_a_cat() {
    let enc = ImageEncoder::load(&ModelHome::from_env().image_model(), &Device::Cpu)
        .unwrap_or_else(|e| panic!("{e}"));
    let coffee = top5(&enc, "coffee.png");
    let cat = top5(&enc, "chelsea.png");
    eprintln!("coffee {coffee:?}\ncat {cat:?}");
    // ImageNet: 967 espresso, 968 cup; 281 tabby, 282 tiger cat, 285 Egyptian cat.
    assert!([967, 968].contains(&coffee[0].0), "coffee: {coffee:?}");
    assert!([281, 282, 285].contains(&cat[0].0), "cat: {cat:?}");
}
