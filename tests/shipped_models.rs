//! The models under models/ load, still do what models/README.md says they do, and the CartPole
//! DQN is made again byte for byte by the command its record gives (the other models are made
//! again by `scripts/rebuild_models.py`).

use assert_cmd::Command;

/// Runs `cartpole ARGS` in `dir`, which must succeed, and returns what it printed.
fn cartpole<S: AsRef<std::ffi::OsStr>>(dir: &std::path::Path, args: &[S]) -> Vec<u8> {
    let out = Command::cargo_bin("cartpole")
        .unwrap()
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

fn evaluate(args: &[&str]) -> serde_json::Value {
    let args = [&["evaluate"], args, &["--json"]].concat();
    let out = cartpole(std::path::Path::new(env!("CARGO_MANIFEST_DIR")), &args);
    serde_json::from_slice(&out).unwrap()
}

/// Evaluates a shipped DQN on the seeds of its recorded evaluation and checks it gives the same
/// figures; returns the evaluation on `evaluate`'s default (unseen) seeds.
fn reproduces_its_recorded_evaluation(dir: &str, env: &str) -> serde_json::Value {
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                .join(dir)
                .join("checkpoint.json"),
        )
        .unwrap(),
    )
    .unwrap();
    let seed = meta["config"]["eval_seed"].as_u64().unwrap().to_string();
    let episodes = meta["config"]["eval_episodes"]
        .as_u64()
        .unwrap()
        .to_string();
    let eval = evaluate(&["--model", dir, "--seed", &seed, "--episodes", &episodes]);
    assert_eq!(eval["env"], env);
    assert_eq!(eval["mean"], meta["evaluation"]["mean"]);
    // Older files record the shortest episode as an integer; it is the lowest return.
    assert_eq!(eval["min"].as_f64(), meta["evaluation"]["min"].as_f64());
    evaluate(&["--model", dir])
}

#[test]
fn the_shipped_dqn_reproduces_its_recorded_evaluation() {
    let unseen = reproduces_its_recorded_evaluation("models/dqn-cartpole-v1", "cartpole");
    assert_eq!(
        unseen["mean"], 500.0,
        "models/README.md records this figure"
    );
    // It keeps the pole up on 10,000-step episodes, with and without pushes, as its README says.
    let long = ["--param", "max_episode_steps=10000"];
    let pushes = ["--push-probability", "0.05", "--push-force", "20"];
    for extra in [&[][..], &pushes[..]] {
        let args = [&["--model", "models/dqn-cartpole-v1"], &long[..], extra].concat();
        let eval = evaluate(&args);
        assert_eq!(eval["share_reaching_limit"], 1.0, "{extra:?}");
    }
}

#[test]
fn the_shipped_acrobot_dqn_reaches_the_goal_as_recorded() {
    let unseen = reproduces_its_recorded_evaluation("models/dqn-acrobot-v1", "acrobot");
    assert_eq!(
        unseen["mean"], -92.03,
        "its mean over evaluate's default seeds"
    );
    assert_eq!(unseen["share_succeeded"], 1.0);
}

#[test]
fn the_shipped_mountain_car_dqn_reaches_the_flag_as_recorded() {
    let unseen = reproduces_its_recorded_evaluation("models/dqn-mountain-car-v0", "mountain-car");
    assert_eq!(
        unseen["mean"], -110.4,
        "its mean over evaluate's default seeds (docs pages print it)"
    );
    assert_eq!(unseen["share_succeeded"], 1.0);
}

#[test]
fn the_shipped_swing_up_dqn_holds_the_pole_as_recorded() {
    let unseen =
        reproduces_its_recorded_evaluation("models/dqn-cartpole-swingup-v0", "cartpole-swingup");
    let mean = unseen["mean"].as_f64().unwrap();
    assert_eq!(
        format!("{mean:.2}"),
        "970.10",
        "its mean over evaluate's default seeds"
    );
    assert_eq!(unseen["share_reaching_limit"], 1.0);
}

#[test]
fn the_shipped_q_table_evaluates_as_recorded() {
    let eval = evaluate(&["--model", "models/q-table.json"]);
    assert_eq!(
        eval["mean"], 251.79,
        "its mean over evaluate's default seeds"
    );
    // models/README.md gives the range of its episodes' lengths.
    assert_eq!(
        (eval["min"].as_f64(), eval["max"].as_f64()),
        (Some(216.0), Some(290.0))
    );
    assert_eq!(eval["share_reaching_limit"], 0.0);
}

#[test]
fn a_dqn_evaluates_the_same_whatever_the_chunk_size() {
    use cartpole_rl::eval::{self, EvalOptions, disturb::Disturbance};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/dqn-acrobot-v1");
    let mut model = cartpole_rl::learners::load_model(&path).unwrap();
    let task = model.task;
    let mut run = |chunk: usize| {
        let options = EvalOptions {
            chunk,
            ..EvalOptions::default()
        };
        eval::evaluate_with(
            model.policy.as_mut(),
            &task,
            &Disturbance::NONE,
            40,
            7,
            options,
        )
    };
    let whole = run(4096);
    for chunk in [1, 6, 39] {
        assert_eq!(run(chunk), whole, "chunk {chunk}");
    }
}

/// The `cartpole` command in the ```sh block of `file`'s section for `model` (or of the whole
/// file, for a model's own README), as words.
fn recorded_command(file: &str, model: &str) -> Vec<String> {
    let text = std::fs::read_to_string(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(file))
        .unwrap();
    let section = text
        .split("\n## ")
        .find(|s| s.starts_with(&format!("`{model}/`")) || s.starts_with(&format!("`{model}`")))
        .unwrap_or(&text);
    let block = section.split("```sh\n").nth(1).expect("a sh block");
    let line = block
        .lines()
        .find(|l| l.starts_with("cartpole "))
        .expect("a cartpole command");
    line.split_whitespace().map(String::from).collect()
}

#[test]
fn the_shipped_cartpole_dqn_is_made_again_byte_for_byte_by_its_recorded_command() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let command = recorded_command("models/README.md", "dqn-cartpole-v1");
    assert_eq!(
        command,
        recorded_command("models/dqn-cartpole-v1/README.md", "dqn-cartpole-v1"),
        "the model's own README and models/README.md give one command"
    );
    let files = std::fs::read_to_string(root.join("docs/files.md")).unwrap();
    assert!(
        files.contains(&command.join(" ")),
        "docs/files.md gives the command: {}",
        command.join(" ")
    );
    let work = tempfile::tempdir().unwrap();
    cartpole(work.path(), &command[1..]);
    let at = command.iter().position(|w| w == "--out").unwrap();
    let made = work.path().join(&command[at + 1]).join("best");
    let shipped = root.join("models/dqn-cartpole-v1");
    let weights = |dir: &std::path::Path| -> Vec<(String, Vec<u8>)> {
        let mut found: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "safetensors"))
            .map(|p| {
                let name = p.file_name().unwrap().to_string_lossy().into_owned();
                (name, std::fs::read(&p).unwrap())
            })
            .collect();
        found.sort();
        found
    };
    let (made_weights, shipped_weights) = (weights(&made), weights(&shipped));
    assert_eq!(shipped_weights.len(), 1);
    assert!(
        made_weights == shipped_weights,
        "the rebuilt weights differ from models/dqn-cartpole-v1's: when the arithmetic changes on \
         purpose, ship the rebuilt models (python3 scripts/rebuild_models.py --ship)"
    );
    let record = |dir: &std::path::Path| {
        let mut v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("checkpoint.json")).unwrap()).unwrap();
        v["evaluation"]
            .as_object_mut()
            .unwrap()
            .remove("wall_seconds");
        v
    };
    assert_eq!(
        record(&made),
        record(&shipped),
        "checkpoint.json, but its wall time"
    );
}

#[test]
fn the_shipped_gaussian_ppos_act_with_their_means_as_recorded() {
    let unseen = reproduces_its_recorded_evaluation("models/ppo-pendulum-v1", "pendulum");
    assert_eq!(
        format!("{:.2}", unseen["mean"].as_f64().unwrap()),
        "-173.04",
        "models/README.md records this figure"
    );
    assert_eq!(unseen["kind"], "PPO");
    let unseen = reproduces_its_recorded_evaluation(
        "models/ppo-mountain-car-continuous-v0",
        "mountain-car-continuous",
    );
    assert_eq!(
        format!("{:.2}", unseen["mean"].as_f64().unwrap()),
        "94.05",
        "models/README.md records this figure"
    );
    assert_eq!(unseen["share_succeeded"], 1.0);
}
