//! The paper's figures as PNG (plotters' bitmap backend, the DejaVu Sans font embedded so no
//! system font library is needed): the θ distribution, the error against the true θ, and the
//! error histogram, each a 2×2 panel of θ0..θ3.

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use crate::dataset::{Sample, TARGETS};

/// Largest number of points a scatter panel draws (an evenly spaced subset beyond that).
const MAX_POINTS: usize = 20_000;
const BINS: usize = 60;

static FONT: Once = Once::new();

fn ensure_font() {
    FONT.call_once(|| {
        // The embedded font is valid; if registration ever failed, text would be missing,
        // and drawing reports that as an error below.
        let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

/// Why a figure could not be drawn.
#[derive(Debug)]
pub struct PlotError {
    /// The file being drawn.
    pub path: PathBuf,
    /// plotters' or the file system's reason.
    pub reason: String,
}

impl std::fmt::Display for PlotError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "drawing {}: {}", self.path.display(), self.reason)
    }
}

impl std::error::Error for PlotError {}

/// Draws the three figures for one model into `dir` (created if missing), named
/// `<stem>-theta-distribution.png`, `<stem>-error-vs-theta.png`, `<stem>-error-histogram.png`.
/// Returns the paths written.
pub fn figures(
    dir: &Path,
    stem: &str,
    title: &str,
    samples: &[Sample],
    pred: &[[f64; 4]],
) -> Result<Vec<PathBuf>, PlotError> {
    ensure_font();
    std::fs::create_dir_all(dir).map_err(|e| PlotError {
        path: dir.to_path_buf(),
        reason: e.to_string(),
    })?;
    let truth: Vec<[f64; 4]> = samples.iter().map(|s| s.targets()).collect();
    let mut written = Vec::new();
    let jobs: [(&str, Figure); 3] = [
        ("theta-distribution", Figure::Distribution),
        ("error-vs-theta", Figure::ErrorVsTheta),
        ("error-histogram", Figure::ErrorHistogram),
    ];
    for (suffix, fig) in jobs {
        let path = dir.join(format!("{stem}-{suffix}.png"));
        let tmp = dir.join(format!(".{stem}-{suffix}.{}.png", std::process::id()));
        let res = draw(&tmp, fig, title, &truth, pred)
            .and_then(|()| std::fs::rename(&tmp, &path).map_err(|e| e.to_string()));
        if let Err(reason) = res {
            let _ = std::fs::remove_file(&tmp);
            return Err(PlotError { path, reason });
        }
        written.push(path);
    }
    Ok(written)
}

#[derive(Clone, Copy)]
enum Figure {
    Distribution,
    ErrorVsTheta,
    ErrorHistogram,
}

fn draw(
    path: &Path,
    fig: Figure,
    title: &str,
    truth: &[[f64; 4]],
    pred: &[[f64; 4]],
) -> Result<(), String> {
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let root = BitMapBackend::new(path, (1200, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let heading = match fig {
        Figure::Distribution => "θ distribution: analytic (blue) and predicted (red)",
        Figure::ErrorVsTheta => "error (predicted − true θ, rad) against true θ",
        Figure::ErrorHistogram => "histogram of θ errors (rad)",
    };
    let root = root
        .titled(&format!("{title}: {heading}"), ("sans-serif", 24))
        .map_err(|x| e(&x))?;
    let panels = root.split_evenly((2, 2));
    for (c, panel) in panels.iter().enumerate() {
        let t: Vec<f64> = truth.iter().map(|r| r[c]).collect();
        let p: Vec<f64> = pred.iter().map(|r| r[c]).collect();
        let err: Vec<f64> = t.iter().zip(&p).map(|(a, b)| b - a).collect();
        match fig {
            Figure::Distribution => {
                let (lo, hi) = range(t.iter().chain(&p));
                let ht = histogram(&t, lo, hi);
                let hp = histogram(&p, lo, hi);
                let top = ht.iter().chain(&hp).copied().max().unwrap_or(1).max(1) as f64;
                let mut chart = ChartBuilder::on(panel)
                    .caption(TARGETS[c], ("sans-serif", 20))
                    .margin(10)
                    .x_label_area_size(35)
                    .y_label_area_size(60)
                    .build_cartesian_2d(lo..hi, 0.0..top * 1.05)
                    .map_err(|x| e(&x))?;
                chart
                    .configure_mesh()
                    .x_desc("θ (rad)")
                    .y_desc("rows")
                    .draw()
                    .map_err(|x| e(&x))?;
                let w = (hi - lo) / BINS as f64;
                chart
                    .draw_series(ht.iter().enumerate().map(|(i, &n)| {
                        let x0 = lo + i as f64 * w;
                        Rectangle::new([(x0, 0.0), (x0 + w, n as f64)], BLUE.mix(0.4).filled())
                    }))
                    .map_err(|x| e(&x))?;
                chart
                    .draw_series(LineSeries::new(
                        hp.iter()
                            .enumerate()
                            .map(|(i, &n)| (lo + (i as f64 + 0.5) * w, n as f64)),
                        RED.stroke_width(2),
                    ))
                    .map_err(|x| e(&x))?;
            }
            Figure::ErrorVsTheta => {
                let (lo, hi) = range(t.iter());
                let (elo, ehi) = symmetric(&err);
                let mut chart = ChartBuilder::on(panel)
                    .caption(TARGETS[c], ("sans-serif", 20))
                    .margin(10)
                    .x_label_area_size(35)
                    .y_label_area_size(70)
                    .build_cartesian_2d(lo..hi, elo..ehi)
                    .map_err(|x| e(&x))?;
                chart
                    .configure_mesh()
                    .x_desc("true θ (rad)")
                    .y_desc("error (rad)")
                    .draw()
                    .map_err(|x| e(&x))?;
                let stride = t.len().div_ceil(MAX_POINTS).max(1);
                chart
                    .draw_series(
                        t.iter()
                            .zip(&err)
                            .step_by(stride)
                            .map(|(&x, &y)| Circle::new((x, y), 1, BLUE.mix(0.5).filled())),
                    )
                    .map_err(|x| e(&x))?;
            }
            Figure::ErrorHistogram => {
                let (lo, hi) = symmetric(&err);
                let h = histogram(&err, lo, hi);
                let top = h.iter().copied().max().unwrap_or(1).max(1) as f64;
                let mut chart = ChartBuilder::on(panel)
                    .caption(TARGETS[c], ("sans-serif", 20))
                    .margin(10)
                    .x_label_area_size(35)
                    .y_label_area_size(60)
                    .build_cartesian_2d(lo..hi, 0.0..top * 1.05)
                    .map_err(|x| e(&x))?;
                chart
                    .configure_mesh()
                    .x_desc("error (rad)")
                    .y_desc("rows")
                    .draw()
                    .map_err(|x| e(&x))?;
                let w = (hi - lo) / BINS as f64;
                chart
                    .draw_series(h.iter().enumerate().map(|(i, &n)| {
                        let x0 = lo + i as f64 * w;
                        Rectangle::new([(x0, 0.0), (x0 + w, n as f64)], BLUE.mix(0.6).filled())
                    }))
                    .map_err(|x| e(&x))?;
            }
        }
    }
    root.present().map_err(|x| e(&x))
}

fn range<'a>(v: impl Iterator<Item = &'a f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &x in v {
        if x.is_finite() {
            lo = lo.min(x);
            hi = hi.max(x);
        }
    }
    if lo.partial_cmp(&hi) != Some(std::cmp::Ordering::Less) {
        let c = if lo.is_finite() { lo } else { 0.0 };
        return (c - 1.0, c + 1.0);
    }
    (lo, hi)
}

/// A range symmetric about 0 holding all but the most extreme 0.1 % of the values.
fn symmetric(v: &[f64]) -> (f64, f64) {
    let mut a: Vec<f64> = v
        .iter()
        .filter(|x| x.is_finite())
        .map(|x| x.abs())
        .collect();
    a.sort_by(f64::total_cmp);
    let m = super::quantile(&a, 0.999);
    let m = if m.is_finite() && m > 0.0 { m } else { 1e-6 };
    (-m * 1.05, m * 1.05)
}

fn histogram(v: &[f64], lo: f64, hi: f64) -> Vec<usize> {
    let mut h = vec![0usize; BINS];
    let w = (hi - lo) / BINS as f64;
    for &x in v {
        if x.is_finite() && x >= lo && x <= hi {
            let i = (((x - lo) / w) as usize).min(BINS - 1);
            h[i] += 1;
        }
    }
    h
}
