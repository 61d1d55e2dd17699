//! Loss curves of a training run as a PNG (plotters with the embedded DejaVu font: no system fonts).

use std::path::Path;

use anyhow::{Context, Result};
use mmgrasp_data::image::{write_rgb, RgbImage};
use mmgrasp_net::loss::LossTerms;
use mmgrasp_net::train::{read_step_log, StepLog};
use plotters::prelude::*;

/// Picture size, pixels.
const SIZE: (u32, u32) = (960, 540);
/// Steps averaged into one point of a curve.
const SMOOTHING_STEPS: usize = 25;
/// Font family name the embedded font is registered under.
const FONT: &str = "sans-serif";

/// Reads one term from a step's loss terms.
type Term = fn(&LossTerms) -> f32;

/// The curves drawn: name and how to read it from a step's terms.
const CURVES: [(&str, Term); 7] = [
    ("total", |t| t.total),
    ("rotation CE", |t| t.rotation),
    ("score", |t| t.score),
    ("view", |t| t.view),
    ("depth", |t| t.depth),
    ("objectness", |t| t.objectness),
    ("manifold (eq. 17)", |t| t.manifold),
];

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TTF shipped by the `dejavu` crate.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

/// Moving means of every curve over the run's steps (deduplicated by (epoch, step), the last entry
/// winning): per curve, `(global step, mean)` points.
pub fn smoothed(steps: &[StepLog]) -> Vec<Vec<(f64, f64)>> {
    let mut by_key = std::collections::BTreeMap::new();
    for s in steps {
        by_key.insert((s.epoch, s.step), s.loss);
    }
    let terms: Vec<LossTerms> = by_key.into_values().collect();
    CURVES
        .iter()
        .map(|(_, get)| {
            terms
                .chunks(SMOOTHING_STEPS)
                .enumerate()
                .map(|(i, c)| {
                    let mean = c.iter().map(|t| f64::from(get(t))).sum::<f64>() / c.len() as f64;
                    (((i * SMOOTHING_STEPS) + c.len()) as f64, mean)
                })
                .filter(|(_, m)| m.is_finite())
                .collect()
        })
        .collect()
}

/// Draws `run/loss_curves.png` from `run/steps.jsonl`; returns its path, or `None` when the run has
/// no steps yet.
pub fn draw_loss_curves(run: &Path) -> Result<Option<std::path::PathBuf>> {
    let steps = read_step_log(run)?;
    if steps.is_empty() {
        return Ok(None);
    }
    register_font();
    let curves = smoothed(&steps);
    let x_max = curves.iter().flatten().map(|p| p.0).fold(1.0, f64::max);
    let y_max = curves.iter().flatten().map(|p| p.1).fold(0.1, f64::max) * 1.05;
    let mut buf = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area();
        root.fill(&WHITE).context("plot background")?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("Stage-1 loss, {SMOOTHING_STEPS}-step means"),
                (FONT, 22),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d(0.0..x_max, 0.0..y_max)
            .context("plot axes")?;
        chart
            .configure_mesh()
            .x_desc("training step (frames)")
            .y_desc("loss")
            .label_style((FONT, 14))
            .draw()
            .context("plot grid")?;
        for (i, ((name, _), pts)) in CURVES.iter().zip(&curves).enumerate() {
            let colour = Palette99::pick(i).to_rgba();
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))
                .context("plot line")?
                .label(*name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .context("plot legend")?;
        root.present().context("plot")?;
    }
    let path = run.join("loss_curves.png");
    write_rgb(
        &path,
        &RgbImage {
            width: SIZE.0,
            height: SIZE.1,
            data: buf,
        },
    )?;
    Ok(Some(path))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(epoch: usize, step: usize, total: f32) -> StepLog {
        StepLog {
            epoch,
            step,
            loss: LossTerms {
                total,
                ..LossTerms::default()
            },
        }
    }

    #[test]
    fn curves_average_steps_and_keep_the_last_of_a_repeated_step() {
        let mut steps: Vec<StepLog> = (0..30).map(|i| step(0, i, i as f32)).collect();
        steps.push(step(0, 29, 1000.0)); // a resumed epoch logged again
        let c = smoothed(&steps);
        assert_eq!(c[0].len(), 2);
        assert!((c[0][0].1 - 12.0).abs() < 1e-9, "{:?}", c[0]);
        assert!((c[0][1].1 - (25.0 + 26.0 + 27.0 + 28.0 + 1000.0) / 5.0).abs() < 1e-9);
        assert_eq!(c[0][1].0, 30.0);
    }

    #[test]
    fn draws_a_png_with_ink_from_a_step_log() {
        let dir = tempfile::tempdir().unwrap();
        let lines: String = (0..60)
            .map(|i| {
                serde_json::to_string(&step(i / 30, i % 30, 5.0 - i as f32 * 0.05)).unwrap() + "\n"
            })
            .collect();
        std::fs::write(dir.path().join("steps.jsonl"), lines).unwrap();
        let png = draw_loss_curves(dir.path()).unwrap().unwrap();
        let img = mmgrasp_data::image::read_rgb(&png).unwrap();
        assert_eq!((img.width, img.height), SIZE);
        let dark = img
            .data
            .chunks(3)
            .filter(|p| p.iter().all(|&v| v < 100))
            .count();
        assert!(dark > 1000, "{dark} dark pixels: axes and text drawn");
        assert!(draw_loss_curves(tempfile::tempdir().unwrap().path())
            .unwrap()
            .is_none());
    }
}
