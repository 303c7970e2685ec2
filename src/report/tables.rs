//! Markdown tables of results, drawn from the plain data that the learners and experiments
//! return; the command line prints them.

use crate::eval::disturb::{Disturbance, PhysicsChange};
use crate::experiments::benchmark::{BenchmarkReport, Improvement};
use crate::experiments::compare::{CompareReport, LearnerSummary};
use crate::experiments::reality_gap::GapReport;
use crate::experiments::robustness::Report;
use crate::experiments::sweep::SweepReport;
use crate::learners::Learner;
use crate::learners::dqn::seeds::SeedsSummary;
use crate::learners::evolution::train::EvolutionSeeds;
use crate::learners::imitation::train::ImitationSeeds;
use crate::learners::policy_gradient::train::PgSeeds;
use crate::stats::Quartiles;
use crate::stats::aggregate::Interval;
use crate::tasks::Task;

/// A multi-seed table's solved cell: `yes`, `no`, or `error` for a seed that failed.
fn outcome(solved: bool, error: Option<&str>) -> &'static str {
    match (solved, error) {
        (true, _) => "yes",
        (false, Some(_)) => "error",
        (false, None) => "no",
    }
}

/// A line `seed N: why` for every seed that failed.
fn failures<'a>(rows: impl Iterator<Item = (u64, Option<&'a str>)>) -> String {
    rows.filter_map(|(seed, e)| e.map(|e| format!("seed {seed}: {e}\n")))
        .collect()
}

/// `train-dqn --seeds`: per-seed rows, then the share solved with medians and interquartile
/// ranges, and memory.
pub fn seeds(s: &SeedsSummary) -> String {
    let mut out = String::from(
        "| seed | solved | env steps | gradient steps | wall s | best eval mean |\n|---:|---|---:|---:|---:|---:|\n",
    );
    let opt = |v: Option<String>| v.unwrap_or_else(|| "-".into());
    for r in &s.rows {
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            r.seed,
            outcome(r.solved, r.error.as_deref()),
            opt(r.env_steps.map(|v| v.to_string())),
            opt(r.gradient_steps.map(|v| v.to_string())),
            opt(r.wall_seconds.map(|v| format!("{v:.2}"))),
            opt(r.best_mean.map(|v| format!("{v:.1}"))),
        ));
    }
    let iqr = Quartiles::iqr;
    out.push_str(&format!(
        "\nsolved {}/{} seeds; median [IQR] over solved seeds: env steps {}, gradient steps {}, wall s {}; {} threads, {:.1} s in all\n",
        s.solved,
        s.rows.len(),
        iqr(s.env_steps, 0),
        iqr(s.gradient_steps, 0),
        iqr(s.wall_seconds, 2),
        s.threads,
        s.total_wall_seconds
    ));
    out.push_str(&format!(
        "over every seed, median [IQR] and IQM [95% CI] (unsolved seeds counted at the budget, {} steps): env steps to solve {}, IQM {}; best evaluation mean {}, IQM {}\n",
        s.budget,
        iqr(s.env_steps_all, 0),
        Interval::show(s.env_steps_iqm, 0),
        iqr(s.best_eval, 1),
        Interval::show(s.best_eval_iqm, 1),
    ));
    if s.passed > 0 {
        out.push_str(&format!(
            "{} of {} seeds reached the threshold; median [IQR] at their first evaluation that did: env steps {}, wall s {}; share of their later evaluations still at or above it {}",
            s.passed,
            s.rows.len(),
            iqr(s.first_pass_env_steps, 0),
            iqr(s.first_pass_wall_seconds, 2),
            iqr(s.share_at_threshold, 2),
        ));
        if !s.stop_when_solved {
            out.push_str(&format!(
                "; at or above it at each of their last 10 evaluations: {} of {}",
                s.last_ten, s.passed,
            ));
        }
        out.push('\n');
    }
    out.push_str(&format!(
        "replay {:.1} MB per seed; peak memory {}\n",
        s.replay_bytes_per_seed as f64 / 1e6,
        s.peak_memory_bytes
            .map_or("not reported here".into(), |b| format!(
                "{:.1} MB",
                b as f64 / 1e6
            ))
    ));
    out.push_str(&failures(
        s.rows.iter().map(|r| (r.seed, r.error.as_deref())),
    ));
    out
}

/// `train-ga --seeds`: per-seed rows, then the share solved with medians, IQRs and IQMs.
pub fn evolution_seeds(s: &EvolutionSeeds) -> String {
    let rows: Vec<SeedLine> = s
        .rows
        .iter()
        .map(|r| SeedLine {
            seed: r.seed,
            solved: r.solved,
            error: r.error.as_deref(),
            env_steps: r.env_steps,
            count: r.generations,
            wall_seconds: r.wall_seconds,
            best_mean: r.best_mean,
        })
        .collect();
    learner_seeds(
        "generations",
        &rows,
        &SeedTotals {
            method: s.method,
            solved: s.solved,
            env_steps: s.env_steps,
            wall_seconds: s.wall_seconds,
            threads: s.threads,
            total_wall_seconds: s.total_wall_seconds,
            budget: s.budget,
            env_steps_all: s.env_steps_all,
            env_steps_iqm: s.env_steps_iqm,
            best_eval: s.best_eval,
            best_eval_iqm: s.best_eval_iqm,
        },
    )
}

/// `train-pg --seeds`: per-seed rows, then the share solved and the steps it took.
pub fn pg_seeds(s: &PgSeeds) -> String {
    let rows: Vec<SeedLine> = s
        .rows
        .iter()
        .map(|r| SeedLine {
            seed: r.seed,
            solved: r.solved,
            error: r.error.as_deref(),
            env_steps: r.env_steps,
            count: r.updates,
            wall_seconds: r.wall_seconds,
            best_mean: r.best_mean,
        })
        .collect();
    learner_seeds(
        "updates",
        &rows,
        &SeedTotals {
            method: s.method,
            solved: s.solved,
            env_steps: s.env_steps,
            wall_seconds: s.wall_seconds,
            threads: s.threads,
            total_wall_seconds: s.total_wall_seconds,
            budget: s.budget,
            env_steps_all: s.env_steps_all,
            env_steps_iqm: s.env_steps_iqm,
            best_eval: s.best_eval,
            best_eval_iqm: s.best_eval_iqm,
        },
    )
}

/// One seed's row of a network learner's multi-seed table.
struct SeedLine<'a> {
    seed: u64,
    solved: bool,
    error: Option<&'a str>,
    env_steps: Option<u64>,
    /// Generations or updates to solve.
    count: Option<u64>,
    wall_seconds: Option<f64>,
    best_mean: Option<f64>,
}

/// The summary lines under a network learner's multi-seed table.
struct SeedTotals {
    method: &'static str,
    solved: usize,
    env_steps: Option<Quartiles>,
    wall_seconds: Option<Quartiles>,
    threads: usize,
    total_wall_seconds: f64,
    budget: u64,
    env_steps_all: Option<Quartiles>,
    env_steps_iqm: Option<Interval>,
    best_eval: Option<Quartiles>,
    best_eval_iqm: Option<Interval>,
}

/// A network learner's multi-seed table, its count column named `count`.
fn learner_seeds(count: &str, rows: &[SeedLine], s: &SeedTotals) -> String {
    let mut out = format!(
        "| seed | solved | env steps | {count} | wall s | best eval mean |\n|---:|---|---:|---:|---:|---:|\n",
    );
    let opt = |v: Option<String>| v.unwrap_or_else(|| "-".into());
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} |\n",
            r.seed,
            outcome(r.solved, r.error),
            opt(r.env_steps.map(|v| v.to_string())),
            opt(r.count.map(|v| v.to_string())),
            opt(r.wall_seconds.map(|v| format!("{v:.2}"))),
            opt(r.best_mean.map(|v| format!("{v:.1}"))),
        ));
    }
    let iqr = Quartiles::iqr;
    out.push_str(&format!(
        "\n{}: solved {}/{} seeds; median [IQR] over solved seeds: env steps {}, wall s {}; {} threads, {:.1} s in all\n",
        s.method,
        s.solved,
        rows.len(),
        iqr(s.env_steps, 0),
        iqr(s.wall_seconds, 2),
        s.threads,
        s.total_wall_seconds
    ));
    out.push_str(&format!(
        "over every seed, median [IQR] and IQM [95% CI] (unsolved seeds counted at the budget, {} steps): env steps to solve {}, IQM {}; best evaluation mean {}, IQM {}\n",
        s.budget,
        iqr(s.env_steps_all, 0),
        Interval::show(s.env_steps_iqm, 0),
        iqr(s.best_eval, 1),
        Interval::show(s.best_eval_iqm, 1),
    ));
    out.push_str(&failures(rows.iter().map(|r| (r.seed, r.error))));
    out
}

/// `train-imitation --seeds`: per-seed rows, then the share solved and the expert labels it took.
pub fn imitation_seeds(s: &ImitationSeeds) -> String {
    let mut out = String::from(
        "| seed | solved | labels | wall s | best eval mean |\n|---:|---|---:|---:|---:|\n",
    );
    let opt = |v: Option<String>| v.unwrap_or_else(|| "-".into());
    for r in &s.rows {
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} |\n",
            r.seed,
            outcome(r.solved, r.error.as_deref()),
            opt(r.labels_to_solve.map(|v| v.to_string())),
            opt(r.wall_seconds.map(|v| format!("{v:.2}"))),
            opt(r.best_mean.map(|v| format!("{v:.1}"))),
        ));
    }
    let iqr = Quartiles::iqr;
    out.push_str(&format!(
        "\n{} from '{}' (its own evaluation mean {}): solved {}/{} seeds; expert labels to solve, median [IQR] over solved seeds {}; over every seed (unsolved at the budget, {} labels) {}, IQM {}; {} threads, {:.1} s in all\n",
        s.method,
        s.expert.display(),
        s.expert_eval_mean
            .map_or("-".to_string(), |m| format!("{m:.1}")),
        s.solved,
        s.rows.len(),
        iqr(s.labels, 0),
        s.budget,
        iqr(s.labels_all, 0),
        Interval::show(s.labels_iqm, 0),
        s.threads,
        s.total_wall_seconds
    ));
    out.push_str(&failures(
        s.rows.iter().map(|r| (r.seed, r.error.as_deref())),
    ));
    out
}

/// `reality-gap`: every arm on the simulation and on the physical model.
pub fn reality_gap(r: &GapReport) -> String {
    let mut out = format!(
        "reality gap: seeds {}..{}, every model evaluated on cartpole (the simulation) and on cartpole-physical over {} greedy episodes from seed {}\n\n",
        r.seeds.start, r.seeds.end, r.episodes, r.eval_seed
    );
    out.push_str("| arm | models | simulation return, IQM [95% CI] | physical return, IQM [95% CI] | physical episodes lasting to the limit | physical steps to solve there, median [IQR] | solved there |\n|---|---:|---:|---:|---:|---:|---:|\n");
    for a in &r.arms {
        let steps: Vec<f64> = a.physical_steps.iter().map(|&s| s as f64).collect();
        let (steps, solved) = if a.physical_steps.is_empty() {
            ("-".to_string(), "-".to_string())
        } else {
            (
                Quartiles::iqr(Quartiles::of(&steps), 0),
                format!("{}/{}", a.physical_solved, a.physical_steps.len()),
            )
        };
        out.push_str(&format!(
            "| {} | {} | {} | {} | {:.1}% | {} | {} |\n",
            a.arm,
            a.models,
            Interval::show(a.simulation_iqm, 1),
            Interval::show(a.physical_iqm, 1),
            100.0 * a.physical_success,
            steps,
            solved
        ));
    }
    out.push('\n');
    for a in &r.arms {
        out.push_str(&format!("- {}: {}\n", a.arm, a.what));
    }
    let ranges: Vec<String> = r
        .randomized
        .iter()
        .map(|(k, [lo, hi])| format!("{k} [{lo}, {hi}]"))
        .collect();
    out.push_str(&format!(
        "\nrandomised parameters: {}; fine-tuning and training from scratch on the physical model: {} steps each\n",
        ranges.join(", "),
        r.finetune_steps
    ));
    out.push_str(&format!(
        "probability that a fine-tuned model beats a plain one on the physical model [95% CI]: {}\nprobability that a randomised model beats a plain one on the physical model [95% CI]: {}\n",
        Interval::show(r.finetuned_beats_plain, 3),
        Interval::show(r.randomized_beats_plain, 3)
    ));
    for a in &r.arms {
        for e in &a.errors {
            out.push_str(&format!("{}: {e}\n", a.arm));
        }
    }
    out
}

/// `compare`: the report's comparison table with measured values.
pub fn compare(r: &CompareReport) -> String {
    let iqr = Quartiles::iqr;
    let mut out = format!(
        "{}: {} seeds ({}..{}), each trained model evaluated over {} greedy episodes from seed {}{}; {} threads, {:.1} s in all\n\n",
        r.env,
        r.seeds.len(),
        r.seeds.start,
        r.seeds.end,
        r.episodes,
        r.eval_seed,
        {
            let mut conditions = Vec::new();
            if r.disturbance != Disturbance::NONE
                && let Ok(task) = Task::named(&r.env)
            {
                conditions.push(r.disturbance.describe(&task));
            }
            if r.physics != PhysicsChange::default() {
                conditions.push(format!("physics changed: {}", r.physics.describe()));
            }
            if conditions.is_empty() {
                String::new()
            } else {
                format!(" under {}", conditions.join("; "))
            }
        },
        r.threads,
        r.wall_seconds
    );
    let names: Vec<&str> = r.learners.iter().map(|l| l.learner.as_str()).collect();
    out.push_str(&format!(
        "| | {} |\n|---|{}\n",
        names.join(" | "),
        "---:|".repeat(names.len())
    ));
    let row = |name: &str, f: &dyn Fn(&LearnerSummary) -> String| {
        let cells: Vec<String> = r.learners.iter().map(f).collect();
        format!("| {name} | {} |\n", cells.join(" | "))
    };
    out.push_str(&row("runs solved", &|l| format!("{}/{}", l.solved, l.runs)));
    out.push_str(&row("episodes to solve, median [IQR]", &|l| {
        iqr(l.episodes_to_solve, 0)
    }));
    out.push_str(&row("environment steps to solve, median [IQR]", &|l| {
        iqr(l.env_steps_to_solve, 0)
    }));
    out.push_str(&row("training wall s, median [IQR]", &|l| {
        iqr(l.train_seconds, 3)
    }));
    out.push_str(&row("evaluation: mean return ± std", &|l| {
        format!("{:.1} ± {:.1}", l.eval_mean, l.eval_std)
    }));
    out.push_str(&row("evaluation: episodes reaching the step limit", &|l| {
        format!("{:.1}%", 100.0 * l.share_reaching_limit)
    }));
    out.push_str(&row("evaluation: episodes succeeding", &|l| {
        format!("{:.1}%", 100.0 * l.share_succeeded)
    }));
    out.push_str(&row("model mean return across seeds, median [IQR]", &|l| {
        iqr(l.model_means, 1)
    }));
    out.push_str(&row("model mean return across seeds, IQM [95% CI]", &|l| {
        Interval::show(l.model_means_iqm, 1)
    }));
    out.push_str(&row("std of model mean return across seeds", &|l| {
        format!("{:.1}", l.across_seed_std)
    }));
    out.push_str(&row(
        "environment steps to solve, all runs (unsolved: all they took), median [IQR]",
        &|l| iqr(l.env_steps, 0),
    ));
    out.push_str(&row(
        "environment steps to solve, all runs (unsolved: all they took), IQM [95% CI]",
        &|l| Interval::show(l.env_steps_iqm, 0),
    ));
    out.push_str(&format!(
        "\nprobability that a DQN model's mean return beats a Q-learning model's, [95% CI]: {}\n",
        Interval::show(r.dqn_beats_q_learning, 3)
    ));
    for (label, p) in &r.dqn_beats_others {
        out.push_str(&format!(
            "probability that a DQN model's mean return beats a {label} model's, [95% CI]: {}\n",
            Interval::show(*p, 3)
        ));
    }
    for l in &r.learners {
        for r in l.seeds.iter().filter(|r| r.error.is_some()) {
            out.push_str(&format!(
                "\n{} seed {}: {}",
                l.learner,
                r.seed,
                r.error.as_deref().unwrap_or_default()
            ));
        }
    }
    out
}

/// `robustness`: levels down, models across; share succeeding and mean return.
pub fn robustness(r: &Report) -> String {
    let mut out = format!(
        "{} greedy episodes per level from seed {}; success = share of episodes succeeding (CartPole and the swing-up: reaching the step limit; Acrobot and the mountain cars: reaching the goal; Pendulum: a return of -200 or more)\n\n| {} |",
        r.episodes,
        r.seed,
        r.factor.label()
    );
    let mut rule = String::from("|---:|");
    for c in &r.curves {
        out.push_str(&format!(" {} success | {} mean return |", c.label, c.label));
        rule.push_str("---:|---:|");
    }
    if !r.across_models.is_empty() {
        out.push_str(" mean return across models, median [IQR] | IQM [95% CI] |");
        rule.push_str("---:|---:|");
    }
    out.push('\n');
    out.push_str(&rule);
    out.push('\n');
    let levels = r.curves.first().map_or(0, |c| c.points.len());
    for i in 0..levels {
        out.push_str(&format!("| {} |", r.curves[0].points[i].level));
        for c in &r.curves {
            let p = &c.points[i];
            out.push_str(&format!(
                " {:.0}% | {:.1} ± {:.1} |",
                100.0 * p.success,
                p.mean,
                p.std
            ));
        }
        if let Some(a) = r.across_models.get(i) {
            out.push_str(&format!(
                " {} | {} |",
                Quartiles::iqr(a.mean_return, 1),
                Interval::show(a.mean_return_iqm, 1)
            ));
        }
        out.push('\n');
    }
    out
}

/// `sweep` and `sweep-report`: one row per configuration.
pub fn sweep(s: &SweepReport) -> String {
    let threads = match s.threads {
        1 => "1 thread".to_string(),
        n => format!("{n} threads"),
    };
    let how = match &s.shards {
        None => format!("{threads}, {:.2} s in all", s.wall_seconds),
        Some(shards) => format!(
            "{} shards of up to {threads}, {:.2} s from the first shard's start to the last record",
            shards.len(),
            s.wall_seconds
        ),
    };
    let mut out = format!(
        "### {}\n\n{}, {} seeds ({}..{}), {how}\n\n",
        s.title,
        s.env,
        s.seeds.len(),
        s.seeds.start,
        s.seeds.end,
    );
    let (score, wall_unit, wall_scale) = match s.learner {
        Learner::QLearning => ("median best Q", "ms", 1e3),
        Learner::Dqn
        | Learner::Ppo
        | Learner::A2c
        | Learner::Reinforce
        | Learner::Sac
        | Learner::Td3 => ("median best eval mean", "s", 1.0),
    };
    out.push_str(&format!("| configuration | solved | median episodes to solve [IQR] | median env steps to solve | env steps to solve, IQM [95% CI] | P(solves in fewer steps than the first) [95% CI] | {score} | median wall {wall_unit} to solve | report (one run) |\n"));
    out.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for v in &s.variants {
        let episodes = Quartiles::iqr(v.episodes_to_solve, 0);
        let steps = v
            .env_steps_to_solve
            .map_or("-".to_string(), |q| format!("{:.0}", q.median));
        let best = v
            .best_score
            .map_or("-".to_string(), |q| format!("{:.2}", q.median));
        let wall = v
            .wall_seconds
            .map_or("-".to_string(), |q| format!("{:.2}", q.median * wall_scale));
        let report = v
            .report_episodes
            .map_or("not given".to_string(), |e| format!("{e} episodes"));
        out.push_str(&format!(
            "| {} | {}/{} | {} | {} | {} | {} | {} | {} | {} |\n",
            v.label,
            v.solved,
            v.runs,
            episodes,
            steps,
            Interval::show(v.env_steps_iqm, 0),
            Interval::show(v.improvement_over_first, 2),
            best,
            wall,
            report
        ));
    }
    for r in s.runs.iter().filter(|r| r.error.is_some()) {
        out.push_str(&format!(
            "\n{} seed {}: {}",
            s.variants[r.variant].label,
            r.seed,
            r.error.as_deref().unwrap_or_default()
        ));
    }
    out
}

/// `benchmark`: the normalisation, a row per task and learner, the aggregates across tasks and
/// the probabilities that one learner beats another.
pub fn benchmark(r: &BenchmarkReport) -> String {
    let iqr = Quartiles::iqr;
    let mut learners: Vec<&str> = Vec::new();
    for c in &r.cells {
        if !learners.contains(&c.learner.as_str()) {
            learners.push(&c.learner);
        }
    }
    let mut out = format!(
        "### Benchmark: {}; shipped configs, seeds {}..{} ({} per task and learner)\n\n{} threads, {:.1} s in all\n\n",
        learners.join(", "),
        r.seeds.start,
        r.seeds.end,
        r.seeds.len(),
        r.threads,
        r.wall_seconds
    );
    out.push_str("Scores are normalised per task, (return - random) / (reference - random):\n\n| task | random policy | reference | the reference is |\n|---|---:|---:|---|\n");
    for n in &r.normalisation {
        // A threshold as given (475), a measured return to two decimals.
        let reference = if n.reference.fract() == 0.0 {
            format!("{}", n.reference)
        } else {
            format!("{:.2}", n.reference)
        };
        out.push_str(&format!(
            "| {} | {:.2} | {} | {} |\n",
            n.task, n.random, reference, n.reference_is
        ));
    }
    out.push_str("\n| task | learner | config | solved | return, median [IQR] | return, IQM [95% CI] | normalised, IQM [95% CI] | env steps to solve (unsolved: all they took), median [IQR] | IQM [95% CI] |\n|---|---|---|---:|---:|---:|---:|---:|---:|\n");
    for c in &r.cells {
        out.push_str(&format!(
            "| {} | {} | {} | {}/{} | {} | {} | {} | {} | {} |\n",
            c.task,
            c.learner,
            c.config,
            c.solved,
            c.runs,
            iqr(c.score, 1),
            Interval::show(c.score_iqm, 1),
            Interval::show(c.normalised_iqm, 2),
            iqr(c.env_steps, 0),
            Interval::show(c.env_steps_iqm, 0),
        ));
    }
    if let Some((_, first)) = r.aggregates.first() {
        out.push_str("\nAcross tasks, on normalised scores (stratified bootstrap, 50,000 repetitions, 95% CI):\n\n| learner |");
        for (a, _) in first {
            out.push_str(&format!(" {} |", a.label()));
        }
        out.push_str(&format!("\n|---|{}\n", "---:|".repeat(first.len())));
        for (learner, row) in &r.aggregates {
            out.push_str(&format!("| {learner} |"));
            for (_, i) in row {
                out.push_str(&format!(" {} |", Interval::show(Some(*i), 2)));
            }
            out.push('\n');
        }
    }
    out.push('\n');
    // An improvement's per-task probabilities, "task P [low-high], ...".
    let per_task = |i: &Improvement| {
        i.per_task
            .iter()
            .map(|(t, p)| format!("{t} {}", Interval::show(Some(*p), 2)))
            .collect::<Vec<_>>()
            .join(", ")
    };
    for i in &r.improvements {
        out.push_str(&format!(
            "probability that a {} run's score beats a {} run's [95% CI]: {}; over all tasks {}\n",
            i.x,
            i.y,
            per_task(i),
            Interval::show(i.overall, 2)
        ));
    }
    if !r.score_on.is_empty() {
        out.push_str(&format!(
            "\nThe same models on the same episodes with {}:\n\n| task | learner | runs | models succeeding in every episode | share of episodes succeeded, median [IQR] | return, IQM [95% CI] |\n|---|---|---:|---:|---:|---:|\n",
            r.score_on.describe()
        ));
        for c in &r.cells {
            let Some(ch) = &c.changed else {
                out.push_str(&format!("| {} | {} | 0 | - | - | - |\n", c.task, c.learner));
                continue;
            };
            out.push_str(&format!(
                "| {} | {} | {} | {}/{} | {} | {} |\n",
                c.task,
                c.learner,
                ch.runs,
                ch.all_succeeded,
                ch.runs,
                iqr(ch.share_succeeded, 2),
                Interval::show(ch.score_iqm, 1),
            ));
        }
        out.push('\n');
        for i in &r.changed_improvements {
            out.push_str(&format!(
                "probability that a {} run's model beats a {} run's on these episodes [95% CI]: {}\n",
                i.x,
                i.y,
                per_task(i)
            ));
        }
    }
    for c in &r.cells {
        for o in c.outcomes.iter().filter(|o| o.error.is_some()) {
            out.push_str(&format!(
                "\n{} {} seed {}: {}",
                c.task,
                c.learner,
                o.seed,
                o.error.as_deref().unwrap_or_default()
            ));
        }
    }
    out
}
