//! PNG plots: curves over time or frequency, power spectra of datasets, grouped bars.
//!
//! Text in the plots is drawn with the system's fonts (plotters' `ttf` feature, found through
//! fontconfig). If no font can be loaded, the plot is drawn again without any text (curves, bars and
//! the grid only) rather than failing, and [`PlotOutcome::without_text`] says so.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;
use serde::Serialize;

use lemo_metrics::PowerSpectrum;

use crate::{EvalError, Result};

/// A named curve.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub name: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
}

/// Titles and axes of a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotSpec {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Logarithmic y axis (values ≤ 0 are left out).
    pub log_y: bool,
    pub width_px: u32,
    pub height_px: u32,
}

impl PlotSpec {
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        PlotSpec {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            log_y: false,
            width_px: 900,
            height_px: 560,
        }
    }
    pub fn log_y(mut self, on: bool) -> Self {
        self.log_y = on;
        self
    }
}

/// What was drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct PlotOutcome {
    /// True when no font could be loaded and the plot has no text.
    pub without_text: bool,
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

fn report_err(path: &Path, e: impl std::fmt::Display) -> EvalError {
    EvalError::Report {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

fn check_path(path: &Path) -> Result<()> {
    if path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.eq_ignore_ascii_case("png"))
        != Some(true)
    {
        return Err(report_err(path, "plot files must end in .png"));
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && !dir.is_dir()
    {
        return Err(report_err(
            path,
            format!("folder {} does not exist", dir.display()),
        ));
    }
    Ok(())
}

/// Draws into a temporary file next to `path` and renames it, so a plot appears whole or not at all;
/// retries without text when the font cannot be loaded.
fn render<F>(path: &Path, w: u32, h: u32, draw: F) -> Result<PlotOutcome>
where
    F: Fn(&DrawingArea<BitMapBackend<'_>, Shift>, bool) -> std::result::Result<(), String>,
{
    check_path(path)?;
    let tmp = path.with_extension("png.tmp.png");
    let attempt = |text: bool| -> std::result::Result<(), String> {
        let root = BitMapBackend::new(&tmp, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw(&root, text)?;
        root.present().map_err(|e| e.to_string())
    };
    let outcome = match attempt(true) {
        Ok(()) => PlotOutcome {
            without_text: false,
        },
        Err(first) if first.to_ascii_lowercase().contains("font") => {
            attempt(false).map_err(|e| report_err(path, format!("{first}; without text: {e}")))?;
            PlotOutcome { without_text: true }
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            return Err(report_err(path, e));
        }
    };
    std::fs::rename(&tmp, path).map_err(|e| report_err(path, e))?;
    Ok(outcome)
}

fn validate_series(path: &Path, series: &[Series]) -> Result<()> {
    if series.is_empty() {
        return Err(report_err(path, "no series to plot"));
    }
    for s in series {
        if s.x.len() != s.y.len() || s.x.is_empty() {
            return Err(report_err(
                path,
                format!(
                    "series {:?}: {} x values, {} y values (need equal, > 0)",
                    s.name,
                    s.x.len(),
                    s.y.len()
                ),
            ));
        }
        if s.x.iter().chain(&s.y).any(|v| !v.is_finite()) {
            return Err(report_err(
                path,
                format!("series {:?} has a non-finite value", s.name),
            ));
        }
    }
    Ok(())
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo <= f64::EPSILON * hi.abs().max(1.0) {
        let pad = if hi == 0.0 { 1.0 } else { hi.abs() * 0.1 };
        return (lo - pad, hi + pad);
    }
    (lo, hi)
}

/// A line plot of several series with a legend.
pub fn plot_lines(path: &Path, spec: &PlotSpec, series: &[Series]) -> Result<PlotOutcome> {
    validate_series(path, series)?;
    let keep = |y: f64| !spec.log_y || y > 0.0;
    let (x0, x1) = range(series.iter().flat_map(|s| s.x.iter().copied()));
    let (y0, y1) = range(
        series
            .iter()
            .flat_map(|s| s.y.iter().copied().filter(|&y| keep(y))),
    );
    let y1 = if spec.log_y {
        y1 * 1.5
    } else {
        y1 + 0.05 * (y1 - y0)
    };
    let y0 = if spec.log_y {
        y0 / 1.5
    } else {
        y0 - 0.05 * (y1 - y0)
    };
    render(path, spec.width_px, spec.height_px, |root, text| {
        let e = |e: &dyn std::fmt::Display| e.to_string();
        let mut b = ChartBuilder::on(root);
        b.margin(14);
        if text {
            b.caption(&spec.title, ("sans-serif", 22))
                .x_label_area_size(44)
                .y_label_area_size(72);
        } else {
            b.x_label_area_size(6).y_label_area_size(6);
        }
        macro_rules! body {
            ($chart:expr) => {{
                let mut chart = $chart;
                let mut mesh = chart.configure_mesh();
                if text {
                    mesh.x_desc(spec.x_label.as_str())
                        .y_desc(spec.y_label.as_str())
                        .label_style(("sans-serif", 14));
                } else {
                    mesh.x_labels(0).y_labels(0);
                }
                mesh.draw().map_err(|x| e(&x))?;
                for (i, s) in series.iter().enumerate() {
                    let color = PALETTE[i % PALETTE.len()];
                    let pts: Vec<(f64, f64)> =
                        s.x.iter()
                            .copied()
                            .zip(s.y.iter().copied())
                            .filter(|&(_, y)| keep(y))
                            .collect();
                    let drawn = chart
                        .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                        .map_err(|x| e(&x))?;
                    if text {
                        drawn.label(s.name.as_str()).legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(3))
                        });
                    }
                }
                if text {
                    chart
                        .configure_series_labels()
                        .background_style(WHITE.mix(0.85))
                        .border_style(BLACK)
                        .label_font(("sans-serif", 15))
                        .position(SeriesLabelPosition::UpperRight)
                        .draw()
                        .map_err(|x| e(&x))?;
                }
                Ok(())
            }};
        }
        if spec.log_y {
            body!(
                b.build_cartesian_2d(x0..x1, (y0..y1).log_scale())
                    .map_err(|x| e(&x))?
            )
        } else {
            body!(b.build_cartesian_2d(x0..x1, y0..y1).map_err(|x| e(&x))?)
        }
    })
}

/// The normalised power spectra of several datasets, averaged over features, over the non-negative
/// frequencies (0 … fps/2), log scale.
pub fn plot_power_spectra(
    path: &Path,
    title: &str,
    spectra: &[(&str, &PowerSpectrum)],
) -> Result<PlotOutcome> {
    let series: Vec<Series> = spectra
        .iter()
        .map(|(name, ps)| {
            let half = ps.bins() / 2 + 1;
            let freq = ps.frequencies_hz();
            let mean = ps.mean_over_features();
            Series {
                name: name.to_string(),
                x: freq[..half].to_vec(),
                y: mean[..half].to_vec(),
            }
        })
        .collect();
    let spec = PlotSpec::new(
        title,
        "frequency (Hz)",
        "normalised power (mean over features)",
    )
    .log_y(true);
    plot_lines(path, &spec, &series)
}

/// Checks that there are bars and that every group has one finite value per category.
fn validate_groups(
    path: &Path,
    categories: &[String],
    groups: &[(String, Vec<f64>)],
) -> Result<()> {
    if categories.is_empty() || groups.is_empty() {
        return Err(report_err(path, "no bars to plot"));
    }
    for (name, v) in groups {
        if v.len() != categories.len() {
            let msg = format!(
                "group {name:?}: {} values for {} categories",
                v.len(),
                categories.len()
            );
            return Err(report_err(path, msg));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(report_err(
                path,
                format!("group {name:?} has a non-finite value"),
            ));
        }
    }
    Ok(())
}

/// Grouped bars: one group per category (e.g. joint), one bar per method.
pub fn plot_grouped_bars(
    path: &Path,
    spec: &PlotSpec,
    categories: &[String],
    groups: &[(String, Vec<f64>)],
) -> Result<PlotOutcome> {
    validate_groups(path, categories, groups)?;
    let ymax = groups
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .fold(0.0, f64::max);
    let ymax = if ymax > 0.0 { ymax * 1.12 } else { 1.0 };
    let ymin = groups
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .fold(0.0, f64::min);
    let n = categories.len();
    let g = groups.len() as f64;
    render(
        path,
        spec.width_px.max(60 + 28 * n as u32),
        spec.height_px,
        |root, text| {
            let e = |e: &dyn std::fmt::Display| e.to_string();
            let mut b = ChartBuilder::on(root);
            b.margin(14);
            if text {
                b.caption(&spec.title, ("sans-serif", 22))
                    .x_label_area_size(70)
                    .y_label_area_size(72);
            } else {
                b.x_label_area_size(6).y_label_area_size(6);
            }
            // Category i is centred at x = i; labels are drawn at the integer ticks.
            let mut chart = b
                .build_cartesian_2d(-0.5..n as f64 - 0.5, ymin..ymax)
                .map_err(|x| e(&x))?;
            let mut mesh = chart.configure_mesh();
            mesh.disable_x_mesh();
            let cats = categories.to_vec();
            let label = move |x: &f64| {
                let r = x.round();
                if (x - r).abs() < 1e-6 && r >= 0.0 {
                    cats.get(r as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            };
            if text {
                mesh.y_desc(spec.y_label.as_str())
                    .x_desc(spec.x_label.as_str())
                    .x_labels(n)
                    .x_label_formatter(&label)
                    .x_label_style(
                        ("sans-serif", 12)
                            .into_font()
                            .transform(FontTransform::Rotate90),
                    )
                    .label_style(("sans-serif", 14));
            } else {
                mesh.x_labels(0).y_labels(0);
            }
            mesh.draw().map_err(|x| e(&x))?;
            for (k, (name, values)) in groups.iter().enumerate() {
                let color = PALETTE[k % PALETTE.len()];
                let w = 0.8 / g;
                let drawn = chart
                    .draw_series(values.iter().enumerate().map(|(i, &v)| {
                        let x0 = i as f64 - 0.4 + k as f64 * w;
                        Rectangle::new([(x0, 0.0), (x0 + w * 0.92, v)], color.filled())
                    }))
                    .map_err(|x| e(&x))?;
                if text {
                    drawn.label(name.as_str()).legend(move |(x, y)| {
                        Rectangle::new([(x, y - 5), (x + 14, y + 5)], color.filled())
                    });
                }
            }
            if text {
                chart
                    .configure_series_labels()
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 15))
                    .position(SeriesLabelPosition::UpperRight)
                    .draw()
                    .map_err(|x| e(&x))?;
            }
            Ok(())
        },
    )
}
