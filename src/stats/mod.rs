//! Small statistics and scheduling pieces shared by the learners and the experiments: seed
//! ranges, quartiles as NumPy computes them, a parallel job runner, and the aggregate
//! estimators over runs and tasks with their bootstrap intervals ([`aggregate`]).

pub mod aggregate;

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::{Deserialize, Serialize};

/// A half-open range of seeds, written `START..END` (or `N` for `0..N`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SeedRange {
    pub start: u64,
    pub end: u64,
}

impl SeedRange {
    /// The seeds in order.
    pub fn seeds(&self) -> impl Iterator<Item = u64> {
        self.start..self.end
    }

    /// How many seeds.
    pub fn len(&self) -> usize {
        (self.end - self.start) as usize
    }

    /// Whether the range holds no seed.
    pub fn is_empty(&self) -> bool {
        self.end <= self.start
    }
}

/// Text that is not a seed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SeedRangeError {
    #[error("'{0}' is not a seed range; write START..END (e.g. 0..30) or a count N")]
    Syntax(String),
    #[error("seed range '{0}' is empty; END must be greater than START")]
    Empty(String),
}

impl std::str::FromStr for SeedRange {
    type Err = SeedRangeError;
    fn from_str(s: &str) -> Result<SeedRange, SeedRangeError> {
        let bad = || SeedRangeError::Syntax(s.to_string());
        let (start, end) = match s.split_once("..") {
            Some((a, b)) => (
                a.trim().parse().map_err(|_| bad())?,
                b.trim().parse().map_err(|_| bad())?,
            ),
            None => (0, s.trim().parse().map_err(|_| bad())?),
        };
        if end <= start {
            return Err(SeedRangeError::Empty(s.to_string()));
        }
        Ok(SeedRange { start, end })
    }
}

/// Environment steps (or labels) to solve over every run that ran, an unsolved run (`None`)
/// counted at `budget`: their quartiles, and their IQM with its 95% interval, as every
/// multi-seed summary reports them.
pub fn to_solve(
    solved_at: impl IntoIterator<Item = Option<u64>>,
    budget: u64,
) -> (Option<Quartiles>, Option<aggregate::Interval>) {
    let steps: Vec<f64> = solved_at
        .into_iter()
        .map(|s| s.unwrap_or(budget) as f64)
        .collect();
    (Quartiles::of(&steps), aggregate::iqm_interval(&steps))
}

/// The threads this process may run on (1 where the system does not say): the default of every
/// `--threads`.
pub fn available_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `f` applied to every job on `threads` threads, each taking the next job as it finishes one;
/// the results come back in the jobs' order.
pub fn parallel_map<T: Sync, R: Send>(
    jobs: &[T],
    threads: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::with_capacity(jobs.len()));
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(job) = jobs.get(i) else { break };
                    let r = f(job);
                    results
                        .lock()
                        .expect("no thread panics holding the lock")
                        .push((i, r));
                }
            });
        }
    });
    let mut results = results
        .into_inner()
        .expect("no thread panics holding the lock");
    results.sort_by_key(|(i, _)| *i);
    results.into_iter().map(|(_, r)| r).collect()
}

/// `centre [low-high]` with `digits` decimals: how medians with their IQR and estimates with
/// their intervals are printed.
pub fn centre_and_range(centre: f64, low: f64, high: f64, digits: usize) -> String {
    format!("{centre:.digits$} [{low:.digits$}-{high:.digits$}]")
}

/// Median and quartiles with linear interpolation (NumPy's default percentile).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quartiles {
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
}

impl Quartiles {
    /// `median [q1-q3]` with `digits` decimals; `-` for none.
    pub fn iqr(q: Option<Quartiles>, digits: usize) -> String {
        q.map_or("-".to_string(), |q| {
            centre_and_range(q.median, q.q1, q.q3, digits)
        })
    }

    /// The quartiles of some values, or `None` when there are none.
    pub fn of(values: &[f64]) -> Option<Quartiles> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        Some(Quartiles {
            q1: aggregate::percentile(&v, 0.25),
            median: aggregate::percentile(&v, 0.5),
            q3: aggregate::percentile(&v, 0.75),
        })
    }
}

/// Mean and population standard deviation (NaN for no values).
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    if values.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The process's peak resident set size in bytes (`VmHWM` in `/proc/self/status`), where the
/// system reports it.
pub fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_ranges_parse_and_refuse() {
        assert_eq!(
            "0..30".parse::<SeedRange>().unwrap(),
            SeedRange { start: 0, end: 30 }
        );
        assert_eq!(
            "10".parse::<SeedRange>().unwrap(),
            SeedRange { start: 0, end: 10 }
        );
        assert!("5..5".parse::<SeedRange>().is_err());
        assert!(
            "a..b"
                .parse::<SeedRange>()
                .unwrap_err()
                .to_string()
                .contains("START..END")
        );
    }

    #[test]
    fn quartiles_interpolate_like_numpy() {
        // np.percentile([1, 2, 3, 4], [25, 50, 75]) = [1.75, 2.5, 3.25]
        let q = Quartiles::of(&[4.0, 1.0, 3.0, 2.0]).unwrap();
        assert_eq!((q.q1, q.median, q.q3), (1.75, 2.5, 3.25));
        assert!(Quartiles::of(&[]).is_none());
    }
}
