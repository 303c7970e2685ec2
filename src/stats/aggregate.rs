//! Aggregate performance over runs and tasks, as Agarwal et al., "Deep Reinforcement Learning at
//! the Edge of the Statistical Precipice" (NeurIPS 2021) define it and their library `rliable`
//! (1.2.0) computes it: the mean and median of per-task means, the interquartile mean (IQM: the
//! 25% trimmed mean of all runs and tasks pooled, as `scipy.stats.trim_mean(scores, 0.25,
//! axis=None)`), the optimality gap, the probability of improvement (the Mann-Whitney U
//! statistic normalised per task, averaged over tasks) and performance profiles (the share of
//! runs scoring above each threshold).
//!
//! Intervals come from the stratified bootstrap: every repetition resamples the runs of each task
//! with replacement, independently across tasks (and, for the probability of improvement,
//! independently for the two score sets), and an interval is the percentile interval of the
//! repetitions (NumPy's linear percentile, as `arch` takes it). Repetitions are drawn in fixed
//! chunks, each from its own generator derived from the seed, so an interval depends on the seed
//! and not on the threads it was computed on. `tests/rliable.rs` checks the point estimates
//! against `rliable` to 1e-12 and the intervals within Monte-Carlo error.

use serde::Serialize;

use super::parallel_map;
use crate::rng::{self, Rng};

/// Scores of `runs` runs on each of `tasks` tasks, `runs x tasks` row-major: run `n`'s score on
/// task `m` is `values[n * tasks + m]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Scores {
    values: Vec<f64>,
    runs: usize,
    tasks: usize,
}

/// Scores that cannot be aggregated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScoresError {
    #[error("scores need at least one run and one task")]
    Empty,
    #[error("{values} scores are not {runs} runs x {tasks} tasks")]
    Shape {
        values: usize,
        runs: usize,
        tasks: usize,
    },
    #[error("score {0} is not a finite number")]
    NotFinite(usize),
}

impl Scores {
    /// Scores from a row-major `runs x tasks` matrix.
    pub fn new(values: Vec<f64>, runs: usize, tasks: usize) -> Result<Scores, ScoresError> {
        if runs == 0 || tasks == 0 {
            return Err(ScoresError::Empty);
        }
        if values.len() != runs * tasks {
            return Err(ScoresError::Shape {
                values: values.len(),
                runs,
                tasks,
            });
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(ScoresError::NotFinite(i));
        }
        Ok(Scores {
            values,
            runs,
            tasks,
        })
    }

    /// One task's scores over runs.
    pub fn single_task(runs: &[f64]) -> Result<Scores, ScoresError> {
        Scores::new(runs.to_vec(), runs.len(), 1)
    }

    pub fn runs(&self) -> usize {
        self.runs
    }

    pub fn tasks(&self) -> usize {
        self.tasks
    }

    /// The scores, row-major `runs x tasks`.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    fn at(&self, run: usize, task: usize) -> f64 {
        self.values[run * self.tasks + task]
    }

    /// Each task's mean over runs.
    fn task_means(&self) -> Vec<f64> {
        (0..self.tasks)
            .map(|m| (0..self.runs).map(|n| self.at(n, m)).sum::<f64>() / self.runs as f64)
            .collect()
    }

    /// A stratified resample: each task's runs drawn with replacement, task by task.
    fn resample(&self, rng: &mut Rng, out: &mut Scores) {
        out.runs = self.runs;
        out.tasks = self.tasks;
        out.values.resize(self.values.len(), 0.0);
        for n in 0..self.runs {
            for m in 0..self.tasks {
                let pick = rng::below(rng, self.runs);
                out.values[n * self.tasks + m] = self.at(pick, m);
            }
        }
    }
}

/// An aggregate of scores over runs and tasks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "name")]
pub enum Aggregate {
    /// The mean of the per-task means.
    Mean,
    /// The median of the per-task means.
    Median,
    /// The interquartile mean of all scores pooled.
    Iqm,
    /// How far scores fall short of `gamma` on average (scores above it count as `gamma`).
    OptimalityGap { gamma: f64 },
}

impl Aggregate {
    /// Mean, median, IQM and the optimality gap at `gamma`: rliable's four aggregates.
    pub fn all(gamma: f64) -> [Aggregate; 4] {
        [
            Aggregate::Mean,
            Aggregate::Median,
            Aggregate::Iqm,
            Aggregate::OptimalityGap { gamma },
        ]
    }

    /// Its name, as rliable's plots title it.
    pub fn label(self) -> String {
        match self {
            Aggregate::Mean => "Mean".into(),
            Aggregate::Median => "Median".into(),
            Aggregate::Iqm => "IQM".into(),
            Aggregate::OptimalityGap { gamma } => format!("Optimality gap (at {gamma})"),
        }
    }

    /// Its value on `scores`.
    pub fn of(self, scores: &Scores) -> f64 {
        match self {
            Aggregate::Mean => mean(scores),
            Aggregate::Median => median(scores),
            Aggregate::Iqm => iqm(scores),
            Aggregate::OptimalityGap { gamma } => optimality_gap(scores, gamma),
        }
    }
}

/// The mean of the per-task means (`rliable.metrics.aggregate_mean`).
pub fn mean(scores: &Scores) -> f64 {
    let means = scores.task_means();
    means.iter().sum::<f64>() / means.len() as f64
}

/// The median of the per-task means (`rliable.metrics.aggregate_median`).
pub fn median(scores: &Scores) -> f64 {
    let mut means = scores.task_means();
    means.sort_by(f64::total_cmp);
    let k = means.len();
    if k % 2 == 1 {
        means[k / 2]
    } else {
        (means[k / 2 - 1] + means[k / 2]) / 2.0
    }
}

/// The 25% trimmed mean of all scores pooled (`rliable.metrics.aggregate_iqm`): the lowest and
/// highest `floor(n / 4)` of the `n` scores are left out.
pub fn iqm(scores: &Scores) -> f64 {
    let mut v = scores.values.clone();
    trimmed_mean(&mut v)
}

/// [`iqm`] of `v`, reordering it.
fn trimmed_mean(v: &mut [f64]) -> f64 {
    let n = v.len();
    let cut = n / 4;
    let (low, high) = (cut, n - cut);
    if cut > 0 {
        v.select_nth_unstable_by(low, f64::total_cmp);
        v[low..].select_nth_unstable_by(high - low - 1, f64::total_cmp);
    }
    v[low..high].iter().sum::<f64>() / (high - low) as f64
}

/// `gamma` less the mean of the scores clipped at `gamma`
/// (`rliable.metrics.aggregate_optimality_gap`).
pub fn optimality_gap(scores: &Scores, gamma: f64) -> f64 {
    gamma - scores.values.iter().map(|&v| v.min(gamma)).sum::<f64>() / scores.values.len() as f64
}

/// The probability that a run of X scores above a run of Y on a task, ties counting half, averaged
/// over the tasks (`rliable.metrics.probability_of_improvement`). X and Y need the same tasks and
/// may have different numbers of runs.
pub fn probability_of_improvement(x: &Scores, y: &Scores) -> f64 {
    assert_eq!(x.tasks, y.tasks, "X and Y are scored on the same tasks");
    let mut ys = Vec::with_capacity(y.runs);
    let mut total = 0.0;
    for m in 0..x.tasks {
        ys.clear();
        ys.extend((0..y.runs).map(|j| y.at(j, m)));
        ys.sort_by(f64::total_cmp);
        // For each run of X: the runs of Y below it, and those equal to it (counting half).
        let mut wins = 0usize;
        let mut ties = 0usize;
        for i in 0..x.runs {
            let xi = x.at(i, m);
            let below = ys.partition_point(|&v| v < xi);
            let not_above = ys.partition_point(|&v| v <= xi);
            wins += below;
            ties += not_above - below;
        }
        total += (wins as f64 + 0.5 * ties as f64) / (x.runs * y.runs) as f64;
    }
    total / x.tasks as f64
}

/// The share of all scores strictly above each threshold (rliable's score distributions).
pub fn performance_profile(scores: &Scores, thresholds: &[f64]) -> Vec<f64> {
    let n = scores.values.len() as f64;
    thresholds
        .iter()
        .map(|&t| scores.values.iter().filter(|&&v| v > t).count() as f64 / n)
        .collect()
}

/// A point estimate with its confidence interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Interval {
    pub estimate: f64,
    pub low: f64,
    pub high: f64,
}

/// How intervals are estimated: repetitions of the stratified bootstrap, the coverage, and the
/// seed they are drawn from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Bootstrap {
    pub reps: usize,
    /// Coverage of the interval, 0.95 for 95%.
    pub confidence: f64,
    pub seed: u64,
    pub threads: usize,
}

impl Default for Bootstrap {
    /// 50,000 repetitions for 95% intervals, as `rliable.library.get_interval_estimates`.
    fn default() -> Self {
        Bootstrap {
            reps: 50_000,
            confidence: 0.95,
            seed: 0,
            threads: super::available_threads(),
        }
    }
}

/// Repetitions drawn from one generator; the unit of reproducibility across threads.
const CHUNK: usize = 500;

/// What a bootstrap estimates, each a list of values.
#[derive(Debug, Clone, Copy)]
pub enum Estimate<'a> {
    /// The aggregates of one score set.
    Aggregates(&'a Scores, &'a [Aggregate]),
    /// The probability of improvement of X over Y, the two resampled independently.
    Improvement { x: &'a Scores, y: &'a Scores },
    /// The performance profile of one score set at the thresholds.
    Profile(&'a Scores, &'a [f64]),
}

impl Estimate<'_> {
    /// The values on the scores as they are.
    pub fn point(&self) -> Vec<f64> {
        match *self {
            Estimate::Aggregates(s, a) => a.iter().map(|a| a.of(s)).collect(),
            Estimate::Improvement { x, y } => vec![probability_of_improvement(x, y)],
            Estimate::Profile(s, t) => performance_profile(s, t),
        }
    }

    /// The values on one stratified resample, drawn from `rng`, using `buffers` for the
    /// resampled scores.
    fn draw(&self, rng: &mut Rng, buffers: &mut (Scores, Scores)) -> Vec<f64> {
        let (a, b) = buffers;
        match *self {
            Estimate::Aggregates(s, aggregates) => {
                s.resample(rng, a);
                aggregates.iter().map(|g| g.of(a)).collect()
            }
            Estimate::Improvement { x, y } => {
                x.resample(rng, a);
                y.resample(rng, b);
                vec![probability_of_improvement(a, b)]
            }
            Estimate::Profile(s, thresholds) => {
                s.resample(rng, a);
                performance_profile(a, thresholds)
            }
        }
    }
}

impl Bootstrap {
    /// The bootstrap distribution of `estimate`: its values on every repetition, in order.
    pub fn distribution(&self, estimate: &Estimate) -> Vec<Vec<f64>> {
        let chunks: Vec<usize> = (0..self.reps.div_ceil(CHUNK)).collect();
        parallel_map(&chunks, self.threads.max(1), |&k| {
            // A generator per chunk, derived from the seed and the chunk's place.
            let mut rng = rng::seeded(self.seed ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15));
            let empty = || Scores {
                values: Vec::new(),
                runs: 0,
                tasks: 0,
            };
            let mut buffers = (empty(), empty());
            let n = CHUNK.min(self.reps - k * CHUNK);
            (0..n)
                .map(|_| estimate.draw(&mut rng, &mut buffers))
                .collect::<Vec<_>>()
        })
        .into_iter()
        .flatten()
        .collect()
    }

    /// Each value of `estimate` with its percentile interval.
    pub fn intervals(&self, estimate: &Estimate) -> Vec<Interval> {
        let points = estimate.point();
        let reps = self.distribution(estimate);
        let alpha = (1.0 - self.confidence) / 2.0;
        (0..points.len())
            .map(|i| {
                let mut column: Vec<f64> = reps.iter().map(|r| r[i]).collect();
                column.sort_by(f64::total_cmp);
                Interval {
                    estimate: points[i],
                    low: percentile(&column, alpha),
                    high: percentile(&column, 1.0 - alpha),
                }
            })
            .collect()
    }

    /// The aggregates of `scores` with their intervals.
    pub fn aggregates(&self, scores: &Scores, aggregates: &[Aggregate]) -> Vec<Interval> {
        self.intervals(&Estimate::Aggregates(scores, aggregates))
    }

    /// The probability of improvement of X over Y with its interval.
    pub fn improvement(&self, x: &Scores, y: &Scores) -> Interval {
        self.intervals(&Estimate::Improvement { x, y })[0]
    }

    /// The performance profile of `scores` at `thresholds` with its band.
    pub fn profile(&self, scores: &Scores, thresholds: &[f64]) -> Vec<Interval> {
        self.intervals(&Estimate::Profile(scores, thresholds))
    }
}

/// The IQM of one task's runs with its 95% interval (50,000 repetitions, seed 0), or `None` for no
/// runs: what every multi-seed result prints beside its median and interquartile range.
pub fn iqm_interval(runs: &[f64]) -> Option<Interval> {
    let scores = Scores::single_task(runs).ok()?;
    Some(Bootstrap::default().aggregates(&scores, &[Aggregate::Iqm])[0])
}

/// The probability that a run of X beats a run of Y on one task, with its 95% interval
/// (50,000 repetitions, seed 0), or `None` when either has no runs.
pub fn improvement_interval(x: &[f64], y: &[f64]) -> Option<Interval> {
    let (x, y) = (Scores::single_task(x).ok()?, Scores::single_task(y).ok()?);
    Some(Bootstrap::default().improvement(&x, &y))
}

impl Interval {
    /// `estimate [low-high]` with `digits` decimals; `-` for none.
    pub fn show(i: Option<Interval>, digits: usize) -> String {
        i.map_or("-".to_string(), |i| {
            super::centre_and_range(i.estimate, i.low, i.high, digits)
        })
    }
}

/// The `q` quantile (0 to 1) of sorted values with linear interpolation, as `np.percentile`.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    let t = pos - lo as f64;
    let (a, b) = (sorted[lo], sorted[hi]);
    // NumPy's lerp: from the nearer end, so that the result is exact at both.
    if t >= 0.5 {
        b - (b - a) * (1.0 - t)
    } else {
        a + (b - a) * t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scores(runs: usize, tasks: usize, seed: u64) -> Scores {
        let mut rng = rng::seeded(seed);
        let values = (0..runs * tasks)
            .map(|_| rng::uniform(&mut rng, 0.0, 1.0))
            .collect();
        Scores::new(values, runs, tasks).unwrap()
    }

    #[test]
    fn the_iqm_lies_between_the_extremes_and_ignores_run_order() {
        for (runs, tasks) in [(1, 1), (3, 1), (10, 4), (7, 3)] {
            let s = scores(runs, tasks, 7);
            let v = iqm(&s);
            let lo = s.values.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = s.values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            assert!(lo <= v && v <= hi, "{v} outside [{lo}, {hi}]");
            let mut reversed = s.clone();
            for n in 0..runs {
                for m in 0..tasks {
                    reversed.values[n * tasks + m] = s.at(runs - 1 - n, m);
                }
            }
            for a in Aggregate::all(1.0) {
                assert!((a.of(&s) - a.of(&reversed)).abs() < 1e-12, "{a:?}");
            }
        }
    }

    #[test]
    fn x_improves_on_itself_with_probability_one_half() {
        let s = scores(9, 3, 1);
        assert_eq!(probability_of_improvement(&s, &s), 0.5);
        let better = Scores::new(s.values.iter().map(|v| v + 2.0).collect(), 9, 3).unwrap();
        assert_eq!(probability_of_improvement(&better, &s), 1.0);
        assert_eq!(probability_of_improvement(&s, &better), 0.0);
    }

    #[test]
    fn intervals_hold_their_estimate_and_depend_on_the_seed_not_the_threads() {
        let s = scores(20, 4, 3);
        let one = Bootstrap {
            reps: 2_000,
            confidence: 0.95,
            seed: 11,
            threads: 1,
        };
        let two = Bootstrap { threads: 2, ..one };
        let a = one.aggregates(&s, &Aggregate::all(1.0));
        assert_eq!(a, two.aggregates(&s, &Aggregate::all(1.0)));
        for i in &a {
            assert!(i.low <= i.estimate && i.estimate <= i.high, "{i:?}");
            assert!(i.low < i.high, "{i:?}");
        }
        let other = Bootstrap { seed: 12, ..one }.aggregates(&s, &Aggregate::all(1.0));
        assert_ne!(a, other);
        let p = one.improvement(&s, &scores(20, 4, 4));
        assert!(p.low <= p.estimate && p.estimate <= p.high, "{p:?}");
    }

    #[test]
    fn equal_runs_give_intervals_of_no_width() {
        let s = Scores::new(vec![3.0; 12], 4, 3).unwrap();
        let b = Bootstrap {
            reps: 100,
            ..Bootstrap::default()
        };
        for i in b.aggregates(&s, &Aggregate::all(1.0)) {
            assert_eq!((i.low, i.high), (i.estimate, i.estimate));
        }
    }

    #[test]
    fn bad_shapes_and_values_are_refused() {
        assert_eq!(Scores::new(vec![], 0, 1), Err(ScoresError::Empty));
        assert!(matches!(
            Scores::new(vec![1.0; 5], 2, 3),
            Err(ScoresError::Shape { .. })
        ));
        assert_eq!(
            Scores::new(vec![1.0, f64::NAN], 2, 1),
            Err(ScoresError::NotFinite(1))
        );
    }
}
