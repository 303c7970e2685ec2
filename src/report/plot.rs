//! Plots drawn with plotters: learning curves, robustness curves, a policy map (SVG), and an
//! animated GIF of one episode of any task (drawn from its [`Sketch`]).
//!
//! Every plot is SVG or PNG by its file's extension ([`Format`]). Both are drawn into memory and
//! written with [`write_atomic`], so a failed plot never leaves a half-written file. Text is set
//! in DejaVu Sans, compiled in from the `dejavu` crate, so a PNG or GIF has its labels on any
//! machine (an SVG names the font and leaves it to the viewer).

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::eval::{Policy, Trajectory};
use crate::experiments::benchmark::Curve;
use crate::experiments::compare::AggregateViews;
use crate::experiments::robustness;
use crate::learners::dqn::history::History;
use crate::stats::Quartiles;
use crate::stats::aggregate::{Aggregate, Bootstrap, Interval, Scores};
use crate::store::{WriteError, write_atomic};
use crate::tasks::{LineKind, Sketch, Task};

/// A plot that could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error(
        "cannot write the plot '{path}': the folder '{folder}' does not exist; create it first"
    )]
    MissingFolder { path: PathBuf, folder: PathBuf },
    #[error("cannot write the plot '{path}': '{folder}' is a file, not a folder")]
    NotAFolder { path: PathBuf, folder: PathBuf },
    #[error("cannot draw the plot '{path}': {message}")]
    Draw { path: PathBuf, message: String },
    #[error("cannot draw a frame of {task}: {message}")]
    Frame { task: &'static str, message: String },
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error("nothing to plot in '{path}': {reason}")]
    Empty { path: PathBuf, reason: String },
    #[error("cannot write the plot '{path}': plots are .svg or .png files; name one of those")]
    Format { path: PathBuf },
}

/// The file format of a plot, from its extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Svg,
    Png,
}

impl Format {
    /// The format `path` names by its extension (any case), or an error saying which there are.
    pub fn of(path: &Path) -> Result<Format, PlotError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("svg") => Ok(Format::Svg),
            Some("png") => Ok(Format::Png),
            _ => Err(PlotError::Format {
                path: path.to_path_buf(),
            }),
        }
    }
}

/// Registers DejaVu Sans as the `sans-serif` every plot names, once.
fn register_fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        for (style, bytes) in [
            (FontStyle::Normal, dejavu::sans::regular()),
            (FontStyle::Bold, dejavu::sans::bold()),
            (FontStyle::Italic, dejavu::sans::oblique()),
            (FontStyle::Oblique, dejavu::sans::oblique()),
        ] {
            plotters::style::register_font("sans-serif", style, bytes)
                .unwrap_or_else(|_| panic!("the embedded DejaVu Sans is a valid font"));
        }
    });
}

/// Checks, before any work, that a plot can go to `path`: its folder exists and its extension
/// names a format.
pub fn check_output(path: &Path) -> Result<(), PlotError> {
    check_folder(path)?;
    Format::of(path).map(drop)
}

/// Checks that the folder a plot goes into exists.
pub fn check_folder(path: &Path) -> Result<(), PlotError> {
    let folder = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if folder.exists() && !folder.is_dir() {
        return Err(PlotError::NotAFolder {
            path: path.to_path_buf(),
            folder,
        });
    }
    if !folder.is_dir() {
        return Err(PlotError::MissingFolder {
            path: path.to_path_buf(),
            folder,
        });
    }
    Ok(())
}

/// Draws a plot with the body, once for each backend, and writes it in the format `path`
/// names.
macro_rules! write_plot {
    ($path:expr, $size:expr, |$root:ident| $body:block) => {
        match Format::of($path)? {
            Format::Svg => write_svg($path, $size, |$root| $body),
            Format::Png => write_png($path, $size, |$root| $body),
        }
    };
}

/// Draws into an RGB buffer with `draw` and writes it as a PNG, atomically, to `path`.
fn write_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(
        DrawingArea<BitMapBackend, plotters::coord::Shift>,
    ) -> Result<(), Box<dyn std::error::Error + '_>>,
) -> Result<(), PlotError> {
    check_folder(path)?;
    register_fonts();
    let draw_err = |message: String| PlotError::Draw {
        path: path.to_path_buf(),
        message,
    };
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        let result = draw(root).map_err(|e| e.to_string());
        result.map_err(draw_err)?;
    }
    let mut bytes = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut bytes, size.0, size.1);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder
            .write_header()
            .map_err(|e| draw_err(e.to_string()))?;
        writer
            .write_image_data(&rgb)
            .map_err(|e| draw_err(e.to_string()))?;
    }
    write_atomic(path, &bytes)?;
    Ok(())
}

/// Draws into an SVG string with `draw` and writes it atomically to `path`.
fn write_svg(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(
        DrawingArea<SVGBackend, plotters::coord::Shift>,
    ) -> Result<(), Box<dyn std::error::Error + '_>>,
) -> Result<(), PlotError> {
    check_folder(path)?;
    register_fonts();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        let result = draw(root).map_err(|e| e.to_string());
        result.map_err(|message| PlotError::Draw {
            path: path.to_path_buf(),
            message,
        })?;
    }
    write_atomic(path, svg.as_bytes())?;
    Ok(())
}

/// The colours of series, in order.
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// One panel of learning curves: every seed's return per episode.
#[derive(Debug, Clone)]
pub struct LearningPanel {
    pub title: String,
    /// One vector per seed: the return of each training episode.
    pub runs: Vec<Vec<f64>>,
}

/// Episodes over which each run's returns are averaged before the statistics across seeds.
pub const SMOOTHING: usize = 10;

/// Mean and interquartile band across runs at each episode, over the runs still training there,
/// for as long as at least half of the runs are. Each run is first smoothed by a trailing mean
/// over [`SMOOTHING`] episodes.
pub fn band(runs: &[Vec<f64>]) -> Vec<(f64, f64, f64)> {
    let smoothed: Vec<Vec<f64>> = runs
        .iter()
        .map(|r| {
            (0..r.len())
                .map(|i| {
                    let w = &r[i.saturating_sub(SMOOTHING - 1)..=i];
                    w.iter().sum::<f64>() / w.len() as f64
                })
                .collect()
        })
        .collect();
    let longest = smoothed.iter().map(Vec::len).max().unwrap_or(0);
    let mut out = Vec::new();
    for k in 0..longest {
        let values: Vec<f64> = smoothed.iter().filter_map(|r| r.get(k).copied()).collect();
        if 2 * values.len() < runs.len() {
            break;
        }
        let q = Quartiles::of(&values).expect("at least one run has episode k");
        let mean = values.iter().sum::<f64>() / values.len() as f64;
        out.push((mean, q.q1, q.q3));
    }
    out
}

/// Learning curves, one panel per learner side by side: mean return per episode and the
/// interquartile band across seeds.
pub fn learning_curves(path: &Path, panels: &[LearningPanel]) -> Result<(), PlotError> {
    let bands: Vec<Vec<(f64, f64, f64)>> = panels.iter().map(|p| band(&p.runs)).collect();
    if bands.iter().all(Vec::is_empty) {
        return Err(PlotError::Empty {
            path: path.to_path_buf(),
            reason: "no run has a finished episode".into(),
        });
    }
    let width = 520 * panels.len().max(1) as u32;
    write_plot!(path, (width, 400), |root| {
        root.fill(&WHITE)?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (i, ((panel, band), area)) in panels.iter().zip(&bands).zip(&areas).enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let x_max = band.len().max(2) as f64;
            let y_hi = band.iter().map(|b| b.2).fold(f64::NEG_INFINITY, f64::max);
            let y_lo = band.iter().map(|b| b.1).fold(f64::INFINITY, f64::min);
            // Returns of CartPole start at 0; Acrobot's and MountainCar's are negative.
            let (y_lo, y_hi) = (y_lo.min(0.0), y_hi.max(if y_lo < 0.0 { 0.0 } else { 10.0 }));
            let pad = 0.05 * (y_hi - y_lo).max(1.0);
            let (y_min, y_max) = (y_lo - if y_lo < 0.0 { pad } else { 0.0 }, y_hi + pad);
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!("{} ({} seeds)", panel.title, panel.runs.len()),
                    ("sans-serif", 18),
                )
                .margin(12)
                .x_label_area_size(38)
                .y_label_area_size(48)
                .build_cartesian_2d(0f64..x_max, y_min..y_max)?;
            chart
                .configure_mesh()
                .x_desc("training episode")
                .y_desc(format!("return (mean of {SMOOTHING} episodes)"))
                .x_label_formatter(&|v| format!("{v:.0}"))
                .y_label_formatter(&|v| format!("{v:.0}"))
                .draw()?;
            let upper = band.iter().enumerate().map(|(k, b)| (k as f64, b.2));
            let lower = band.iter().enumerate().rev().map(|(k, b)| (k as f64, b.1));
            chart
                .draw_series(std::iter::once(Polygon::new(
                    upper.chain(lower).collect::<Vec<_>>(),
                    color.mix(0.25).filled(),
                )))?
                .label("interquartile range across seeds")
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 18, y + 5)], color.mix(0.25).filled())
                });
            chart
                .draw_series(LineSeries::new(
                    band.iter().enumerate().map(|(k, b)| (k as f64, b.0)),
                    color.stroke_width(2),
                ))?
                .label("mean across seeds")
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()?;
        }
        root.present()?;
        Ok(())
    })
}

/// rliable's two views of a comparison's models, side by side: each aggregate of each learner
/// as its point with its 95% interval (one panel per aggregate, one row per learner), and the
/// performance profiles (the share of models above each return) with their bands.
pub fn aggregate_views(path: &Path, views: &AggregateViews, title: &str) -> Result<(), PlotError> {
    let Some((_, first)) = views.aggregates.first() else {
        return Err(PlotError::Empty {
            path: path.to_path_buf(),
            reason: "no learner has an evaluated model".into(),
        });
    };
    let panels = first.len();
    let learners: Vec<&str> = views.aggregates.iter().map(|(l, _)| l.as_str()).collect();
    let profile = Panel {
        caption: "performance profile".into(),
        x_desc: views.score.clone(),
        y_desc: "share of runs above the score".into(),
        series: views
            .profiles
            .iter()
            .enumerate()
            .flat_map(|(i, (learner, bands))| {
                let color = PALETTE[i % PALETTE.len()];
                let at = |f: &dyn Fn(&Interval) -> (f64, f64, f64)| {
                    views
                        .thresholds
                        .iter()
                        .zip(bands)
                        .map(|(&t, b)| {
                            let (e, lo, hi) = f(b);
                            (t, e, lo, hi)
                        })
                        .collect::<Vec<_>>()
                };
                let points = at(&|b| (b.estimate, b.low, b.high));
                [
                    Series::Band {
                        label: format!("{learner}: 95% band"),
                        color,
                        points: points.iter().map(|p| (p.0, p.2, p.3)).collect(),
                    },
                    Series::Line {
                        label: learner.clone(),
                        color,
                        width: 2,
                        points: points.iter().map(|p| (p.0, p.1)).collect(),
                    },
                ]
            })
            .collect(),
        log_y: false,
        legend: SeriesLabelPosition::UpperRight,
    };
    let (x0, x1) = match (views.thresholds.first(), views.thresholds.last()) {
        (Some(&a), Some(&b)) if b > a => (a, b),
        (Some(&a), _) => (a - 1.0, a + 1.0),
        _ => (0.0, 1.0),
    };
    write_plot!(path, (300 * panels as u32 + 40, 640), |root| {
        root.fill(&WHITE)?;
        let root = root.titled(title, ("sans-serif", 18))?;
        let (top, bottom) = root.split_vertically(300);
        let columns = top.split_evenly((1, panels));
        for (k, area) in columns.iter().enumerate() {
            let intervals: Vec<(usize, Interval)> = views
                .aggregates
                .iter()
                .enumerate()
                .map(|(i, (_, row))| (i, row[k].1))
                .collect();
            let lo = intervals
                .iter()
                .map(|(_, i)| i.low)
                .fold(f64::INFINITY, f64::min);
            let hi = intervals
                .iter()
                .map(|(_, i)| i.high)
                .fold(f64::NEG_INFINITY, f64::max);
            let pad = 0.1 * (hi - lo).max(1e-6);
            let mut chart = ChartBuilder::on(area)
                .caption(first[k].0.label(), ("sans-serif", 15))
                .margin(10)
                .x_label_area_size(30)
                .y_label_area_size(if k == 0 { 130 } else { 10 })
                .build_cartesian_2d(
                    (lo - pad)..(hi + pad),
                    -0.5f64..(learners.len() as f64 - 0.5),
                )?;
            chart
                .configure_mesh()
                .disable_y_mesh()
                .y_labels(learners.len())
                .y_label_formatter(&|y| {
                    let i = y.round();
                    if k == 0 && (y - i).abs() < 1e-6 && i >= 0.0 {
                        learners
                            .get(i as usize)
                            .map_or(String::new(), |l| l.to_string())
                    } else {
                        String::new()
                    }
                })
                .x_label_formatter(&|v| tick(*v, hi - lo))
                .x_labels(4)
                .draw()?;
            for (i, interval) in intervals {
                let color = PALETTE[i % PALETTE.len()];
                let y = i as f64;
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(interval.low, y - 0.3), (interval.high, y + 0.3)],
                    color.mix(0.45).filled(),
                )))?;
                chart.draw_series(std::iter::once(PathElement::new(
                    vec![(interval.estimate, y - 0.3), (interval.estimate, y + 0.3)],
                    BLACK.stroke_width(2),
                )))?;
            }
        }
        draw_panel(&bottom.margin(0, 0, 20, 20), &profile, (x0, x1))?;
        root.present()?;
        Ok(())
    })
}

/// Success rate against disturbance level, one line per model.
pub fn robustness_curves(path: &Path, report: &robustness::Report) -> Result<(), PlotError> {
    let levels: Vec<f64> = report
        .curves
        .first()
        .map(|c| c.points.iter().map(|p| p.level).collect())
        .unwrap_or_default();
    if levels.is_empty() {
        return Err(PlotError::Empty {
            path: path.to_path_buf(),
            reason: "no levels were evaluated".into(),
        });
    }
    let lo = levels.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = levels.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let pad = if hi > lo { 0.03 * (hi - lo) } else { 1.0 };
    write_plot!(path, (640, 420), |root| {
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "Robustness: {} ({} episodes per level)",
                    report.factor.name(),
                    report.episodes
                ),
                ("sans-serif", 18),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(52)
            .build_cartesian_2d((lo - pad)..(hi + pad), 0f64..105f64)?;
        chart
            .configure_mesh()
            .x_desc(report.factor.label())
            .y_desc("episodes succeeding (%)")
            .y_label_formatter(&|v| format!("{v:.0}"))
            .draw()?;
        for (i, curve) in report.curves.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let points: Vec<(f64, f64)> = curve
                .points
                .iter()
                .map(|p| (p.level, 100.0 * p.success))
                .collect();
            chart
                .draw_series(LineSeries::new(points.clone(), color.stroke_width(2)))?
                .label(curve.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color));
            chart.draw_series(
                points
                    .into_iter()
                    .map(|p| Circle::new(p, 3, color.filled())),
            )?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
        Ok(())
    })
}

/// rliable's sample-efficiency curves, one panel per task: the IQM of each learner's runs'
/// normalised evaluation return against environment steps, with its 95% band.
pub fn sample_efficiency(path: &Path, curves: &[Curve], title: &str) -> Result<(), PlotError> {
    let curves: Vec<&Curve> = curves.iter().filter(|c| !c.steps.is_empty()).collect();
    if curves.is_empty() {
        return Err(PlotError::Empty {
            path: path.to_path_buf(),
            reason: "no run was evaluated during training".into(),
        });
    }
    let mut tasks: Vec<&str> = Vec::new();
    let mut learners: Vec<&str> = Vec::new();
    for c in &curves {
        if !tasks.contains(&c.task.as_str()) {
            tasks.push(&c.task);
        }
        if !learners.contains(&c.learner.as_str()) {
            learners.push(&c.learner);
        }
    }
    let panels: Vec<(Panel, f64)> = tasks
        .iter()
        .map(|&task| {
            let mut series = Vec::new();
            let mut x_max = 1.0f64;
            for c in curves.iter().filter(|c| c.task == task) {
                let k = learners.iter().position(|l| *l == c.learner).unwrap_or(0);
                let color = PALETTE[(k + 1) % PALETTE.len()];
                let x = |i: usize| c.steps[i] as f64;
                x_max = x_max.max(x(c.steps.len() - 1));
                series.push(Series::Band {
                    label: format!("{}: 95% interval", c.learner),
                    color,
                    points: (0..c.steps.len())
                        .map(|i| (x(i), c.iqm[i].low, c.iqm[i].high))
                        .collect(),
                });
                series.push(Series::Line {
                    label: format!("{}: IQM across runs", c.learner),
                    color,
                    width: 2,
                    points: (0..c.steps.len())
                        .map(|i| (x(i), c.iqm[i].estimate))
                        .collect(),
                });
            }
            let panel = Panel {
                caption: task.to_string(),
                x_desc: "environment steps".into(),
                y_desc: "normalised evaluation return, IQM".into(),
                series,
                log_y: false,
                legend: SeriesLabelPosition::LowerRight,
            };
            (panel, x_max)
        })
        .collect();
    let columns = panels.len().min(2);
    let rows = panels.len().div_ceil(columns);
    write_plot!(
        path,
        (520 * columns as u32, 380 * rows as u32 + 30),
        |root| {
            root.fill(&WHITE)?;
            let root = root.titled(title, ("sans-serif", 18))?;
            let areas = root.split_evenly((rows, columns));
            for ((panel, x_max), area) in panels.iter().zip(&areas) {
                draw_panel(area, panel, (0.0, *x_max))?;
            }
            root.present()?;
            Ok(())
        }
    )
}

/// One series of a [`Panel`].
enum Series {
    /// A line through the points.
    Line {
        label: String,
        color: RGBColor,
        width: u32,
        points: Vec<(f64, f64)>,
    },
    /// A filled band between `(x, low, high)` triples.
    Band {
        label: String,
        color: RGBColor,
        points: Vec<(f64, f64, f64)>,
    },
}

/// One panel of series against an x axis: [`run_curves`]' quantities against environment steps,
/// or a performance profile against returns.
struct Panel {
    caption: String,
    x_desc: String,
    y_desc: String,
    series: Vec<Series>,
    /// Logarithmic y axis (for the loss, when every value is positive).
    log_y: bool,
    /// Where the legend goes (where the curves seldom are).
    legend: SeriesLabelPosition,
}

impl Panel {
    fn y_range(&self) -> (f64, f64) {
        let ys = self.series.iter().flat_map(|s| match s {
            Series::Line { points, .. } => points.iter().map(|p| (p.1, p.1)).collect::<Vec<_>>(),
            Series::Band { points, .. } => points.iter().map(|p| (p.1, p.2)).collect(),
        });
        let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (a, b)| {
            (lo.min(a), hi.max(b))
        });
        if !(lo.is_finite() && hi.is_finite()) {
            return (0.0, 1.0);
        }
        if self.log_y {
            return (lo * 0.8, hi * 1.25);
        }
        let pad = 0.05 * (hi - lo).max(1e-9);
        (lo - pad, hi + pad)
    }
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    panel: &Panel,
    x: (f64, f64),
) -> Result<(), Box<dyn std::error::Error>>
where
    DB::ErrorType: 'static,
{
    let (y0, y1) = panel.y_range();
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&panel.caption, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(34)
        .y_label_area_size(64);
    macro_rules! series {
        ($chart:ident) => {{
            $chart
                .configure_mesh()
                .x_desc(panel.x_desc.as_str())
                .y_desc(panel.y_desc.as_str())
                .x_label_formatter(&|v| tick(*v, x.1 - x.0))
                .y_label_formatter(&|v| tick(*v, y1 - y0))
                .y_labels(8)
                .draw()?;
            for s in &panel.series {
                match s {
                    Series::Line {
                        label,
                        color,
                        width,
                        points,
                    } => {
                        let c = *color;
                        $chart
                            .draw_series(LineSeries::new(points.clone(), c.stroke_width(*width)))?
                            .label(label.as_str())
                            .legend(move |(x, y)| {
                                PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                            });
                    }
                    Series::Band {
                        label,
                        color,
                        points,
                    } => {
                        let c = *color;
                        let upper = points.iter().map(|p| (p.0, p.2));
                        let lower = points.iter().rev().map(|p| (p.0, p.1));
                        $chart
                            .draw_series(std::iter::once(Polygon::new(
                                upper.chain(lower).collect::<Vec<_>>(),
                                c.mix(0.25).filled(),
                            )))?
                            .label(label.as_str())
                            .legend(move |(x, y)| {
                                Rectangle::new([(x, y - 5), (x + 18, y + 5)], c.mix(0.25).filled())
                            });
                    }
                }
            }
            $chart
                .configure_series_labels()
                .position(panel.legend.clone())
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .draw()?;
        }};
    }
    if panel.log_y {
        let mut chart = builder.build_cartesian_2d(x.0..x.1, (y0..y1).log_scale())?;
        series!(chart);
    } else {
        let mut chart = builder.build_cartesian_2d(x.0..x.1, y0..y1)?;
        series!(chart);
    }
    Ok(())
}

/// A y tick's label: as few decimals as the axis's span needs, or scientific when small.
fn tick(v: f64, span: f64) -> String {
    if v != 0.0 && v.abs() < 0.01 {
        format!("{v:.1e}")
    } else if span >= 20.0 {
        format!("{v:.0}")
    } else if span >= 2.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// The value of a step function given by `(step, value)` points at `step`: the latest point
/// at or before it.
fn at_step(points: &[(u64, f64)], step: u64) -> Option<f64> {
    let i = points.partition_point(|p| p.0 <= step);
    i.checked_sub(1).map(|i| points[i].1)
}

/// Grid points across the runs for the median and band of a `--seeds` folder.
pub const RUN_GRID: usize = 200;

/// A quantity of every run as a step function of environment steps, one list of points per run.
type PerRun = Vec<Vec<(u64, f64)>>;

/// A quantity's median and interquartile band across runs.
type MedianAndBand = (Vec<(f64, f64)>, Vec<(f64, f64, f64)>);

/// What the learning curve draws of each run.
struct RunSeries {
    /// The training return, the trailing mean of the last [`SMOOTHING`] episodes.
    smoothed_return: PerRun,
    raw_return: PerRun,
    evaluation: PerRun,
    epsilon: PerRun,
    loss: PerRun,
}

impl RunSeries {
    fn of(runs: &[History]) -> RunSeries {
        let each =
            |f: &dyn Fn(&History) -> Vec<(u64, f64)>| -> PerRun { runs.iter().map(f).collect() };
        let per_episode =
            |f: &dyn Fn(&crate::learners::dqn::history::EpisodePoint) -> Option<f64>| {
                each(&|r| {
                    r.episodes
                        .iter()
                        .filter_map(|e| f(e).map(|v| (e.env_steps, v)))
                        .collect()
                })
            };
        RunSeries {
            smoothed_return: each(&|r| {
                let returns: Vec<f64> = r.episodes.iter().map(|e| e.episode_return).collect();
                r.episodes
                    .iter()
                    .enumerate()
                    .map(|(i, e)| {
                        let w = &returns[i.saturating_sub(SMOOTHING - 1)..=i];
                        (e.env_steps, w.iter().sum::<f64>() / w.len() as f64)
                    })
                    .collect()
            }),
            raw_return: per_episode(&|e| Some(e.episode_return)),
            evaluation: each(&|r| r.evaluations.clone()),
            epsilon: per_episode(&|e| Some(e.epsilon)),
            loss: per_episode(&|e| e.loss),
        }
    }
}

/// How several runs' values at one step are summarised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Across {
    /// Their median and interquartile range.
    #[default]
    MedianIqr,
    /// Their interquartile mean with its 95% stratified bootstrap interval ([`BAND_REPS`]
    /// repetitions at each step): rliable's sample-efficiency curve.
    Iqm,
}

/// Bootstrap repetitions of each step's IQM interval (as rliable's performance profiles).
pub const BAND_REPS: usize = 2_000;

/// How the runs' curves become lines: one run as it is, several as their summary ([`Across`])
/// at each of [`RUN_GRID`] steps, over the runs still training there, for as long as at least
/// half of them are.
struct Spread {
    /// Each run's last environment step.
    lasts: Vec<u64>,
    /// The x axis's end: one run's whole length, or as far as at least half of several go.
    x_max: f64,
    across: Across,
}

impl Spread {
    fn of(runs: &[History], across: Across) -> Spread {
        let lasts: Vec<u64> = runs.iter().map(History::last_step).collect();
        let mut down = lasts.clone();
        down.sort_unstable_by(|a, b| b.cmp(a));
        let x_max = down[runs.len().div_ceil(2) - 1].max(1) as f64;
        Spread {
            lasts,
            x_max,
            across,
        }
    }

    /// The centre and band of the runs' values at one step.
    fn summary(&self, values: &[f64]) -> Option<(f64, f64, f64)> {
        match self.across {
            Across::MedianIqr => Quartiles::of(values).map(|q| (q.median, q.q1, q.q3)),
            Across::Iqm => {
                let scores = Scores::single_task(values).ok()?;
                let bootstrap = Bootstrap {
                    reps: BAND_REPS,
                    ..Bootstrap::default()
                };
                let i = bootstrap.aggregates(&scores, &[Aggregate::Iqm])[0];
                Some((i.estimate, i.low, i.high))
            }
        }
    }

    fn one(&self) -> bool {
        self.lasts.len() == 1
    }

    fn median_and_band(&self, c: &[Vec<(u64, f64)>]) -> MedianAndBand {
        let mut median = Vec::new();
        let mut band = Vec::new();
        for g in 0..=RUN_GRID {
            let step = (self.x_max * g as f64 / RUN_GRID as f64).round() as u64;
            let going = self.lasts.iter().filter(|&&l| l >= step).count();
            if 2 * going < self.lasts.len() {
                break;
            }
            let values: Vec<f64> = c
                .iter()
                .zip(&self.lasts)
                .filter(|(_, l)| **l >= step)
                .filter_map(|(points, _)| at_step(points, step))
                .collect();
            if let Some((centre, low, high)) = self.summary(&values) {
                median.push((step as f64, centre));
                band.push((step as f64, low, high));
            }
        }
        (median, band)
    }

    /// The series of one quantity: its line, or its band and median line.
    fn series(&self, c: &[Vec<(u64, f64)>], label: &str, color: RGBColor) -> Vec<Series> {
        if self.one() {
            return vec![Series::Line {
                label: label.into(),
                color,
                width: 2,
                points: c[0].iter().map(|&(s, v)| (s as f64, v)).collect(),
            }];
        }
        let (median, band) = self.median_and_band(c);
        let (centre, spread) = match self.across {
            Across::MedianIqr => ("median", "interquartile range"),
            Across::Iqm => ("IQM", "95% interval of the IQM"),
        };
        vec![
            Series::Band {
                label: format!("{label}: {spread}"),
                color,
                points: band,
            },
            Series::Line {
                label: format!("{label}: {centre}"),
                color,
                width: 2,
                points: median,
            },
        ]
    }
}

/// The learning curve of training runs (one, or a `--seeds` folder's): the training episode
/// return and the greedy evaluation mean, exploration's epsilon, and the loss, each against
/// environment steps on its own axes. Several runs are drawn as their median and interquartile
/// band, or their IQM and its interval, as `across` says ([`Spread`]); each run's training
/// return is first the trailing mean of its last [`SMOOTHING`] episodes.
pub fn run_curves(
    path: &Path,
    runs: &[History],
    title: &str,
    across: Across,
) -> Result<(), PlotError> {
    if runs.iter().all(|r| r.episodes.is_empty()) {
        return Err(PlotError::Empty {
            path: path.to_path_buf(),
            reason: "no run has a finished episode".into(),
        });
    }
    let spread = Spread::of(runs, across);
    let c = RunSeries::of(runs);
    let mut returns = Vec::new();
    let smoothed = if spread.one() {
        returns.push(Series::Line {
            label: "training episode return".into(),
            color: RGBColor(190, 190, 190),
            width: 1,
            points: c.raw_return[0]
                .iter()
                .map(|&(s, v)| (s as f64, v))
                .collect(),
        });
        format!("training return, mean of {SMOOTHING} episodes")
    } else {
        format!("training return (mean of {SMOOTHING})")
    };
    returns.extend(spread.series(&c.smoothed_return, &smoothed, PALETTE[0]));
    returns.extend(spread.series(&c.evaluation, "greedy evaluation mean", PALETTE[1]));
    let positive_loss = c.loss.iter().flatten().all(|p| p.1 > 0.0);
    let panels = [
        Panel {
            caption: if spread.one() {
                title.to_string()
            } else {
                format!("{title} ({} runs)", runs.len())
            },
            x_desc: "environment steps".into(),
            y_desc: "return".into(),
            series: returns,
            log_y: false,
            legend: SeriesLabelPosition::UpperLeft,
        },
        Panel {
            caption: "exploration".into(),
            x_desc: "environment steps".into(),
            y_desc: "epsilon".into(),
            series: spread.series(&c.epsilon, "epsilon", PALETTE[2]),
            log_y: false,
            legend: SeriesLabelPosition::UpperRight,
        },
        Panel {
            caption: "training loss".into(),
            x_desc: "environment steps".into(),
            y_desc: if positive_loss {
                "mean loss per episode (log)".into()
            } else {
                "mean loss per episode".into()
            },
            series: spread.series(&c.loss, "loss", PALETTE[3]),
            log_y: positive_loss && c.loss.iter().any(|l| !l.is_empty()),
            legend: SeriesLabelPosition::LowerRight,
        },
    ];
    let x_max = spread.x_max;
    write_plot!(path, (760, 900), |root| {
        root.fill(&WHITE)?;
        let (top, rest) = root.split_vertically(420);
        let (middle, bottom) = rest.split_vertically(240);
        for (area, panel) in [&top, &middle, &bottom].into_iter().zip(&panels) {
            draw_panel(area, panel, (0.0, x_max))?;
        }
        root.present()?;
        Ok(())
    })
}

/// What a policy map draws: two observed values on the axes, the rest held fixed.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyMap {
    /// Observation index on the x axis and its range.
    pub x: (usize, f64, f64),
    /// Observation index on the y axis and its range.
    pub y: (usize, f64, f64),
    /// The observation the other values are held at.
    pub reference: Vec<f64>,
}

impl PolicyMap {
    /// Observed values `x` and `y` over their plausible ranges, the rest at the reference.
    pub fn of(task: &Task, x: usize, y: usize) -> PolicyMap {
        let r = task.obs_ranges();
        PolicyMap {
            x: (x, r[x].0, r[x].1),
            y: (y, r[y].0, r[y].1),
            reference: task.reference_obs().to_vec(),
        }
    }
}

/// A policy's greedy actions on a `cells` x `cells` grid over the map's two values (x along each
/// row, y row by row from the bottom), cell centres sampled.
pub fn policy_grid(policy: &mut dyn Policy, map: &PolicyMap, cells: usize) -> Vec<usize> {
    let centre = |i: usize, lo: f64, hi: f64| lo + (i as f64 + 0.5) * (hi - lo) / cells as f64;
    let width = map.reference.len();
    let mut observations = Vec::with_capacity(width * cells * cells);
    for j in 0..cells {
        for i in 0..cells {
            let mut obs: Vec<f32> = map.reference.iter().map(|&v| v as f32).collect();
            obs[map.x.0] = centre(i, map.x.1, map.x.2) as f32;
            obs[map.y.0] = centre(j, map.y.1, map.y.2) as f32;
            observations.extend_from_slice(&obs);
        }
    }
    let mut actions = vec![0; cells * cells];
    policy.act_batch(&observations, &mut actions);
    actions
}

/// A row's runs of equal actions as `(first cell, cells, action)`.
fn runs(row: &[usize]) -> Vec<(usize, usize, usize)> {
    let mut out: Vec<(usize, usize, usize)> = Vec::new();
    for (i, &a) in row.iter().enumerate() {
        match out.last_mut() {
            Some((_, len, last)) if *last == a => *len += 1,
            _ => out.push((i, 1, a)),
        }
    }
    out
}

/// The policy of [`policy_grid`] on `task` drawn as a map, one rectangle per run of equal cells.
pub fn policy_heatmap(
    path: &Path,
    policy: &mut dyn Policy,
    task: &Task,
    map: &PolicyMap,
    title: &str,
    cells: usize,
) -> Result<(), PlotError> {
    let cells = cells.max(2);
    let actions = policy_grid(policy, map, cells);
    let names = task.obs_names();
    let (xi, x0, x1) = map.x;
    let (yi, y0, y1) = map.y;
    let held: Vec<String> = map
        .reference
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != xi && *i != yi)
        .map(|(i, v)| format!("{} = {v}", names[i]))
        .collect();
    write_plot!(path, (640, 540), |root| {
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(52)
            .y_label_area_size(60)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(format!("{}   (held: {})", names[xi], held.join(", ")))
            .y_desc(names[yi])
            .draw()?;
        let (dx, dy) = ((x1 - x0) / cells as f64, (y1 - y0) / cells as f64);
        let colour = |a: usize| PALETTE[a % PALETTE.len()];
        for (j, row) in actions.chunks_exact(cells).enumerate() {
            let ya = y0 + j as f64 * dy;
            chart.draw_series(runs(row).into_iter().map(|(i, len, a)| {
                let xa = x0 + i as f64 * dx;
                Rectangle::new(
                    [(xa, ya), (xa + len as f64 * dx, ya + dy)],
                    colour(a).filled(),
                )
            }))?;
        }
        for (a, name) in task.action_names().iter().enumerate() {
            let c = colour(a);
            chart
                .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())?
                .label(*name)
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], c.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.9))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
        Ok(())
    })
}

/// Width of the animation in pixels; the height follows the task's view.
pub const ANIMATION_WIDTH: u32 = 480;

/// The animation's size for a view: the width fixed, the height to scale (160 to 480).
pub fn animation_size(view: [f64; 4]) -> (u32, u32) {
    let [x0, x1, y0, y1] = view;
    let h = (f64::from(ANIMATION_WIDTH) * (y1 - y0) / (x1 - x0)).round() as u32;
    (ANIMATION_WIDTH, h.clamp(160, 480) + 24)
}

/// Writes an episode as an animated GIF: the task's sketch at each frame, a red arrow for each
/// push, `caption` (the task and its disturbance, say) and the step count as text, and a bar
/// along the bottom filling with the steps. Every `every`-th state is a frame, shown for
/// `every` steps' worth of simulated time, so the animation plays in real time.
pub fn episode_gif(
    path: &Path,
    trajectory: &Trajectory,
    every: usize,
    caption: &str,
) -> Result<(), PlotError> {
    check_folder(path)?;
    register_fonts();
    let task = trajectory.task;
    let every = every.max(1);
    let delay_ms = (every as f64 * task.seconds_per_step() * 1000.0).round() as u32;
    let size = animation_size(task.sketch(&trajectory.states[0]).view);
    let tmp = path.with_extension(format!("gif.tmp-{}", std::process::id()));
    let draw_err = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let result = (|| -> Result<(), PlotError> {
        let root = BitMapBackend::gif(&tmp, size, delay_ms.max(10))
            .map_err(|e| draw_err(&e))?
            .into_drawing_area();
        let last = trajectory.states.len() - 1;
        let mut frames: Vec<usize> = (0..=last).step_by(every).collect();
        if frames.last() != Some(&last) {
            frames.push(last);
        }
        let limit = task
            .max_episode_steps()
            .map_or(trajectory.actions.len().max(1), |l| l as usize);
        let mut previous = 0;
        for k in frames {
            // The latest push among the steps since the previous frame, if any.
            let push = trajectory.pushes[previous.min(k)..k]
                .iter()
                .rev()
                .copied()
                .find(|p| *p != 0.0);
            previous = k;
            let sketch = task.sketch(&trajectory.states[k]);
            let frame = Frame {
                caption,
                step: k,
                limit,
                push,
            };
            draw_frame(&root, size, &sketch, &frame).map_err(|e| draw_err(&e))?;
            root.present().map_err(|e| draw_err(&e))?;
        }
        Ok(())
    })();
    match result {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|source| {
            let _ = std::fs::remove_file(&tmp);
            PlotError::Write(WriteError {
                path: path.to_path_buf(),
                source,
            })
        }),
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(e)
        }
    }
}

/// One picture of a task's state, as [`episode_gif`] draws its frames: `(width, height,
/// pixels)` with the pixels row-major RGB, 3 bytes each (a Gymnasium `rgb_array` frame).
/// `step` of the step limit (or of `step` where there is none) fills the bottom bar.
pub fn frame_rgb(
    task: &Task,
    state: &[f64],
    step: usize,
    caption: &str,
) -> Result<(u32, u32, Vec<u8>), PlotError> {
    register_fonts();
    let sketch = task.sketch(state);
    let size = animation_size(sketch.view);
    let limit = task.max_episode_steps().map_or(step.max(1), |l| l as usize);
    let frame = Frame {
        caption,
        step,
        limit,
        push: None,
    };
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        let drawing = |message: String| PlotError::Frame {
            task: task.name(),
            message,
        };
        draw_frame(&root, size, &sketch, &frame).map_err(|e| drawing(e.to_string()))?;
        root.present().map_err(|e| drawing(e.to_string()))?;
    }
    Ok((size.0, size.1, rgb))
}

/// What one frame of [`episode_gif`] shows besides the sketch.
struct Frame<'a> {
    caption: &'a str,
    step: usize,
    /// The step limit (or the episode's length where there is none).
    limit: usize,
    /// The latest push since the previous frame, if any.
    push: Option<f64>,
}

/// One frame of [`episode_gif`]: the sketch, a push arrow, the caption and step count, and the
/// step bar.
fn draw_frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    (w, h): (u32, u32),
    sketch: &Sketch,
    frame: &Frame,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let push = frame.push;
    let progress = (frame.step as f64 / frame.limit as f64).min(1.0);
    let (w, h) = (w as i32, h as i32);
    let picture_h = h - 24;
    let [x0, x1, y0, y1] = sketch.view;
    let scale = (f64::from(w) / (x1 - x0)).min(f64::from(picture_h) / (y1 - y0));
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let px = |(x, y): (f64, f64)| {
        (
            w / 2 + ((x - cx) * scale).round() as i32,
            picture_h / 2 - ((y - cy) * scale).round() as i32,
        )
    };
    root.fill(&WHITE)?;
    for kind in [LineKind::Ground, LineKind::Marker, LineKind::Body] {
        let style = match kind {
            LineKind::Ground => BLACK.stroke_width(2),
            LineKind::Marker => RED.stroke_width(3),
            LineKind::Body => PALETTE[1].stroke_width(8),
        };
        for line in sketch.lines.iter().filter(|l| l.kind == kind) {
            root.draw(&PathElement::new(
                line.points.iter().map(|&p| px(p)).collect::<Vec<_>>(),
                style,
            ))?;
        }
    }
    for &[bx0, bx1, by0, by1] in &sketch.boxes {
        root.draw(&Rectangle::new(
            [px((bx0, by1)), px((bx1, by0))],
            PALETTE[0].filled(),
        ))?;
    }
    for &p in &sketch.dots {
        root.draw(&Circle::new(px(p), 5, BLACK.filled()))?;
    }
    if let (Some(push), Some(&[bx0, bx1, by0, by1])) = (push, sketch.boxes.first()) {
        let dir = push.signum() as i32;
        let (left, right) = (px((bx0, by0)).0, px((bx1, by0)).0);
        let y = (px((bx0, by0)).1 + px((bx0, by1)).1) / 2;
        let to = if dir > 0 { left - 4 } else { right + 4 };
        let from = to - dir * 36;
        root.draw(&PathElement::new(
            vec![(from, y), (to, y)],
            RED.stroke_width(4),
        ))?;
        root.draw(&Polygon::new(
            vec![(to, y), (to - dir * 10, y - 7), (to - dir * 10, y + 7)],
            RED.filled(),
        ))?;
    }
    let text = ("sans-serif", 14).into_font().color(&BLACK);
    root.draw(&Text::new(frame.caption.to_string(), (10, 6), text.clone()))?;
    let count = format!("step {} of {}", frame.step, frame.limit);
    let (tw, _) = root.estimate_text_size(&count, &text)?;
    root.draw(&Text::new(count, (w - 10 - tw as i32, 6), text))?;
    // The step count as a bar too: full at the step limit.
    let bar = h - 16;
    root.draw(&Rectangle::new(
        [(10, bar), (w - 10, bar + 8)],
        RGBColor(220, 220, 220).filled(),
    ))?;
    root.draw(&Rectangle::new(
        [
            (10, bar),
            (10 + (f64::from(w - 20) * progress).round() as i32, bar + 8),
        ],
        PALETTE[2].filled(),
    ))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_rgb_frame_draws_the_state_of_every_task() {
        for task in Task::all_defaults() {
            let mut env = crate::tasks::Env::new(&task, 3);
            let (w, h, first) = frame_rgb(&task, &env.state(), 0, task.name()).unwrap();
            assert_eq!(first.len(), w as usize * h as usize * 3);
            assert!(
                first.iter().any(|&b| b < 100),
                "{} draws nothing",
                task.name()
            );
            for _ in 0..5 {
                env.step(0).unwrap();
            }
            let (_, _, later) = frame_rgb(&task, &env.state(), 5, task.name()).unwrap();
            assert_ne!(
                first,
                later,
                "{}'s frame does not follow its state",
                task.name()
            );
        }
    }

    #[test]
    fn the_band_follows_the_runs_still_training() {
        let runs = vec![vec![10.0; 30], vec![20.0; 30], vec![30.0; 12]];
        let b = band(&runs);
        assert_eq!(b.len(), 30, "two of three runs go on to 30 episodes");
        assert_eq!(b[0], (20.0, 15.0, 25.0));
        assert_eq!(b[20], (15.0, 12.5, 17.5));
        let short = vec![vec![1.0; 5], vec![1.0; 1], vec![1.0; 1]];
        assert_eq!(band(&short).len(), 1);
    }

    #[test]
    fn smoothing_is_a_trailing_mean() {
        let b = band(&[vec![0.0, 10.0, 20.0]]);
        assert_eq!(b.iter().map(|x| x.0).collect::<Vec<_>>(), [0.0, 5.0, 10.0]);
    }

    struct Lean;
    impl Policy for Lean {
        fn act_batch(&mut self, obs: &[f32], actions: &mut [usize]) {
            for (row, a) in obs.chunks_exact(4).zip(actions.iter_mut()) {
                *a = usize::from(row[2] + 0.1 * row[3] > 0.0);
            }
        }
    }

    #[test]
    fn the_policy_grid_samples_x_along_rows_and_y_up_columns() {
        let task = Task::default();
        let (x, y) = task.plot_axes();
        let map = PolicyMap::of(&task, x, y);
        assert_eq!(
            (map.x.0, map.y.0),
            (2, 3),
            "CartPole draws theta against theta_dot"
        );
        let grid = policy_grid(&mut Lean, &map, 10);
        assert_eq!(grid.len(), 100);
        let (half, dots) = (map.x.2, map.y.2);
        for j in 0..10 {
            for i in 0..10 {
                let theta = -half + (i as f64 + 0.5) * 2.0 * half / 10.0;
                let theta_dot = -dots + (j as f64 + 0.5) * 2.0 * dots / 10.0;
                let want = usize::from(theta as f32 + 0.1 * theta_dot as f32 > 0.0);
                assert_eq!(grid[j * 10 + i], want, "cell ({i}, {j})");
            }
        }
        assert_eq!(grid[0], 0);
        assert_eq!(grid[99], 1);
    }

    #[test]
    fn a_step_function_holds_its_latest_value() {
        let points = [(10, 1.0), (20, 2.0), (20, 3.0), (40, 4.0)];
        assert_eq!(at_step(&points, 5), None);
        assert_eq!(at_step(&points, 10), Some(1.0));
        assert_eq!(at_step(&points, 25), Some(3.0));
        assert_eq!(at_step(&points, 400), Some(4.0));
    }

    #[test]
    fn runs_cover_a_row_exactly() {
        assert_eq!(runs(&[0, 0, 1, 1, 1, 2]), [(0, 2, 0), (2, 3, 1), (5, 1, 2)]);
        assert_eq!(runs(&[1]), [(0, 1, 1)]);
    }
}
