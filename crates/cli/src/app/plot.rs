//! Learning curves of a training run as a PNG (plotters with the embedded DejaVu font: no system
//! fonts): validation AP, AP0.8, AP0.4 on top and every loss term below, both against the run's wall
//! time, so runs of different speed compare at equal cost.

use std::path::Path;

use anyhow::{Context, Result};
use mmgrasp_data::image::{write_rgb, RgbImage};
use mmgrasp_net::loss::LossTerms;
use mmgrasp_net::train::{read_step_log, read_validation_log, StepLog, ValidationLog};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Picture size, pixels.
const SIZE: (u32, u32) = (960, 900);
/// Steps averaged into one point of a curve.
const SMOOTHING_STEPS: usize = 25;
/// Font family name the embedded font is registered under.
const FONT: &str = "sans-serif";
/// Seconds per unit of the time axis.
const HOUR_S: f64 = 3600.0;
/// Smallest loss drawn on the logarithmic axis.
const LOSS_FLOOR: f64 = 1e-3;

/// Reads one term from a step's loss terms.
type Term = fn(&LossTerms) -> f32;
/// Reads one figure from a validation.
type Figure = fn(&ValidationLog) -> f64;

/// The loss curves drawn: name and how to read it from a step's terms.
const CURVES: [(&str, Term); 10] = [
    ("total", |t| t.total),
    ("objectness", |t| t.objectness),
    ("graspness", |t| t.graspness),
    ("view", |t| t.view),
    ("rotation CE", |t| t.rotation),
    ("depth", |t| t.depth),
    ("width", |t| t.width),
    ("score", |t| t.score),
    ("tolerance", |t| t.tolerance),
    ("manifold (eq. 17)", |t| t.manifold),
];

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TTF shipped by the `dejavu` crate.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
    });
}

/// Moving means of every loss curve over the run's steps (deduplicated by (epoch, step), the last
/// entry winning): per curve, `(x, mean)` points, x the wall time in hours at the chunk's last step
/// (or the step count for logs without times).
pub fn smoothed(steps: &[StepLog]) -> Vec<Vec<(f64, f64)>> {
    let mut by_key = std::collections::BTreeMap::new();
    for s in steps {
        by_key.insert((s.epoch, s.step), (s.seconds, s.loss));
    }
    let rows: Vec<(f64, LossTerms)> = by_key.into_values().collect();
    let timed = rows.iter().any(|r| r.0 > 0.0);
    CURVES
        .iter()
        .map(|(_, get)| {
            rows.chunks(SMOOTHING_STEPS)
                .enumerate()
                .map(|(i, c)| {
                    let mean = c.iter().map(|t| f64::from(get(&t.1))).sum::<f64>() / c.len() as f64;
                    let x = if timed {
                        c[c.len() - 1].0 / HOUR_S
                    } else {
                        ((i * SMOOTHING_STEPS) + c.len()) as f64
                    };
                    (x, mean)
                })
                .filter(|(_, m)| m.is_finite())
                .collect()
        })
        .collect()
}

fn draw_validation(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    vals: &[ValidationLog],
    x_max: f64,
) -> Result<()> {
    let y_max = vals
        .iter()
        .map(|v| v.scores.ap.ap.max(v.scores.ap.ap_08).max(v.scores.ap.ap_04))
        .fold(10.0, f64::max)
        * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!(
                "validation AP ({} frames, official protocol)",
                vals.first().map_or(0, |v| v.frames)
            ),
            (FONT, 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..x_max, 0.0..y_max)
        .context("plot axes")?;
    chart
        .configure_mesh()
        .x_desc("training wall time (h)")
        .y_desc("AP (%)")
        .label_style((FONT, 14))
        .draw()
        .context("plot grid")?;
    let series: [(&str, Figure); 3] = [
        ("AP", |v| v.scores.ap.ap),
        ("AP0.8", |v| v.scores.ap.ap_08),
        ("AP0.4", |v| v.scores.ap.ap_04),
    ];
    for (i, (name, get)) in series.into_iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        let pts: Vec<(f64, f64)> = vals.iter().map(|v| (v.seconds / HOUR_S, get(v))).collect();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), colour.stroke_width(2)))
            .context("plot line")?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, colour.filled())))
            .context("plot points")?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .context("plot legend")?;
    Ok(())
}

fn draw_losses(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    curves: &[Vec<(f64, f64)>],
    x_max: f64,
    timed: bool,
) -> Result<()> {
    let y_max = curves.iter().flatten().map(|p| p.1).fold(0.1, f64::max) * 1.5;
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!("Stage-1 loss terms, {SMOOTHING_STEPS}-step means"),
            (FONT, 22),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..x_max, (LOSS_FLOOR..y_max).log_scale())
        .context("plot axes")?;
    chart
        .configure_mesh()
        .x_desc(if timed {
            "training wall time (h)"
        } else {
            "training step (frames)"
        })
        .y_desc("loss (log)")
        .label_style((FONT, 14))
        .draw()
        .context("plot grid")?;
    for (i, ((name, _), pts)) in CURVES.iter().zip(curves).enumerate() {
        let colour = Palette99::pick(i + 3).to_rgba();
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|&(x, y)| (x, y.max(LOSS_FLOOR))),
                colour.stroke_width(2),
            ))
            .context("plot line")?
            .label(*name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 13))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .context("plot legend")?;
    Ok(())
}

/// Draws `run/learning_curves.png` from `run/steps.jsonl` and the validations of
/// `run/metrics.jsonl`; returns its path, or `None` when the run has no steps yet.
pub fn draw_learning_curves(run: &Path) -> Result<Option<std::path::PathBuf>> {
    let steps = read_step_log(run)?;
    if steps.is_empty() {
        return Ok(None);
    }
    let vals = read_validation_log(run)?;
    register_font();
    let curves = smoothed(&steps);
    let timed = steps.iter().any(|s| s.seconds > 0.0);
    let x_max = curves
        .iter()
        .flatten()
        .map(|p| p.0)
        .chain(vals.iter().map(|v| v.seconds / HOUR_S))
        .fold(if timed { 1.0 / 60.0 } else { 1.0 }, f64::max);
    let mut buf = vec![0u8; (SIZE.0 * SIZE.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, SIZE).into_drawing_area();
        root.fill(&WHITE).context("plot background")?;
        let (top, bottom) = root.split_vertically(SIZE.1 * 2 / 5);
        if vals.is_empty() || !timed {
            top.titled("no validation in this run", (FONT, 22))
                .context("plot title")?;
        } else {
            draw_validation(&top, &vals, x_max)?;
        }
        draw_losses(&bottom, &curves, x_max, timed)?;
        root.present().context("plot")?;
    }
    let path = run.join("learning_curves.png");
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
            seconds: 0.0,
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
        // With wall times, x is the time of the chunk's last step, in hours.
        let timed: Vec<StepLog> = (0..30)
            .map(|i| StepLog {
                seconds: 36.0 * (i + 1) as f64,
                ..step(0, i, 1.0)
            })
            .collect();
        let c = smoothed(&timed);
        assert!((c[0][1].0 - 0.3).abs() < 1e-9, "{:?}", c[0]);
    }

    #[test]
    fn draws_a_png_with_ink_from_the_logs() {
        let dir = tempfile::tempdir().unwrap();
        let lines: String = (0..60)
            .map(|i| {
                let s = StepLog {
                    seconds: 10.0 * (i + 1) as f64,
                    ..step(i / 30, i % 30, 5.0 - i as f32 * 0.05)
                };
                serde_json::to_string(&s).unwrap() + "\n"
            })
            .collect();
        std::fs::write(dir.path().join("steps.jsonl"), lines).unwrap();
        let val = |seconds: f64, ap: f64| {
            serde_json::json!({"kind": "validation", "epoch": 0, "step": 0, "optimizer_steps": 0,
                "seconds": seconds, "frames": 4, "ap": ap, "ap_0.8": ap + 5.0, "ap_0.4": ap - 5.0,
                "best": true})
            .to_string()
                + "\n"
        };
        std::fs::write(
            dir.path().join("metrics.jsonl"),
            val(0.0, 10.0) + &val(300.0, 20.0) + &val(600.0, 25.0),
        )
        .unwrap();
        let png = draw_learning_curves(dir.path()).unwrap().unwrap();
        let img = mmgrasp_data::image::read_rgb(&png).unwrap();
        assert_eq!((img.width, img.height), SIZE);
        let dark = img
            .data
            .chunks(3)
            .filter(|p| p.iter().all(|&v| v < 100))
            .count();
        assert!(dark > 1000, "{dark} dark pixels: axes and text drawn");
        assert!(draw_learning_curves(tempfile::tempdir().unwrap().path())
            .unwrap()
            .is_none());
    }
}
