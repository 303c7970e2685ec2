//! `cartpole benchmark`: its scores are the ones the learners' own commands give at the same
//! seeds, its normalisation is measured, its aggregates are rliable's of those scores, every
//! learner is compared with every other, and a results folder records, resumes and shards it to
//! the same report.

mod common;

use common::{cartpole, json_of, refused};
use serde_json::{Value, json};

const ONE_TASK: [&str; 5] = ["benchmark", "--tasks", "cartpole", "--seeds", "0..3"];

/// The improvement of `x` over `y` in a report's `key` list.
fn improvement<'a>(report: &'a Value, key: &str, x: &str, y: &str) -> &'a Value {
    report[key]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["x"] == x && p["y"] == y)
        .unwrap_or_else(|| panic!("no {x} against {y} in {}", report[key]))
}

/// The report without what depends on the clock.
fn untimed(mut report: Value) -> Value {
    let top = report.as_object_mut().unwrap();
    top.remove("wall_seconds");
    for cell in top["cells"].as_array_mut().unwrap() {
        for run in cell["outcomes"].as_array_mut().unwrap() {
            run.as_object_mut().unwrap().remove("wall_seconds");
        }
    }
    report
}

#[test]
fn scores_are_the_learners_own_and_aggregate_as_rliable_does() {
    let report = json_of(&ONE_TASK);
    let cells = report["cells"].as_array().unwrap();
    let learners: Vec<&Value> = cells.iter().map(|c| &c["learner"]).collect();
    assert_eq!(
        learners,
        [&json!("tabular Q-learning"), &json!("DQN"), &json!("PPO")]
    );
    assert_eq!(cells[2]["config"], "configs/ppo.toml");
    // A uniformly random policy lasts about 22 steps on CartPole; the reference is its
    // reward threshold.
    let norm = &report["normalisation"][0];
    let random = norm["random"].as_f64().unwrap();
    assert!((20.0..25.0).contains(&random), "{norm}");
    assert_eq!(norm["reference"], 475.0);

    // The DQN's score at seed 1 is the best evaluation `train-dqn --seed 1` reaches.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("dqn");
    let alone = json_of(&["train-dqn", "--seed", "1", "--out", run.to_str().unwrap()]);
    let dqn_run = &cells[1]["outcomes"][1];
    assert_eq!(dqn_run["seed"], 1);
    assert_eq!(dqn_run["score"], alone["best"]["mean"], "{alone}");
    assert_eq!(dqn_run["solved"], alone["solved"]);
    // PPO's at seed 0 is the best evaluation `train-pg --seed 0` reaches, trained as a
    // population of the benchmark's seeds.
    let run = dir.path().join("ppo");
    let alone = json_of(&["train-pg", "--seed", "0", "--out", run.to_str().unwrap()]);
    let ppo_run = &cells[2]["outcomes"][0];
    assert_eq!(ppo_run["seed"], 0);
    assert_eq!(ppo_run["score"], alone["best"]["mean"], "{alone}");
    assert_eq!(
        ppo_run["env_steps_to_solve"],
        alone["solved_at"]["env_steps"]
    );

    // Q-learning's at seed 2 is its final table's greedy return over the 100 episodes from
    // seed 1,000,000,000.
    let table = dir.path().join("q.json");
    let table = table.to_str().unwrap();
    cartpole()
        .args(["train-q", "--seed", "2", "--out", table])
        .assert()
        .success();
    let eval = json_of(&[
        "evaluate",
        "--model",
        table,
        "--episodes",
        "100",
        "--seed",
        "1000000000",
    ]);
    let q_run = &cells[0]["outcomes"][2];
    assert_eq!(q_run["seed"], 2);
    assert_eq!(q_run["score"], eval["mean"], "{eval}");

    // With one task, the pooled IQM is the task's IQM of the normalised scores.
    let normalised: Vec<f64> = cells[1]["outcomes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r["score"].as_f64().unwrap() - random) / (475.0 - random))
        .collect();
    let aggregates = &report["aggregates"][1];
    assert_eq!(aggregates[0], "DQN");
    let iqm = aggregates[1]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a[0]["name"] == "iqm")
        .unwrap();
    assert_eq!(iqm[1], cells[1]["normalised_iqm"]);
    // Three runs: the IQM trims a quarter of three from each end (scipy's trim_mean keeps
    // all three), so it is their mean.
    let mean = normalised.iter().sum::<f64>() / 3.0;
    assert!((iqm[1]["estimate"].as_f64().unwrap() - mean).abs() < 1e-12);
    let low = iqm[1]["low"].as_f64().unwrap();
    let high = iqm[1]["high"].as_f64().unwrap();
    assert!(low <= mean && mean <= high, "{iqm}");
    // Each learner against each before it, per task; a curve per evaluated learner and task.
    let pairs: Vec<(&Value, &Value)> = report["improvements"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| (&p["x"], &p["y"]))
        .collect();
    let (q, dqn, ppo) = (json!("tabular Q-learning"), json!("DQN"), json!("PPO"));
    assert_eq!(pairs, [(&dqn, &q), (&ppo, &q), (&ppo, &dqn)]);
    let p = &report["improvements"][0];
    assert_eq!(p["per_task"][0][0], "cartpole");
    // P(PPO > DQN) is the share of pairs of runs where PPO's score is the higher, ties half.
    let scores = |cell: usize| -> Vec<f64> {
        cells[cell]["outcomes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|o| o["score"].as_f64().unwrap())
            .collect()
    };
    let (a, b) = (scores(2), scores(1));
    let wins: f64 = a
        .iter()
        .flat_map(|x| {
            b.iter().map(move |y| match x.partial_cmp(y).unwrap() {
                std::cmp::Ordering::Greater => 1.0,
                std::cmp::Ordering::Equal => 0.5,
                std::cmp::Ordering::Less => 0.0,
            })
        })
        .sum();
    let p = improvement(&report, "improvements", "PPO", "DQN");
    assert_eq!(p["per_task"][0][1]["estimate"], wins / 9.0, "{p}");
    let curves: Vec<(&Value, &Value)> = report["curves"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| (&c["task"], &c["learner"]))
        .collect();
    let cartpole = json!("cartpole");
    assert_eq!(curves, [(&cartpole, &dqn), (&cartpole, &ppo)]);
    let steps = report["curves"][0]["steps"].as_array().unwrap();
    assert!(!steps.is_empty());
    // The same command gives the same report.
    assert_eq!(untimed(json_of(&ONE_TASK)), untimed(report));
}

#[test]
fn a_results_folder_resumes_and_shards_to_the_same_report() {
    let dir = tempfile::tempdir().unwrap();
    let results = dir.path().join("results");
    let results = results.to_str().unwrap();
    let whole = untimed(json_of(&ONE_TASK));
    let with = |extra: &[&str]| {
        let mut args = ONE_TASK.to_vec();
        args.extend(["--results", results]);
        args.extend(extra);
        json_of(&args)
    };
    let first = with(&["--shard", "1/2"]);
    assert_eq!(first["total"], 9, "{first}");
    assert!(first["recorded"].as_u64().unwrap() < 9, "{first}");
    for learner in ["q-learning", "dqn", "ppo"] {
        let sweep = std::path::Path::new(results).join(format!("cartpole-{learner}/sweep.json"));
        assert!(sweep.is_file(), "{}", sweep.display());
    }
    with(&["--shard", "2/2"]);
    let report = untimed(with(&[]));
    assert_eq!(report, whole);
    // A folder of other seeds is refused by name.
    refused(
        &[
            "benchmark",
            "--tasks",
            "cartpole",
            "--seeds",
            "5..7",
            "--results",
            results,
        ],
        "belongs to another sweep",
    );
}

#[test]
fn plots_are_written_in_both_formats_and_bad_input_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let plots = dir.path().to_str().unwrap();
    let mut args = ONE_TASK.to_vec();
    // Learners named run in the tables' order.
    args.extend(["--learners", "ppo,q-learning", "--plots", plots]);
    let out = cartpole().args(&args).output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.starts_with("### Benchmark: tabular Q-learning, PPO; shipped configs"),
        "{text}"
    );
    assert!(!text.contains("| DQN |"), "{text}");
    for name in [
        "aggregates.svg",
        "aggregates.png",
        "sample-efficiency.svg",
        "sample-efficiency.png",
    ] {
        let bytes = std::fs::read(dir.path().join(name)).unwrap();
        assert!(bytes.len() > 1000, "{name}");
    }
    let svg = std::fs::read_to_string(dir.path().join("aggregates.svg")).unwrap();
    assert!(svg.contains("IQM") && svg.contains("performance profile"));
    refused(&args, "exists");
    refused(
        &["benchmark", "--tasks", "cartpol"],
        "unknown task 'cartpol'",
    );
    refused(&["benchmark", "--seeds", "3..3"], "seeds");
}

#[test]
fn another_learners_scores_sit_beside_ours() {
    let ours = json_of(&ONE_TASK);
    // Our DQN's own runs, written as another tool's scores file.
    let runs: Vec<Value> = ours["cells"][1]["outcomes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| {
            json!({
                "task": "cartpole",
                "seed": o["seed"],
                "solved": o["solved"],
                "score": o["score"],
                "env_steps_to_solve": o["env_steps_to_solve"],
                "env_steps": o["env_steps"],
                "evaluations": o["evaluations"],
            })
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("copy.json");
    let write = |runs: &[Value]| {
        let scores = json!({"format": "cartpole-rl/benchmark-scores", "format_version": 1,
                            "learner": "a copy", "runs": runs});
        std::fs::write(&file, scores.to_string()).unwrap();
    };
    write(&runs);
    let path = file.to_str().unwrap();
    let mut args = ONE_TASK.to_vec();
    args.extend(["--scores", path]);
    let both = json_of(&args);
    let cells = both["cells"].as_array().unwrap();
    assert_eq!(cells.len(), 4);
    assert_eq!(cells[3]["learner"], "a copy");
    assert_eq!(cells[3]["score_iqm"], cells[1]["score_iqm"]);
    assert_eq!(both["aggregates"][3][1], both["aggregates"][1][1]);
    // Every one of ours against it, after ours against each other.
    let ys: Vec<&Value> = both["improvements"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| &p["y"])
        .collect();
    assert_eq!(ys[3..], [&json!("a copy"); 3]);
    let copy = improvement(&both, "improvements", "DQN", "a copy");
    assert_eq!(copy["per_task"][0][1]["estimate"], 0.5);
    assert_eq!(
        improvement(&both, "improvements", "PPO", "a copy")["per_task"],
        improvement(&both, "improvements", "PPO", "DQN")["per_task"]
    );
    assert_eq!(both["curves"][2]["learner"], "a copy");
    assert_eq!(both["curves"][2]["iqm"], both["curves"][0]["iqm"]);
    // A file without every seed is refused before anything trains.
    write(&runs[..2]);
    refused(&args, "it has 0 runs of cartpole at seed 2");
}

#[test]
fn param_scores_the_same_models_on_the_changed_task() {
    let plain = untimed(json_of(&[
        "benchmark",
        "--tasks",
        "cartpole",
        "--seeds",
        "1..3",
    ]));
    let args = [
        "benchmark",
        "--tasks",
        "cartpole",
        "--seeds",
        "1..3",
        "--param",
        "max_episode_steps=2000",
    ];
    let long = untimed(json_of(&args));
    assert_eq!(long["score_on"], json!({"max_episode_steps": 2000.0}));
    // The changed score is each model evaluated as `evaluate --param` evaluates it: the DQN's
    // best/ model, the tabular run's final table, on the 100 episodes from seed 1,000,000,000.
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("dqn");
    cartpole()
        .args(["train-dqn", "--seed", "1", "--out", run.to_str().unwrap()])
        .assert()
        .success();
    let table = dir.path().join("q.json");
    cartpole()
        .args(["train-q", "--seed", "2", "--out", table.to_str().unwrap()])
        .assert()
        .success();
    let evaluated = |model: &std::path::Path| {
        json_of(&[
            "evaluate",
            "--model",
            model.to_str().unwrap(),
            "--param",
            "max_episode_steps=2000",
            "--episodes",
            "100",
            "--seed",
            "1000000000",
        ])
    };
    let dqn = evaluated(&run.join("best"));
    let dqn_run = &long["cells"][1]["outcomes"][0];
    assert_eq!(dqn_run["seed"], 1);
    assert_eq!(dqn_run["changed_score"]["mean"], dqn["mean"], "{dqn}");
    assert_eq!(
        dqn_run["changed_score"]["share_succeeded"],
        dqn["share_succeeded"]
    );
    let q = evaluated(&table);
    let q_run = &long["cells"][0]["outcomes"][1];
    assert_eq!(q_run["seed"], 2);
    assert_eq!(q_run["changed_score"]["mean"], q["mean"], "{q}");
    // PPO's, its best/ model.
    let run = dir.path().join("ppo");
    cartpole()
        .args(["train-pg", "--seed", "2", "--out", run.to_str().unwrap()])
        .assert()
        .success();
    let ppo = evaluated(&run.join("best"));
    let ppo_run = &long["cells"][2]["outcomes"][1];
    assert_eq!(ppo_run["seed"], 2);
    assert_eq!(ppo_run["changed_score"]["mean"], ppo["mean"], "{ppo}");
    // Its own table; every other figure is the plain benchmark's.
    let changed = &long["cells"][1]["changed"];
    assert_eq!(changed["runs"], 2);
    let all = long["cells"][1]["outcomes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|o| o["changed_score"]["share_succeeded"] == 1.0)
        .count();
    assert_eq!(changed["all_succeeded"], all);
    let p = &long["changed_improvements"][0];
    assert_eq!(
        (&p["y"], &p["per_task"][0][0]),
        (&json!("tabular Q-learning"), &json!("cartpole"))
    );
    let mut stripped = long.clone();
    for key in ["score_on", "changed_improvements"] {
        stripped.as_object_mut().unwrap().remove(key);
    }
    for cell in stripped["cells"].as_array_mut().unwrap() {
        cell.as_object_mut().unwrap().remove("changed");
        for run in cell["outcomes"].as_array_mut().unwrap() {
            run.as_object_mut().unwrap().remove("changed_score");
        }
    }
    assert_eq!(stripped, plain);
    let text = cartpole().args(args).output().unwrap();
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(
        text.contains("The same models on the same episodes with max_episode_steps 2000"),
        "{text}"
    );
    // A results folder remembers what its runs were scored on.
    let results = dir.path().join("results");
    let results = results.to_str().unwrap();
    let mut recorded = args.to_vec();
    recorded.extend(["--results", results]);
    assert_eq!(untimed(json_of(&recorded)), long);
    refused(
        &[
            "benchmark",
            "--tasks",
            "cartpole",
            "--seeds",
            "1..3",
            "--results",
            results,
        ],
        "belongs to another sweep",
    );
    // A parameter one of the tasks lacks is named before anything trains.
    refused(
        &[
            "benchmark",
            "--tasks",
            "cartpole,acrobot",
            "--param",
            "masspole=0.2",
        ],
        "--param: acrobot",
    );
    // So is a step limit that would make scoring a model unbounded work.
    refused(
        &[
            "benchmark",
            "--tasks",
            "cartpole",
            "--param",
            "max_episode_steps=200000",
        ],
        "give a step limit of at most 100000",
    );
}
