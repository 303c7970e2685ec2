//! Sweeps split into shards that run anywhere, with a scheduler doing the distribution: the
//! tasks of a Slurm job array, several machines sharing a folder, or one machine several times.
//!
//! `sweep FILE --shard K/N --results DIR` trains the K-th of N shares of the sweep's runs (one
//! run is one variant at one seed; run `i` in the table's order belongs to shard `i mod N + 1`,
//! so every shard gets a mix of variants). Each finished run is written at once, atomically, as
//! its own record `DIR/runs/VARIANT-SEED.json`, and runs already recorded are skipped, so a shard
//! that was killed or pre-empted is simply started again. `DIR/sweep.json` holds the sweep
//! itself (its head and every variant's full configuration, with a fingerprint of both); a
//! shard of another sweep, or of the same file with other seeds or other settings, is refused
//! there, and so is any record whose fingerprints are not the folder's. The report is built
//! from the folder alone by the same code as an unsharded sweep's.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::experiments::sweep::{
    self, RunOutcome, ShardLog, Sweep, SweepHead, SweepLogs, SweepReport, train_group,
};
use crate::learners::logs::Logs;
use crate::stats::parallel_map;
use crate::store::{WriteError, fnv1a64, write_atomic};

/// The `format` of a results folder's `sweep.json`.
pub const SWEEP_FORMAT: &str = "cartpole-rl/sweep";
/// The `format` of one run's record.
pub const RUN_FORMAT: &str = "cartpole-rl/sweep-run";
/// The `format` of a shard's log.
pub const SHARD_FORMAT: &str = "cartpole-rl/sweep-shard";
/// The version of the three layouts this build writes and reads.
pub const VERSION: u32 = 1;

/// The K-th of N shares of a sweep's runs, 1 <= K <= N.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// The whole sweep as one shard.
    pub const WHOLE: Shard = Shard { index: 1, count: 1 };

    /// Whether run `job` (its position in the table's order) is this shard's.
    pub fn owns(&self, job: usize) -> bool {
        job % self.count == self.index - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Text that is not a shard.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("'{0}' is not a shard; write K/N with 1 <= K <= N, e.g. 2/4")]
pub struct NotAShard(pub String);

impl std::str::FromStr for Shard {
    type Err = NotAShard;

    fn from_str(s: &str) -> Result<Shard, NotAShard> {
        let bad = || NotAShard(s.to_string());
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = k.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if index == 0 || count == 0 || index > count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
}

/// A results folder that cannot be used, or a record in it that cannot be trusted.
#[derive(Debug, thiserror::Error)]
pub enum ShardError {
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error("cannot read '{path}': {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "'{path}' is damaged: {reason}; delete it and run its shard again (it re-trains only what is not recorded)"
    )]
    Damaged { path: PathBuf, reason: String },
    #[error("'{path}' {reason}")]
    Foreign { path: PathBuf, reason: String },
    #[error(
        "'{dir}' holds no sweep.json, so it is not a sweep's results folder; give the folder that `cartpole sweep FILE --results DIR` wrote"
    )]
    NotResults { dir: PathBuf },
    #[error(
        "'{dir}' records {recorded} of the sweep's {total} runs (missing, first: {first}); run the shards again, they train only what is missing"
    )]
    Incomplete {
        dir: PathBuf,
        recorded: usize,
        total: usize,
        first: String,
    },
}

/// What a results folder's `sweep.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    format: String,
    version: u32,
    /// Fingerprint of `head` and `configs` together.
    fingerprint: String,
    /// The sweep file the first shard read (for people; not compared).
    file: String,
    head: SweepHead,
    /// Every variant's full configuration.
    configs: Vec<serde_json::Value>,
}

/// One finished run, as `runs/VARIANT-SEED.json` holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Record {
    format: String,
    version: u32,
    /// The sweep's fingerprint.
    sweep: String,
    /// The variant's label and the fingerprint of its full configuration.
    label: String,
    config: String,
    /// The shard that trained it, on which host.
    shard: String,
    host: String,
    /// Seconds since the Unix epoch when its population started training and when the run
    /// ended (a DQN variant's runs in a shard train together as populations).
    started: f64,
    finished: f64,
    outcome: RunOutcome,
}

/// A shard's log, `shards/K-of-N.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ShardFile {
    format: String,
    version: u32,
    sweep: String,
    log: ShardLog,
}

/// FNV-1a as 16 hex digits.
fn fingerprint(bytes: &[u8]) -> String {
    format!("{:016x}", fnv1a64(bytes))
}

fn json_fingerprint(value: &impl Serialize) -> String {
    fingerprint(&serde_json::to_vec(value).expect("plain data serializes"))
}

fn now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

impl Manifest {
    fn of(sweep: &Sweep, file: &Path) -> Manifest {
        let head = sweep.head();
        let configs: Vec<serde_json::Value> =
            sweep.variants.iter().map(|v| v.config.to_json()).collect();
        Manifest {
            format: SWEEP_FORMAT.to_string(),
            version: VERSION,
            fingerprint: json_fingerprint(&(&head, &configs)),
            file: file.display().to_string(),
            head,
            configs,
        }
    }

    /// The fingerprint of each variant's configuration, which every record of it carries.
    fn config_prints(&self) -> Vec<String> {
        self.configs.iter().map(json_fingerprint).collect()
    }
}

fn record_name(variant: usize, seed: u64) -> String {
    format!("{variant}-{seed}.json")
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path, format: &str) -> Result<T, ShardError> {
    let bytes = std::fs::read(path).map_err(|source| ShardError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let damaged = |reason: String| ShardError::Damaged {
        path: path.to_path_buf(),
        reason,
    };
    let value: serde_json::Value =
        serde_json::from_slice(&bytes).map_err(|e| damaged(format!("not JSON ({e})")))?;
    let found = value.get("format").and_then(|f| f.as_str());
    if found != Some(format) {
        return Err(ShardError::Foreign {
            path: path.to_path_buf(),
            reason: format!(
                "is not a {format} file (its format is {}); remove it from the results folder",
                found.map_or("missing".to_string(), |f| format!("'{f}'"))
            ),
        });
    }
    let version = value.get("version").and_then(|v| v.as_u64());
    if version != Some(u64::from(VERSION)) {
        return Err(ShardError::Foreign {
            path: path.to_path_buf(),
            reason: format!(
                "has version {}; this build reads version {VERSION}",
                version.map_or("missing".to_string(), |v| v.to_string())
            ),
        });
    }
    serde_json::from_value(value).map_err(|e| damaged(e.to_string()))
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<(), ShardError> {
    let mut text = serde_json::to_string_pretty(value).expect("plain data serializes");
    text.push('\n');
    Ok(write_atomic(path, text.as_bytes())?)
}

fn create_dir(path: &Path) -> Result<(), ShardError> {
    std::fs::create_dir_all(path).map_err(|source| {
        ShardError::Write(WriteError {
            path: path.to_path_buf(),
            source,
        })
    })
}

/// Checks a record against the folder's sweep: its fingerprints, label and place.
fn check_record(
    path: &Path,
    record: &Record,
    manifest: &Manifest,
    config_prints: &[String],
    variant: usize,
    seed: u64,
) -> Result<(), ShardError> {
    let foreign = |reason: String| ShardError::Foreign {
        path: path.to_path_buf(),
        reason,
    };
    if record.sweep != manifest.fingerprint {
        return Err(foreign(format!(
            "is a record of another sweep (fingerprint {}, this folder's is {}); remove it, or give each sweep its own results folder",
            record.sweep, manifest.fingerprint
        )));
    }
    let (o_variant, o_seed) = (record.outcome.variant, record.outcome.seed);
    if (o_variant, o_seed) != (variant, seed) {
        return Err(foreign(format!(
            "holds variant {o_variant} at seed {o_seed}, but its name says variant {variant} at seed {seed}; remove it"
        )));
    }
    let head = &manifest.head.variants[variant];
    if record.label != head.label || record.config != config_prints[variant] {
        return Err(foreign(format!(
            "was trained with another configuration than this sweep's variant {variant} ('{}'); remove it",
            head.label
        )));
    }
    Ok(())
}

/// Opens (or starts) a results folder for `sweep`, refusing one of another sweep.
fn open_results(sweep: &Sweep, file: &Path, dir: &Path) -> Result<Manifest, ShardError> {
    let manifest = Manifest::of(sweep, file);
    let path = dir.join("sweep.json");
    // Another shard starting at the same time may have made runs/ and shards/ already.
    let foreign =
        |name: &str| !["runs", "shards"].contains(&name) && !name.starts_with(".sweep.json.tmp");
    let holds_other = std::fs::read_dir(dir).is_ok_and(|entries| {
        entries
            .filter_map(|e| e.ok())
            .any(|e| foreign(&e.file_name().to_string_lossy()))
    });
    if !path.exists() && holds_other {
        return Err(ShardError::Foreign {
            path: dir.to_path_buf(),
            reason: "holds files but no sweep.json, so it is not a sweep's results folder; record the sweep in a new or empty folder".into(),
        });
    }
    if path.exists() {
        let found: Manifest = read_json(&path, SWEEP_FORMAT)?;
        if found.fingerprint != manifest.fingerprint {
            return Err(ShardError::Foreign {
                path,
                reason: format!(
                    "belongs to another sweep: '{}' from '{}' ({} variants, seeds {}..{}), fingerprint {}; this one is '{}' ({} variants, seeds {}..{}), fingerprint {}. Use a results folder per sweep",
                    found.head.title,
                    found.file,
                    found.head.variants.len(),
                    found.head.seeds.start,
                    found.head.seeds.end,
                    found.fingerprint,
                    manifest.head.title,
                    manifest.head.variants.len(),
                    manifest.head.seeds.start,
                    manifest.head.seeds.end,
                    manifest.fingerprint
                ),
            });
        }
        create_dir(&dir.join("runs"))?;
        create_dir(&dir.join("shards"))?;
        return Ok(found);
    }
    create_dir(&dir.join("runs"))?;
    create_dir(&dir.join("shards"))?;
    // Shards starting together may each write it; they write the same content.
    write_json(&path, &manifest)?;
    Ok(manifest)
}

/// What a shard did.
#[derive(Debug, Clone)]
pub struct ShardRun {
    pub log: ShardLog,
    /// Runs of the whole sweep recorded in the folder now, and all of them.
    pub recorded: usize,
    pub total: usize,
}

/// Trains `shard`'s runs of `sweep` that `dir` does not record yet, on `threads` threads,
/// recording each as it finishes; `on_run` sees each finished run. `file` is the sweep file's
/// path, kept in the folder for people.
pub fn run_shard(
    sweep: &Sweep,
    file: &Path,
    shard: Shard,
    dir: &Path,
    threads: usize,
    logs: Logs,
    on_run: impl Fn(&RunOutcome) + Sync,
) -> Result<ShardRun, ShardError> {
    let logs = (logs != Logs::NONE).then(|| SweepLogs {
        dir: dir.join("logs"),
        logs,
    });
    let started = now();
    let manifest = open_results(sweep, file, dir)?;
    let config_prints = manifest.config_prints();
    let host = crate::store::output::host_name();
    let jobs = sweep.jobs();
    let (todo, skipped) = pending(&jobs, shard, dir, &manifest, &config_prints)?;
    let groups = populations(sweep.variants.len(), &todo, threads);
    let written = parallel_map(&groups, threads, |(variant, seeds)| {
        let variant = *variant;
        let group_started = now();
        let results = std::sync::Mutex::new(Vec::new());
        train_group(
            variant,
            &sweep.variants[variant].config,
            seeds,
            logs.as_ref(),
            &sweep.score_on,
            &|outcome: &RunOutcome| {
                let record = Record {
                    format: RUN_FORMAT.to_string(),
                    version: VERSION,
                    sweep: manifest.fingerprint.clone(),
                    label: sweep.variants[variant].label.clone(),
                    config: config_prints[variant].clone(),
                    shard: shard.to_string(),
                    host: host.clone(),
                    started: group_started,
                    finished: now(),
                    outcome: outcome.clone(),
                };
                let path = dir.join("runs").join(record_name(variant, outcome.seed));
                let result = write_json(&path, &record);
                on_run(&record.outcome);
                results
                    .lock()
                    .expect("no writer panics holding it")
                    .push(result);
            },
        );
        let results = results.into_inner().expect("no writer panics holding it");
        // The population's span: its runs trained together.
        results
            .into_iter()
            .collect::<Result<Vec<()>, _>>()
            .map(|_| now() - group_started)
    });
    let mut training_seconds = 0.0;
    for result in written {
        training_seconds += result?;
    }
    let log = ShardLog {
        shard: shard.to_string(),
        host,
        threads,
        started,
        finished: now(),
        trained: todo.len(),
        skipped,
        training_seconds,
    };
    let shard_file = ShardFile {
        format: SHARD_FORMAT.to_string(),
        version: VERSION,
        sweep: manifest.fingerprint.clone(),
        log: log.clone(),
    };
    let name = format!("{}-of-{}.json", shard.index, shard.count);
    write_json(&dir.join("shards").join(name), &shard_file)?;
    let recorded = jobs
        .iter()
        .filter(|&&(v, s)| dir.join("runs").join(record_name(v, s)).exists())
        .count();
    Ok(ShardRun {
        log,
        recorded,
        total: jobs.len(),
    })
}

/// The shard's runs that `dir` does not record yet, and how many it records already (each
/// record checked against the folder's sweep).
fn pending(
    jobs: &[(usize, u64)],
    shard: Shard,
    dir: &Path,
    manifest: &Manifest,
    config_prints: &[String],
) -> Result<(Vec<(usize, u64)>, usize), ShardError> {
    let mut todo = Vec::new();
    let mut skipped = 0;
    for (i, &(variant, seed)) in jobs.iter().enumerate() {
        if !shard.owns(i) {
            continue;
        }
        let path = dir.join("runs").join(record_name(variant, seed));
        if path.exists() {
            let record: Record = read_json(&path, RUN_FORMAT)?;
            check_record(&path, &record, manifest, config_prints, variant, seed)?;
            skipped += 1;
        } else {
            todo.push((variant, seed));
        }
    }
    Ok((todo, skipped))
}

/// Each variant's runs as `threads` populations of consecutive seeds (a DQN variant's seeds
/// train together, a tabular variant's one after another).
fn populations(variants: usize, todo: &[(usize, u64)], threads: usize) -> Vec<(usize, Vec<u64>)> {
    let mut groups = Vec::new();
    for variant in 0..variants {
        let seeds: Vec<u64> = todo
            .iter()
            .filter(|(v, _)| *v == variant)
            .map(|&(_, s)| s)
            .collect();
        let parts = threads.clamp(1, seeds.len().max(1));
        for k in 0..parts {
            let part = seeds[k * seeds.len() / parts..(k + 1) * seeds.len() / parts].to_vec();
            if !part.is_empty() {
                groups.push((variant, part));
            }
        }
    }
    groups
}

/// Files of a folder of the results, temporary files of unfinished writes left out.
fn listed(dir: &Path) -> Result<Vec<PathBuf>, ShardError> {
    let read = |source| ShardError::Read {
        path: dir.to_path_buf(),
        source,
    };
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(read)? {
        let path = entry.map_err(read)?.path();
        let hidden = path
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with('.'));
        if !hidden {
            paths.push(path);
        }
    }
    paths.sort();
    Ok(paths)
}

/// The report of a results folder whose every run is recorded: the same table as the
/// unsharded sweep's, with the shards' times.
pub fn report(dir: &Path) -> Result<SweepReport, ShardError> {
    let manifest_path = dir.join("sweep.json");
    if !manifest_path.exists() {
        return Err(ShardError::NotResults {
            dir: dir.to_path_buf(),
        });
    }
    let manifest: Manifest = read_json(&manifest_path, SWEEP_FORMAT)?;
    let head = &manifest.head;
    if json_fingerprint(&(&manifest.head, &manifest.configs)) != manifest.fingerprint
        || manifest.configs.len() != head.variants.len()
    {
        return Err(ShardError::Damaged {
            path: manifest_path,
            reason: "its fingerprint does not match its contents".to_string(),
        });
    }
    let config_prints = manifest.config_prints();
    let mut expected: BTreeMap<String, (usize, u64)> = BTreeMap::new();
    for v in 0..head.variants.len() {
        for s in head.seeds.seeds() {
            expected.insert(record_name(v, s), (v, s));
        }
    }
    let mut found: BTreeMap<(usize, u64), Record> = BTreeMap::new();
    let runs_dir = dir.join("runs");
    let runs = if runs_dir.exists() {
        listed(&runs_dir)?
    } else {
        Vec::new()
    };
    for path in runs {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let Some(&(variant, seed)) = expected.get(&name) else {
            return Err(ShardError::Foreign {
                path,
                reason: format!(
                    "is not a run of this sweep ({} variants, seeds {}..{}); remove it",
                    head.variants.len(),
                    head.seeds.start,
                    head.seeds.end
                ),
            });
        };
        let record: Record = read_json(&path, RUN_FORMAT)?;
        check_record(&path, &record, &manifest, &config_prints, variant, seed)?;
        found.insert((variant, seed), record);
    }
    if found.len() < expected.len() {
        let (v, s) = expected
            .values()
            .copied()
            .filter(|k| !found.contains_key(k))
            .min()
            .expect("something is missing");
        return Err(ShardError::Incomplete {
            dir: dir.to_path_buf(),
            recorded: found.len(),
            total: expected.len(),
            first: format!("'{}' at seed {s}", head.variants[v].label),
        });
    }
    let mut logs = Vec::new();
    let shards_dir = dir.join("shards");
    if shards_dir.exists() {
        for path in listed(&shards_dir)? {
            let file: ShardFile = read_json(&path, SHARD_FORMAT)?;
            if file.sweep != manifest.fingerprint {
                return Err(ShardError::Foreign {
                    path,
                    reason: "is the log of a shard of another sweep; remove it".to_string(),
                });
            }
            logs.push(file.log);
        }
    }
    logs.sort_by_key(|l| {
        let (k, n) = l.shard.split_once('/').unwrap_or(("0", "0"));
        (
            n.parse::<usize>().unwrap_or(0),
            k.parse::<usize>().unwrap_or(0),
        )
    });
    let first = logs
        .iter()
        .map(|l| l.started)
        .chain(found.values().map(|r| r.started))
        .fold(f64::INFINITY, f64::min);
    let last = found
        .values()
        .map(|r| r.finished)
        .fold(f64::NEG_INFINITY, f64::max);
    let threads = logs.iter().map(|l| l.threads).max().unwrap_or(1);
    // BTreeMap order over (variant, seed) is the table's order.
    let runs = found.into_values().map(|r| r.outcome).collect();
    Ok(sweep::summarize(
        head,
        runs,
        threads,
        (last - first).max(0.0),
        Some(logs),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_split_the_runs_between_them() {
        let s: Shard = "2/4".parse().unwrap();
        assert_eq!(s, Shard { index: 2, count: 4 });
        assert_eq!(s.to_string(), "2/4");
        for bad in ["0/4", "5/4", "1/0", "2", "a/b", "1/2/3", ""] {
            let e = bad.parse::<Shard>().unwrap_err();
            assert!(e.to_string().contains("K/N"), "{bad}: {e}");
        }
        // Every run belongs to exactly one shard.
        for count in 1..6 {
            for job in 0..40 {
                let owners = (1..=count)
                    .filter(|&index| Shard { index, count }.owns(job))
                    .count();
                assert_eq!(owners, 1);
            }
        }
    }

    #[test]
    fn fingerprints_are_fnv1a() {
        // The published FNV-1a 64 test vectors.
        assert_eq!(fingerprint(b""), "cbf29ce484222325");
        assert_eq!(fingerprint(b"a"), "af63dc4c8601ec8c");
        assert_eq!(fingerprint(b"foobar"), "85944171f73967e8");
    }
}
