//! Plots drawn with plotters: learning curves, robustness curves, a policy heatmap (SVG), and an
//! animated GIF of one episode.
//!
//! SVGs are drawn into memory and written with [`write_atomic`], so a failed plot never leaves a
//! half-written file. Text in an SVG is left to the viewer's fonts; the GIF has no text at all
//! (its step count is a bar), so nothing here needs a font file. A PNG of a labelled plot would
//! need one, which is why plots are SVG only.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use crate::checkpoint::{CheckpointError, write_atomic};
use crate::env::{Action, Params};
use crate::eval::{Policy, Trajectory};
use crate::robustness;
use crate::sweep::Quartiles;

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
    #[error(transparent)]
    Write(#[from] CheckpointError),
    #[error("nothing to plot in '{path}': {reason}")]
    Empty { path: PathBuf, reason: String },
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

/// Draws into an SVG string with `draw` and writes it atomically to `path`.
fn write_svg(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(
        DrawingArea<SVGBackend, plotters::coord::Shift>,
    ) -> Result<(), Box<dyn std::error::Error + '_>>,
) -> Result<(), PlotError> {
    check_folder(path)?;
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
    write_svg(path, (width, 400), |root| {
        root.fill(&WHITE)?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (i, ((panel, band), area)) in panels.iter().zip(&bands).zip(&areas).enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let x_max = band.len().max(2) as f64;
            let y_max = band.iter().map(|b| b.2).fold(10.0, f64::max).max(10.0) * 1.05;
            let mut chart = ChartBuilder::on(area)
                .caption(
                    format!("{} ({} seeds)", panel.title, panel.runs.len()),
                    ("sans-serif", 18),
                )
                .margin(12)
                .x_label_area_size(38)
                .y_label_area_size(48)
                .build_cartesian_2d(0f64..x_max, 0f64..y_max)?;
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
    write_svg(path, (640, 420), |root| {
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
            .y_desc("episodes reaching the step limit (%)")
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

/// The range of theta_dot the policy heatmap covers (rad/s, either side of 0).
pub const HEATMAP_THETA_DOT: f64 = 2.0;

/// A policy's greedy actions on a `cells` x `cells` grid over theta (to the termination angle
/// either side, along each row) and theta_dot (within [`HEATMAP_THETA_DOT`], row by row from
/// the bottom), with the cart at rest in the middle (x = x_dot = 0); cell centres are sampled.
pub fn policy_grid(policy: &mut dyn Policy, params: &Params, cells: usize) -> Vec<Action> {
    let theta_max = params.theta_threshold_radians;
    let centre = |i: usize, half: f64| -half + (i as f64 + 0.5) * 2.0 * half / cells as f64;
    let mut observations = Vec::with_capacity(4 * cells * cells);
    for j in 0..cells {
        for i in 0..cells {
            let theta = centre(i, theta_max);
            let theta_dot = centre(j, HEATMAP_THETA_DOT);
            observations.extend_from_slice(&[0.0, 0.0, theta as f32, theta_dot as f32]);
        }
    }
    let mut actions = vec![Action::Left; cells * cells];
    policy.act_batch(&observations, &mut actions);
    actions
}

/// A row's runs of equal actions as `(first cell, cells, action)`.
fn runs(row: &[Action]) -> Vec<(usize, usize, Action)> {
    let mut out: Vec<(usize, usize, Action)> = Vec::new();
    for (i, &a) in row.iter().enumerate() {
        match out.last_mut() {
            Some((_, len, last)) if *last == a => *len += 1,
            _ => out.push((i, 1, a)),
        }
    }
    out
}

/// The policy of [`policy_grid`] drawn as a heatmap, one rectangle per run of equal cells.
pub fn policy_heatmap(
    path: &Path,
    policy: &mut dyn Policy,
    params: &Params,
    title: &str,
    cells: usize,
) -> Result<(), PlotError> {
    let cells = cells.max(2);
    let actions = policy_grid(policy, params, cells);
    let degrees = params.theta_threshold_radians.to_degrees();
    write_svg(path, (620, 520), |root| {
        root.fill(&WHITE)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(52)
            .build_cartesian_2d(-degrees..degrees, -HEATMAP_THETA_DOT..HEATMAP_THETA_DOT)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc("pole angle theta (degrees), cart at rest at x = 0")
            .y_desc("pole angular velocity theta_dot (rad/s)")
            .draw()?;
        let (dx, dy) = (
            2.0 * degrees / cells as f64,
            2.0 * HEATMAP_THETA_DOT / cells as f64,
        );
        let colour = |a: Action| match a {
            Action::Left => PALETTE[0],
            Action::Right => PALETTE[1],
        };
        for (j, row) in actions.chunks_exact(cells).enumerate() {
            let y0 = -HEATMAP_THETA_DOT + j as f64 * dy;
            chart.draw_series(runs(row).into_iter().map(|(i, len, a)| {
                let x0 = -degrees + i as f64 * dx;
                Rectangle::new(
                    [(x0, y0), (x0 + len as f64 * dx, y0 + dy)],
                    colour(a).filled(),
                )
            }))?;
        }
        for a in [Action::Left, Action::Right] {
            let c = colour(a);
            chart
                .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())?
                .label(match a {
                    Action::Left => "push left",
                    Action::Right => "push right",
                })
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

/// Width and height of the animation in pixels.
pub const ANIMATION_SIZE: (u32, u32) = (480, 220);

/// Writes an episode as an animated GIF: the track with its bounds, the cart, the pole, a red
/// arrow for each push, and a bar along the bottom filling with the step count. Every `every`-th
/// state is a frame, shown for `every * tau` seconds, so the animation plays in real time.
pub fn episode_gif(
    path: &Path,
    params: &Params,
    trajectory: &Trajectory,
    every: usize,
) -> Result<(), PlotError> {
    check_folder(path)?;
    let every = every.max(1);
    let delay_ms = (every as f64 * params.tau * 1000.0).round() as u32;
    let tmp = path.with_extension(format!("gif.tmp-{}", std::process::id()));
    let draw_err = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let result = (|| -> Result<(), PlotError> {
        let root = BitMapBackend::gif(&tmp, ANIMATION_SIZE, delay_ms)
            .map_err(|e| draw_err(&e))?
            .into_drawing_area();
        let last = trajectory.states.len() - 1;
        let mut frames: Vec<usize> = (0..=last).step_by(every).collect();
        if frames.last() != Some(&last) {
            frames.push(last);
        }
        let mut previous = 0;
        for k in frames {
            // The latest push among the steps since the previous frame, if any.
            let push = trajectory.pushes[previous.min(k)..k]
                .iter()
                .rev()
                .copied()
                .find(|p| *p != 0.0);
            previous = k;
            draw_frame(&root, params, trajectory, k, push).map_err(|e| draw_err(&e))?;
            root.present().map_err(|e| draw_err(&e))?;
        }
        Ok(())
    })();
    match result {
        Ok(()) => std::fs::rename(&tmp, path).map_err(|source| {
            let _ = std::fs::remove_file(&tmp);
            PlotError::Write(CheckpointError::Write {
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

/// One frame of [`episode_gif`]: the state after `k` steps.
fn draw_frame<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    params: &Params,
    trajectory: &Trajectory,
    k: usize,
    push: Option<f64>,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let (w, h) = (ANIMATION_SIZE.0 as i32, ANIMATION_SIZE.1 as i32);
    // Metres to pixels: the track's bounds with a margin fill the width.
    let scale = f64::from(w) / (2.0 * 1.15 * params.x_threshold);
    let px = |x: f64| w / 2 + (x * scale).round() as i32;
    let ground = h - 40;
    let [x, _, theta, _] = trajectory.states[k];
    root.fill(&WHITE)?;
    root.draw(&PathElement::new(
        vec![(0, ground), (w, ground)],
        BLACK.stroke_width(2),
    ))?;
    for bound in [-params.x_threshold, params.x_threshold] {
        root.draw(&PathElement::new(
            vec![(px(bound), ground - 30), (px(bound), ground + 8)],
            RED.stroke_width(3),
        ))?;
    }
    let (cart_w, cart_h) = (50, 26);
    let cx = px(x);
    let top = ground - cart_h - 6;
    root.draw(&Rectangle::new(
        [(cx - cart_w / 2, top), (cx + cart_w / 2, ground - 6)],
        PALETTE[0].filled(),
    ))?;
    for wheel in [cx - cart_w / 3, cx + cart_w / 3] {
        root.draw(&Circle::new((wheel, ground - 4), 5, BLACK.filled()))?;
    }
    let pole = 2.0 * params.length * scale;
    let tip = (
        cx + (pole * theta.sin()).round() as i32,
        top - (pole * theta.cos()).round() as i32,
    );
    root.draw(&PathElement::new(
        vec![(cx, top), tip],
        PALETTE[1].stroke_width(8),
    ))?;
    root.draw(&Circle::new((cx, top), 4, BLACK.filled()))?;
    if let Some(push) = push {
        let dir = push.signum() as i32;
        let y = ground - cart_h / 2 - 6;
        let to = cx - dir * (cart_w / 2 + 4);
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
    // The step count as a bar: full at the step limit.
    let limit = params
        .max_episode_steps
        .map_or(trajectory.actions.len().max(1), |l| l as usize);
    let filled = (k as f64 / limit as f64).min(1.0);
    let bar = h - 16;
    root.draw(&Rectangle::new(
        [(10, bar), (w - 10, bar + 8)],
        RGBColor(220, 220, 220).filled(),
    ))?;
    root.draw(&Rectangle::new(
        [
            (10, bar),
            (10 + (f64::from(w - 20) * filled).round() as i32, bar + 8),
        ],
        PALETTE[2].filled(),
    ))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
        fn act_batch(&mut self, obs: &[f32], actions: &mut [Action]) {
            for (row, a) in obs.chunks_exact(4).zip(actions.iter_mut()) {
                *a = if row[2] + 0.1 * row[3] > 0.0 {
                    Action::Right
                } else {
                    Action::Left
                };
            }
        }
    }

    #[test]
    fn the_policy_grid_samples_theta_along_rows_and_theta_dot_up_columns() {
        let p = Params::default();
        let grid = policy_grid(&mut Lean, &p, 10);
        assert_eq!(grid.len(), 100);
        let half = p.theta_threshold_radians;
        for j in 0..10 {
            for i in 0..10 {
                let theta = -half + (i as f64 + 0.5) * 2.0 * half / 10.0;
                let theta_dot = -HEATMAP_THETA_DOT + (j as f64 + 0.5) * 0.4;
                let want = if theta as f32 + 0.1 * theta_dot as f32 > 0.0 {
                    Action::Right
                } else {
                    Action::Left
                };
                assert_eq!(grid[j * 10 + i], want, "cell ({i}, {j})");
            }
        }
        // The bottom row (theta_dot = -1.8) pushes left until theta outweighs it.
        assert_eq!(grid[0], Action::Left);
        assert_eq!(grid[99], Action::Right);
    }

    #[test]
    fn runs_cover_a_row_exactly() {
        use Action::{Left as L, Right as R};
        assert_eq!(runs(&[L, L, R, R, R, L]), [(0, 2, L), (2, 3, R), (5, 1, L)]);
        assert_eq!(runs(&[R]), [(0, 1, R)]);
    }
}
