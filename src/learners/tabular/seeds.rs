//! Many seeds of one tabular config: each trained on the next free thread and saved as
//! `seed-N.json` in one folder (the layout `compare` writes), summarised as plain data.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use serde::Serialize;

use super::{QConfig, QConfigError, QTableFile, logs_folder, train, write_logs};
use crate::learners::logs::Logs;
use crate::stats::{Quartiles, SeedRange, parallel_map};
use crate::store::WriteError;

/// A multi-seed tabular run that could not start.
#[derive(Debug, thiserror::Error)]
pub enum QSeedsError {
    #[error(transparent)]
    Config(#[from] QConfigError),
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// One seed of a multi-seed tabular run.
#[derive(Debug, Clone, Serialize)]
pub struct QSeedRow {
    pub seed: u64,
    pub solved: bool,
    /// Episodes trained when the streak was reached (counting from 1), if it was.
    pub episodes_to_solve: Option<u64>,
    /// Environment steps of those episodes.
    pub env_steps: Option<u64>,
    /// Episodes and environment steps trained in all.
    pub episodes: u64,
    pub steps: u64,
    /// The largest Q-value at the end.
    pub best_q: f64,
    pub wall_seconds: f64,
    /// Stopped by the stop flag before it started.
    pub interrupted: bool,
    /// Why the seed has no table, if it has none.
    pub error: Option<String>,
    /// The return and length of every training episode (for learning curves; not printed).
    #[serde(skip)]
    pub episode_returns: Vec<f64>,
    #[serde(skip)]
    pub episode_lengths: Vec<u32>,
}

/// Many seeds of one tabular config.
#[derive(Debug, Clone, Serialize)]
pub struct QSeedsSummary {
    pub seeds: SeedRange,
    pub threads: usize,
    pub rows: Vec<QSeedRow>,
    pub solved: usize,
    pub share_solved: f64,
    /// Over the solved seeds.
    pub episodes_to_solve: Option<Quartiles>,
    pub env_steps: Option<Quartiles>,
    pub total_wall_seconds: f64,
}

/// Trains every seed on `threads` threads, writing seed `N`'s table to `out/seed-N.json` (and
/// the logs `logs` asks for to `out/seed-N/`).
/// Once `stop` is set, seeds not yet started are skipped (a seed's training takes milliseconds
/// to seconds, so one that started finishes). `on_done` sees every row as its seed ends.
pub fn train_seeds(
    config: &QConfig,
    seeds: SeedRange,
    threads: usize,
    out: &Path,
    logs: Logs,
    stop: Option<&AtomicBool>,
    on_done: &(dyn Fn(&QSeedRow) + Sync),
) -> Result<QSeedsSummary, QSeedsError> {
    config.validate()?;
    crate::store::create_dir_all(out)?;
    let start = Instant::now();
    let list: Vec<u64> = seeds.seeds().collect();
    let threads = threads.clamp(1, list.len().max(1));
    let rows = parallel_map(&list, threads, |&seed| {
        let row = if stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
            QSeedRow::without_table(seed, true, None)
        } else {
            train_one(config, seed, out, logs)
        };
        on_done(&row);
        row
    });
    let solved: Vec<&QSeedRow> = rows.iter().filter(|r| r.solved).collect();
    let quartiles = |f: &dyn Fn(&QSeedRow) -> Option<u64>| {
        Quartiles::of(
            &solved
                .iter()
                .filter_map(|r| f(r).map(|v| v as f64))
                .collect::<Vec<_>>(),
        )
    };
    Ok(QSeedsSummary {
        seeds,
        threads,
        solved: solved.len(),
        share_solved: solved.len() as f64 / rows.len().max(1) as f64,
        episodes_to_solve: quartiles(&|r| r.episodes_to_solve),
        env_steps: quartiles(&|r| r.env_steps),
        total_wall_seconds: start.elapsed().as_secs_f64(),
        rows,
    })
}

/// Trains and saves one seed.
fn train_one(config: &QConfig, seed: u64, out: &Path, logs: Logs) -> QSeedRow {
    let (table, result) = match train(config, seed, None, |_| {}) {
        Ok(trained) => trained,
        Err(e) => return QSeedRow::without_table(seed, false, Some(e.to_string())),
    };
    let path = out.join(format!("seed-{seed}.json"));
    let error = write_logs(&logs_folder(&path), logs, config, &result)
        .err()
        .map(|e| e.to_string());
    let file = QTableFile::new(seed, config.clone(), result, table);
    let error = error.or_else(|| file.save(&path).err().map(|e| e.to_string()));
    let r = file.result;
    QSeedRow {
        seed,
        solved: r.solved,
        episodes_to_solve: r.solved_after_episodes,
        env_steps: r.steps_to_solve(),
        episodes: r.episodes,
        steps: r.steps,
        best_q: r.best_q,
        wall_seconds: r.wall_seconds,
        interrupted: false,
        error,
        episode_returns: r.episode_returns,
        episode_lengths: r.episode_lengths,
    }
}

impl QSeedRow {
    fn without_table(seed: u64, interrupted: bool, error: Option<String>) -> QSeedRow {
        QSeedRow {
            seed,
            solved: false,
            episodes_to_solve: None,
            env_steps: None,
            episodes: 0,
            steps: 0,
            best_q: f64::NAN,
            wall_seconds: 0.0,
            interrupted,
            error,
            episode_returns: Vec::new(),
            episode_lengths: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_seed_is_its_single_run_and_a_stop_skips_the_rest() {
        let config = QConfig::default();
        let dir = tempfile::tempdir().unwrap();
        let seeds = SeedRange { start: 3, end: 6 };
        let summary =
            train_seeds(&config, seeds, 2, dir.path(), Logs::NONE, None, &|_| {}).unwrap();
        for row in &summary.rows {
            let (_, alone) = train(&config, row.seed, None, |_| {}).unwrap();
            assert_eq!(row.episodes, alone.episodes, "seed {}", row.seed);
            assert_eq!(row.episodes_to_solve, alone.solved_after_episodes);
            assert_eq!(row.episode_returns, alone.episode_returns);
            let file = QTableFile::load(&dir.path().join(format!("seed-{}.json", row.seed)));
            assert_eq!(file.unwrap().result.episodes, alone.episodes);
        }
        let stopped = AtomicBool::new(true);
        let other = tempfile::tempdir().unwrap();
        let summary = train_seeds(
            &config,
            seeds,
            2,
            other.path(),
            Logs::NONE,
            Some(&stopped),
            &|_| {},
        )
        .unwrap();
        assert!(summary.rows.iter().all(|r| r.interrupted && !r.solved));
        assert_eq!(std::fs::read_dir(other.path()).unwrap().count(), 0);
        // A folder that cannot be made is refused before any training.
        let file = dir.path().join("seed-3.json");
        assert!(
            train_seeds(
                &config,
                seeds,
                1,
                &file.join("x"),
                Logs::NONE,
                None,
                &|_| {}
            )
            .is_err()
        );
    }
}
