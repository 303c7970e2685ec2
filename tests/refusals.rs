//! A refused command touches nothing: every subcommand `cartpole --help` lists, given a bad flag
//! value, an unknown task, a config of another task or learner, a damaged or missing model, an
//! output that exists or a folder that cannot be written, exits non-zero, says what is wrong,
//! and leaves its working folder and the folder beside it, where some command lines point their
//! `--out`, `--results`, `--plots` or `--runs`, exactly as they were (names, sizes, contents; no
//! new empty folders, no lock files).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use assert_cmd::Command;

/// A path no process can create anything under, even as root.
const UNWRITABLE: &str = "/proc/cartpole-rl-refusals/out";

/// A folder of its own per command line: `work/`, where it runs, holding a few files to be
/// refused about (models good and bad, configs of each learner and of another task, outputs
/// that exist), and `elsewhere/` beside it, which command lines name as outputs by `../`. The
/// whole of it must be as before after a refusal.
fn workdir() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    std::fs::create_dir(dir.path().join("elsewhere")).unwrap();
    std::fs::write(dir.path().join("elsewhere/kept.txt"), "kept\n").unwrap();
    std::fs::create_dir(dir.path().join("work")).unwrap();
    let d = &dir.path().join("work");
    std::fs::copy(root.join("models/q-table.json"), d.join("q.json")).unwrap();
    std::fs::create_dir(d.join("dqn")).unwrap();
    for entry in std::fs::read_dir(root.join("models/dqn-cartpole-v1")).unwrap() {
        let entry = entry.unwrap();
        std::fs::copy(entry.path(), d.join("dqn").join(entry.file_name())).unwrap();
    }
    let q = std::fs::read(root.join("models/q-table.json")).unwrap();
    std::fs::write(d.join("truncated.json"), &q[..q.len() / 2]).unwrap();
    std::fs::write(d.join("foreign.json"), br#"{"hello": 1}"#).unwrap();
    std::fs::copy(
        root.join("configs/qlearning-acrobot.toml"),
        d.join("q-acrobot.toml"),
    )
    .unwrap();
    std::fs::copy(root.join("configs/qlearning.toml"), d.join("q.toml")).unwrap();
    std::fs::copy(root.join("configs/dqn.toml"), d.join("dqn.toml")).unwrap();
    std::fs::write(d.join("broken.toml"), "learning_rate = [\n").unwrap();
    std::fs::write(d.join("unknown-key.toml"), "no_such_key = 1\n").unwrap();
    std::fs::write(
        d.join("sweep.toml"),
        "title = \"t\"\nlearner = \"q-learning\"\nseeds = \"0..2\"\n[[variant]]\nlabel = \"a\"\n",
    )
    .unwrap();
    std::fs::write(d.join("taken.svg"), "<svg/>").unwrap();
    std::fs::write(d.join("taken.gif"), "GIF").unwrap();
    std::fs::write(d.join("q-table.json"), "{}").unwrap();
    std::fs::create_dir_all(d.join("run/best")).unwrap();
    std::fs::write(d.join("run/metrics.jsonl"), "").unwrap();
    std::fs::create_dir(d.join("empty")).unwrap();
    dir
}

/// Every file and folder under `dir`: its kind, size and contents.
fn tree(dir: &Path) -> BTreeMap<PathBuf, (bool, Vec<u8>)> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            let rel = path.strip_prefix(dir).unwrap().to_path_buf();
            if path.is_dir() {
                out.insert(rel, (true, Vec::new()));
                stack.push(path);
            } else {
                out.insert(rel, (false, std::fs::read(&path).unwrap()));
            }
        }
    }
    out
}

/// Each command line and a piece of what its refusal must say.
const CASES: &[(&[&str], &str)] = &[
    // train-q
    (&["train-q", "--seed", "x"], "invalid value 'x' for '--seed"),
    (&["train-q", "--env", "pong"], "unknown task 'pong'"),
    (&["train-q", "--config", "missing.toml"], "missing.toml"),
    (&["train-q", "--config", "broken.toml"], "broken.toml"),
    (&["train-q", "--config", "unknown-key.toml"], "no_such_key"),
    (&["train-q", "--config", "dqn.toml"], "unknown field"),
    (
        &["train-q", "--config", "q-acrobot.toml", "--env", "cartpole"],
        "trains on acrobot but --env says cartpole",
    ),
    (&["train-q", "--out", "q-table.json"], "exists already"),
    (&["train-q", "--out", UNWRITABLE], "cannot write"),
    (&["train-q", "--bogus"], "unexpected argument '--bogus'"),
    // train-dqn
    (&["train-dqn", "--seed", "-1"], "unexpected argument '-1'"),
    (&["train-dqn", "--env", "pong"], "unknown task 'pong'"),
    (&["train-dqn", "--config", "q.toml"], "unknown field"),
    (&["train-dqn", "--config", "missing.toml"], "missing.toml"),
    (&["train-dqn", "--config", "broken.toml"], "broken.toml"),
    (
        &["train-dqn", "--total-timesteps", "0"],
        "total_timesteps is 0",
    ),
    (&["train-dqn", "--backend", "cuda"], "cuda"),
    (&["train-dqn", "--out", "run"], "holds an earlier result"),
    (&["train-dqn", "--out", "taken.svg"], "taken.svg"),
    (&["train-dqn", "--out", UNWRITABLE], "cannot use"),
    (&["train-dqn", "--seeds", "5..2"], "--seeds"),
    (
        &["train-dqn", "--seeds", "0..2", "--threads", "0"],
        "--threads must be at least 1",
    ),
    (
        &["train-dqn", "--seeds", "0..2", "--population", "0"],
        "--population must be at least 1",
    ),
    (&["train-dqn", "--population", "2"], "--seeds <SEEDS>"),
    (
        &["train-dqn", "--seeds", "0..2", "--out", "run"],
        "holds an earlier result",
    ),
    (&["train-dqn", "--resume", "empty"], "holds no training run"),
    (
        &["train-dqn", "--resume", "run"],
        "stopped before its first resumable checkpoint",
    ),
    (
        &["train-dqn", "--resume", "missing-run"],
        "holds no training run",
    ),
    (&["train-dqn", "--resume", "dqn"], "no training state"),
    // evaluate
    (&["evaluate", "--model", "missing.json"], "missing.json"),
    (&["evaluate", "--model", "truncated.json"], "truncated"),
    (
        &["evaluate", "--model", "foreign.json"],
        "not a cartpole-rl model",
    ),
    (
        &["evaluate", "--model", "q.json", "--env", "acrobot"],
        "cannot act in acrobot",
    ),
    (
        &["evaluate", "--model", "q.json", "--env", "pong"],
        "unknown task 'pong'",
    ),
    (
        &["evaluate", "--model", "q.json", "--episodes", "0"],
        "--episodes must be at least 1",
    ),
    (
        &["evaluate", "--model", "q.json", "--push-force", "5"],
        "pushes need both",
    ),
    (
        &[
            "evaluate",
            "--model",
            "q.json",
            "--push-probability",
            "2",
            "--push-force",
            "5",
        ],
        "push",
    ),
    (
        &["evaluate", "--model", "q.json", "--length", "-1"],
        "length",
    ),
    (
        &["evaluate", "--model", "q.json", "--param", "nothing"],
        "is not NAME=VALUE",
    ),
    (
        &["evaluate", "--model", "q.json", "--param", "gravityy=1"],
        "no parameter `gravityy`",
    ),
    (
        &["evaluate", "--model", "dqn", "--animate", "taken.gif"],
        "exists already",
    ),
    (
        &["evaluate", "--model", "dqn", "--animate", UNWRITABLE],
        "does not exist",
    ),
    (
        &["evaluate", "--model", "q.json", "--fps=-2"],
        "--fps must be a number of at least 0",
    ),
    // sweep and sweep-report
    (&["sweep", "missing.toml"], "missing.toml"),
    (&["sweep", "broken.toml"], "broken.toml"),
    (
        &["sweep", "sweep.toml", "--threads", "0"],
        "--threads must be at least 1",
    ),
    (
        &[
            "sweep",
            "sweep.toml",
            "--shard",
            "3/2",
            "--results",
            "results",
        ],
        "3/2",
    ),
    (&["sweep", "sweep.toml", "--shard", "1/2"], "--results"),
    (&["sweep", "sweep.toml", "--results", "run"], "run"),
    (&["sweep", "sweep.toml", "--results", UNWRITABLE], "cannot"),
    (&["sweep-report", "run"], "holds no sweep.json"),
    (&["sweep-report", "missing-folder"], "missing-folder"),
    // compare
    (
        &[
            "compare",
            "--q-config",
            "q-acrobot.toml",
            "--dqn-config",
            "dqn.toml",
        ],
        "compare the learners on one task",
    ),
    (&["compare", "--env", "pong"], "unknown task 'pong'"),
    (&["compare", "--q-config", "dqn.toml"], "unknown field"),
    (&["compare", "--dqn-config", "q.toml"], "unknown field"),
    (
        &["compare", "--episodes", "0"],
        "--episodes must be at least 1",
    ),
    (
        &["compare", "--threads", "0"],
        "--threads must be at least 1",
    ),
    (&["compare", "--out", "run"], "holds an earlier result"),
    (&["compare", "--plot", "taken.svg"], "exists already"),
    (&["compare", "--plot", "plot.txt"], ".svg or .png"),
    (&["compare", "--intervals", "taken.svg"], "exists already"),
    (&["compare", "--out", UNWRITABLE], "cannot use"),
    (&["compare", "--push-force", "3"], "pushes need both"),
    // robustness
    (
        &[
            "robustness",
            "--model",
            "q.json",
            "--vary",
            "push-force",
            "--levels",
            "0,x",
        ],
        "invalid value",
    ),
    (
        &[
            "robustness",
            "--model",
            "missing.json",
            "--vary",
            "push-force",
            "--levels",
            "0",
        ],
        "missing.json",
    ),
    (
        &[
            "robustness",
            "--model",
            "truncated.json",
            "--vary",
            "push-force",
            "--levels",
            "0",
        ],
        "truncated",
    ),
    (
        &[
            "robustness",
            "--model",
            "q.json",
            "--vary",
            "gravityy",
            "--levels",
            "1",
        ],
        "gravityy",
    ),
    (
        &[
            "robustness",
            "--model",
            "q.json",
            "--vary",
            "length",
            "--levels",
            "0",
        ],
        "length",
    ),
    (
        &[
            "robustness",
            "--model",
            "q.json",
            "--label",
            "a",
            "--label",
            "b",
            "--vary",
            "length",
            "--levels",
            "0.5",
        ],
        "one --label per --model",
    ),
    (
        &[
            "robustness",
            "--model",
            "q.json",
            "--model",
            "../q.json",
            "--vary",
            "length",
            "--levels",
            "0.5",
        ],
        "q.json",
    ),
    (
        &[
            "robustness",
            "--model",
            "q.json",
            "--vary",
            "length",
            "--levels",
            "0.5",
            "--plot",
            "taken.svg",
        ],
        "exists already",
    ),
    (
        &[
            "robustness",
            "--model",
            "q.json",
            "--vary",
            "length",
            "--levels",
            "0.5",
            "--episodes",
            "0",
        ],
        "--episodes must be at least 1",
    ),
    // plot-policy and plot-run
    (
        &["plot-policy", "--model", "q.json", "--out", "taken.svg"],
        "exists already",
    ),
    (
        &["plot-policy", "--model", "q.json", "--out", "map.txt"],
        ".svg or .png",
    ),
    (
        &["plot-policy", "--model", "missing.json", "--out", "map.svg"],
        "missing.json",
    ),
    (
        &["plot-policy", "--model", "foreign.json", "--out", "map.svg"],
        "not a cartpole-rl model",
    ),
    (
        &[
            "plot-policy",
            "--model",
            "q.json",
            "--out",
            "map.svg",
            "--cells",
            "1",
        ],
        "--cells must be between 2 and 400",
    ),
    (
        &[
            "plot-policy",
            "--model",
            "q.json",
            "--out",
            "map.svg",
            "--x",
            "speed",
        ],
        "--x speed",
    ),
    (
        &[
            "plot-policy",
            "--model",
            "q.json",
            "--out",
            "map.svg",
            "--x",
            "theta",
            "--y",
            "theta",
        ],
        "name the same value",
    ),
    (
        &["plot-policy", "--model", "q.json", "--out", UNWRITABLE],
        "does not exist",
    ),
    (
        &["plot-run", "empty", "--out", "run.svg"],
        "holds no training run",
    ),
    (&["plot-run", "run", "--out", "taken.svg"], "exists already"),
    (
        &["plot-run", "missing-folder", "--out", "run.svg"],
        "missing-folder",
    ),
    // bench and config
    (
        &["bench", "env", "--steps", "0"],
        "--steps must be at least 1",
    ),
    (
        &["bench", "env", "--lanes", "0"],
        "--lanes must be at least 1",
    ),
    (&["bench", "env", "--env", "pong"], "unknown task 'pong'"),
    (
        &["bench", "env", "--threads", "0"],
        "--threads must be at least 1",
    ),
    (
        &["bench", "train", "--iters", "0"],
        "--iters must be at least 1",
    ),
    (
        &["bench", "train", "--batch-size", "x"],
        "invalid value 'x'",
    ),
    (
        &["config", "show", "no-such-config"],
        "no built-in config is named 'no-such-config'",
    ),
    (
        &["bench", "phases", "--sizes", "0"],
        "--sizes must list populations",
    ),
    (&["bench", "phases", "--config", "q.toml"], "unknown field"),
    (
        &["bench", "stats", "--reps", "0"],
        "--reps must be at least 1",
    ),
    (
        &["config", "list", "--bogus"],
        "unexpected argument '--bogus'",
    ),
    (&["no-such-command"], "unrecognized subcommand"),
    // train-ga
    (
        &["train-ga", "--method", "pso"],
        "invalid value 'pso' for '--method",
    ),
    (&["train-ga", "--config", "q.toml"], "buckets"),
    (&["train-ga", "--env", "pong"], "unknown task 'pong'"),
    (
        &["train-ga", "--total-timesteps", "0"],
        "total_timesteps is 0",
    ),
    (
        &["train-ga", "--seeds", "5..2"],
        "seed range '5..2' is empty",
    ),
    (
        &[
            "train-ga",
            "--seeds",
            "0..2",
            "--threads",
            "0",
            "--out",
            "../elsewhere/ga",
        ],
        "--threads must be at least 1",
    ),
    (&["train-ga", "--out", "run"], "holds an earlier result"),
    (&["train-ga", "--out", UNWRITABLE], "cannot use"),
    // train-pg
    (
        &["train-pg", "--method", "sarsa"],
        "invalid value 'sarsa' for '--method",
    ),
    (
        &[
            "train-pg",
            "--config",
            "dqn.toml",
            "--out",
            "../elsewhere/pg",
        ],
        "unknown field",
    ),
    (
        &[
            "train-pg",
            "--method",
            "a2c",
            "--env",
            "acrobot",
            "--out",
            "../elsewhere/pg",
        ],
        "there is no shipped a2c config for acrobot (no built-in 'configs/a2c-acrobot.toml'); pass --config FILE, a config whose [env] has task = \"acrobot\" (start one from `cartpole config show a2c`)",
    ),
    (
        &[
            "train-pg",
            "--method",
            "td3",
            "--env",
            "mountain-car-continuous",
            "--out",
            "../elsewhere/pg",
        ],
        "there is no shipped td3 config for mountain-car-continuous (no built-in 'configs/td3-mountain-car-continuous.toml'); pass --config FILE, a config whose [env] has task = \"mountain-car-continuous\" (start one from `cartpole config show td3-pendulum`)",
    ),
    (
        &["train-pg", "--method", "sac", "--out", "../elsewhere/pg"],
        "SAC learns a task's continuous action: name one with --env pendulum",
    ),
    (
        &[
            "train-pg",
            "--method",
            "sac",
            "--env",
            "acrobot",
            "--out",
            "../elsewhere/pg",
        ],
        "SAC learns a task's continuous action",
    ),
    (
        &["train-pg", "--method", "td3", "--out", "../elsewhere/pg"],
        "TD3 learns a task's continuous action: name one with --env pendulum",
    ),
    (
        &["train-pg", "--seeds", "0..2", "--population", "0"],
        "--population must be at least 1",
    ),
    (&["train-pg", "--population", "2"], "--seeds"),
    (&["train-pg", "--out", "run"], "holds an earlier result"),
    (&["train-pg", "--resume", "empty"], "holds no training run"),
    (
        &["train-pg", "--resume", "run"],
        "last/ is written at every evaluation",
    ),
    (
        &["train-pg", "--resume", "dqn"],
        "not by a policy-gradient run",
    ),
    (
        &["train-pg", "--resume", "run", "--method", "a2c"],
        "cannot be used with",
    ),
    (
        &["train-pg", "--log", "xml", "--out", "../elsewhere/pg"],
        "unknown log format 'xml'",
    ),
    // train-imitation
    (
        &["train-imitation", "--expert", "missing.json"],
        "missing.json",
    ),
    (
        &[
            "train-imitation",
            "--expert",
            "foreign.json",
            "--out",
            "../elsewhere/bc",
        ],
        "not a cartpole-rl model",
    ),
    (
        &["train-imitation", "--method", "sarsa", "--expert", "q.json"],
        "invalid value 'sarsa' for '--method",
    ),
    (
        &[
            "train-imitation",
            "--expert",
            "q.json",
            "--config",
            "dqn.toml",
        ],
        "backend",
    ),
    (
        &["train-imitation", "--expert", "q.json", "--out", "run"],
        "holds an earlier result",
    ),
    (
        &[
            "train-imitation",
            "--expert",
            "q.json",
            "--seeds",
            "0..2",
            "--threads",
            "0",
        ],
        "--threads must be at least 1",
    ),
    (
        &[
            "train-imitation",
            "--expert",
            "q.json",
            "--seeds",
            "0..2",
            "--population",
            "0",
        ],
        "--population must be at least 1",
    ),
    (
        &["train-imitation", "--expert", "q.json", "--population", "2"],
        "--seeds",
    ),
    // benchmark
    (
        &["benchmark", "--seeds", "5..2"],
        "seed range '5..2' is empty",
    ),
    (&["benchmark", "--tasks", "pong"], "unknown task 'pong'"),
    (
        &["benchmark", "--tasks", "cartpole,pendulum"],
        "q-learning has none for pendulum; name the learners that do with --learners (ppo, sac, td3)",
    ),
    (
        &["benchmark", "--learners", "dqn,sarsa"],
        "unknown learner 'sarsa': the benchmark's learners are q-learning, dqn, ppo, a2c, reinforce, sac, td3 (by default q-learning, dqn, ppo",
    ),
    (
        &["benchmark", "--learners", "td3"],
        "td3 has none for cartpole; name the learners that do with --learners (q-learning, dqn, ppo, a2c, reinforce)",
    ),
    (&["benchmark", "--shard", "1/2"], "--results <DIR>"),
    (
        &[
            "benchmark",
            "--shard",
            "3/2",
            "--results",
            "../elsewhere/results",
        ],
        "'3/2' is not a shard",
    ),
    (&["benchmark", "--scores", "missing.json"], "missing.json"),
    (
        &["benchmark", "--scores", "foreign.json"],
        "unknown field `hello`",
    ),
    (
        &["benchmark", "--plots", "taken.svg"],
        "is a file, not a folder",
    ),
    (
        &[
            "benchmark",
            "--threads",
            "0",
            "--results",
            "../elsewhere/results",
            "--plots",
            "../elsewhere/plots",
        ],
        "--threads must be at least 1",
    ),
    // reality-gap
    (
        &["reality-gap", "--seeds", "5..2"],
        "seed range '5..2' is empty",
    ),
    (&["reality-gap", "--config", "q.toml"], "buckets"),
    (
        &[
            "reality-gap",
            "--episodes",
            "0",
            "--out",
            "../elsewhere/gap",
        ],
        "--episodes must be at least 1",
    ),
    (
        &["reality-gap", "--finetune-epsilon", "2"],
        "is a probability",
    ),
    (&["reality-gap", "--plot", "taken.svg"], "exists already"),
    (&["reality-gap", "--plot", "x.txt"], ".svg or .png"),
    (&["reality-gap", "--out", "run"], "holds an earlier result"),
    (
        &[
            "reality-gap",
            "--env",
            "acrobot",
            "--out",
            "../elsewhere/gap",
        ],
        "--env must be the physical cart-pole",
    ),
    // export
    (
        &["export", "--model", "q.json", "--format", "c", "--out", "c"],
        "is a Q-table, not a network model",
    ),
    (
        &[
            "export",
            "--model",
            "truncated.json",
            "--format",
            "c",
            "--out",
            "c",
        ],
        "truncated.json",
    ),
    (
        &["export", "--model", "dqn", "--format", "pdf", "--out", "c"],
        "invalid value 'pdf' for '--format <FORMAT>'",
    ),
    (
        &[
            "export",
            "--model",
            "dqn",
            "--format",
            "c",
            "--out",
            "c",
            "--name",
            "my-policy",
        ],
        "--name 'my-policy' is not a C identifier",
    ),
    (
        &[
            "export",
            "--model",
            "dqn",
            "--format",
            "c",
            "--out",
            "/proc/cartpole-rl-refusals/out",
        ],
        "/proc/cartpole-rl-refusals/out",
    ),
    // identify
    (
        &[
            "identify",
            "--log",
            "missing.csv",
            "--out",
            "../elsewhere/fit.toml",
        ],
        "cannot read the log 'missing.csv'",
    ),
    (
        &["identify", "--log", "q.json", "--out", "fit.toml"],
        "'q.json' is not a rig log",
    ),
    (
        &["identify", "--log", "q.json", "--out", "taken.svg"],
        "exists already",
    ),
    (
        &["identify", "--simulate", "-1", "--out", "log.csv"],
        "--simulate must be between 0 and 86400 seconds",
    ),
    (
        &[
            "identify",
            "--env",
            "acrobot",
            "--simulate",
            "5",
            "--out",
            "log.csv",
        ],
        "--env must be the physical cart-pole",
    ),
    (
        &[
            "identify",
            "--env",
            "foreign.json",
            "--simulate",
            "5",
            "--out",
            "log.csv",
        ],
        "cannot read the task file 'foreign.json'",
    ),
    (
        &[
            "identify",
            "--simulate",
            "5",
            "--out",
            "/proc/cartpole-rl-refusals/out",
        ],
        "/proc/cartpole-rl-refusals/out",
    ),
    // rig
    (
        &[
            "rig",
            "--device",
            "udp://127.0.0.1:9",
            "--model",
            "missing.json",
        ],
        "--model 'missing.json'",
    ),
    (
        &[
            "rig",
            "--device",
            "udp://127.0.0.1:9",
            "--model",
            "dqn",
            "--x-limit",
            "0",
        ],
        "--x-limit must be a positive number of metres",
    ),
    (
        &[
            "rig",
            "--device",
            "udp://127.0.0.1:9",
            "--model",
            "dqn",
            "--steps",
            "0",
        ],
        "--steps must be at least 1",
    ),
    (
        &[
            "rig",
            "--device",
            "udp://127.0.0.1:9",
            "--model",
            "dqn",
            "--log",
            "taken.svg",
        ],
        "exists already",
    ),
    (
        &["rig", "--device", "udp://no-port", "--model", "dqn"],
        "cannot reach the rig at 'udp://no-port'",
    ),
    // rig-emulator
    (
        &["rig-emulator", "--env", "cartpole"],
        "--env must be the physical cart-pole",
    ),
    (
        &["rig-emulator", "--listen", "nothing"],
        "invalid socket address syntax",
    ),
    (
        &["rig-emulator", "--idle", "0"],
        "--idle must be a positive",
    ),
    (&["rig-emulator", "--log", "taken.svg"], "exists already"),
    // serve
    (
        &["serve", "--bind", "nothing"],
        "invalid socket address syntax",
    ),
    (
        &["serve", "--max-pages", "0", "--runs", "../elsewhere/runs"],
        "--max-pages must be at least 1",
    ),
    (
        &["serve", "--max-runs", "0"],
        "--max-runs must be at least 1",
    ),
    (
        &["serve", "--max-budget", "0"],
        "--max-budget must be at least 1",
    ),
    (
        &["serve", "--model", "missing.json"],
        "--model 'missing.json'",
    ),
    (
        &[
            "serve",
            "--model",
            "foreign.json",
            "--runs",
            "../elsewhere/runs",
        ],
        "not a cartpole-rl model",
    ),
];

/// The commands `cartpole --help` lists (with `bench` and `config` standing for their own
/// subcommands, as `bench --help` and `config --help` list them).
fn every_command() -> Vec<String> {
    let listed = |args: &[&str]| -> Vec<String> {
        let out = Command::cargo_bin("cartpole")
            .unwrap()
            .args(args)
            .arg("--help")
            .output()
            .unwrap();
        let text = String::from_utf8(out.stdout).unwrap();
        text.lines()
            .skip_while(|l| !l.starts_with("Commands:"))
            .skip(1)
            .take_while(|l| l.starts_with("  "))
            .filter_map(|l| l.split_whitespace().next())
            .filter(|name| *name != "help")
            .map(String::from)
            .collect()
    };
    let mut all = Vec::new();
    for name in listed(&[]) {
        match name.as_str() {
            "bench" | "config" => all.extend(listed(&[&name])),
            _ => all.push(name),
        }
    }
    all
}

#[test]
fn every_refused_command_names_the_problem_and_leaves_its_folder_as_it_was() {
    let mut failures = Vec::new();
    for (args, message) in CASES {
        // A folder of its own per command line, so that one that writes is caught alone.
        let dir = workdir();
        let before = tree(dir.path());
        let out = Command::cargo_bin("cartpole")
            .unwrap()
            .current_dir(dir.path().join("work"))
            .args(*args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        if out.status.success() {
            failures.push(format!("{args:?} succeeded"));
        } else if !stderr.contains(message) {
            failures.push(format!("{args:?} did not say {message:?}: {stderr}"));
        } else if stderr.contains("panicked") {
            failures.push(format!("{args:?} panicked: {stderr}"));
        }
        let after = tree(dir.path());
        if after != before {
            let changed: Vec<_> = after
                .keys()
                .chain(before.keys())
                .filter(|k| after.get(*k) != before.get(*k))
                .collect();
            failures.push(format!("{args:?} changed {changed:?}"));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    let subcommands: std::collections::BTreeSet<&str> = CASES
        .iter()
        .map(|(args, _)| match args[0] {
            "bench" | "config" => args[1],
            other => other,
        })
        .collect();
    assert!(CASES.len() >= 100, "{} refused command lines", CASES.len());
    let commands = every_command();
    assert!(commands.len() >= 20, "{commands:?}");
    for name in &commands {
        assert!(
            subcommands.contains(name.as_str()),
            "no refusal of {name}: add its cases to CASES"
        );
    }
}
