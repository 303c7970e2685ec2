//! Older layouts of the files this tool reads, upgraded to today's before they are parsed. This
//! is the one place that knows them; every reader parses today's layout only.
//!
//! The older layouts, all of format version 1, and how each reads:
//! - an `env` table without a `task` key is CartPole's (configs, and the config inside a
//!   checkpoint or a Q-table file);
//! - a tabular config's `solved_length` is its `solved_return`;
//! - a Q-table file's result without `episode_returns` takes each episode's length as its return
//!   (as CartPole pays);
//! - an evaluation record without `episodes` records 0, without `share_succeeded` null;
//! - a training state's `progress.json` with a bare episode under `env` holds a CartPole
//!   environment, and one with `task_env` another task's, tagged;
//! - a training state's `replay.bin` that begins `CPRLRPL1` holds CartPole's 4 observed values
//!   a row, with no width recorded.

use serde_json::Value;

/// The task a table without a `task` key was written for.
const CARTPOLE: &str = "cartpole";

/// The row width of a `replay.bin` whose header is an older one, or `None` for any other header.
pub fn replay_width(magic: &[u8; 8]) -> Option<usize> {
    (magic == b"CPRLRPL1").then_some(4)
}

/// A config table (TOML, before it is typed): its `[env]` names its task, and `solved_length`
/// is `solved_return`.
pub fn config_table(table: &mut toml::Table) {
    if let Some(toml::Value::Table(env)) = table.get_mut("env")
        && !env.contains_key("task")
    {
        env.insert("task".into(), toml::Value::String(CARTPOLE.into()));
    }
    if !table.contains_key("solved_return")
        && let Some(v) = table.remove("solved_length")
    {
        table.insert("solved_return".into(), v);
    }
}

/// A config inside a JSON file, upgraded as [`config_table`] upgrades a TOML one.
fn config_json(config: &mut Value) {
    let Some(config) = config.as_object_mut() else {
        return;
    };
    if let Some(Value::Object(env)) = config.get_mut("env")
        && !env.contains_key("task")
    {
        env.insert("task".into(), CARTPOLE.into());
    }
    if !config.contains_key("solved_return")
        && let Some(v) = config.remove("solved_length")
    {
        config.insert("solved_return".into(), v);
    }
}

/// An evaluation record (or null).
fn eval_record(record: &mut Value) {
    if let Some(r) = record.as_object_mut() {
        r.entry("episodes").or_insert(Value::from(0u64));
        r.entry("share_succeeded").or_insert(Value::Null);
    }
}

/// A DQN checkpoint's `checkpoint.json`.
pub fn checkpoint(value: &mut Value) {
    if let Some(config) = value.get_mut("config") {
        config_json(config);
    }
    if let Some(evaluation) = value.get_mut("evaluation") {
        eval_record(evaluation);
    }
}

/// A Q-table file.
pub fn q_table_file(value: &mut Value) {
    if let Some(config) = value.get_mut("config") {
        config_json(config);
    }
    if let Some(Value::Object(result)) = value.get_mut("result")
        && !result.contains_key("episode_returns")
    {
        let returns: Vec<Value> = match result.get("episode_lengths") {
            Some(Value::Array(lengths)) => lengths
                .iter()
                .map(|l| l.as_f64().map_or(Value::Null, Value::from))
                .collect(),
            _ => Vec::new(),
        };
        result.insert("episode_returns".into(), Value::Array(returns));
    }
}

/// Why a training state's `progress.json` cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ProgressError {
    #[error("{0}")]
    Json(serde_json::Error),
    #[error("env: {0}")]
    Env(serde_json::Error),
    #[error("progress: {0}")]
    Progress(serde_json::Error),
    #[error("it must hold exactly one of `env` and `task_env`")]
    EnvPlace,
}

/// A training state's `progress.json` (its bytes, since its generators' 128-bit states do not fit
/// a [`Value`]); refuses one that keeps its environment in both places or in neither.
pub fn progress(bytes: &[u8]) -> Result<Vec<u8>, ProgressError> {
    use serde_json::value::RawValue;
    #[derive(serde::Deserialize)]
    struct Parts<'a> {
        #[serde(borrow)]
        progress: &'a RawValue,
        #[serde(borrow, default)]
        env: Option<&'a RawValue>,
        #[serde(borrow, default)]
        task_env: Option<&'a RawValue>,
        #[serde(borrow)]
        rng: &'a RawValue,
    }
    let parts: Parts = serde_json::from_slice(bytes).map_err(ProgressError::Json)?;
    let env = match (parts.env, parts.task_env) {
        (Some(env), None) => {
            let keys: std::collections::BTreeMap<String, serde::de::IgnoredAny> =
                serde_json::from_str(env.get()).map_err(ProgressError::Env)?;
            if keys.contains_key("params") {
                format!("{{\"{CARTPOLE}\":{}}}", env.get())
            } else {
                env.get().to_string()
            }
        }
        (None, Some(env)) => env.get().to_string(),
        _ => return Err(ProgressError::EnvPlace),
    };
    let mut progress: Value =
        serde_json::from_str(parts.progress.get()).map_err(ProgressError::Progress)?;
    if let Some(progress) = progress.as_object_mut() {
        if let Some(Value::Array(evaluations)) = progress.get_mut("evaluations") {
            evaluations.iter_mut().for_each(eval_record);
        }
        for key in ["best", "solved_at"] {
            if let Some(record) = progress.get_mut(key) {
                eval_record(record);
            }
        }
    }
    Ok(format!(
        "{{\"progress\":{progress},\"env\":{env},\"rng\":{}}}",
        parts.rng.get()
    )
    .into_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_bare_cartpole_episode_is_tagged_and_a_task_env_moves_to_env() {
        let up = |v: Value| -> Value {
            serde_json::from_slice(&progress(v.to_string().as_bytes()).unwrap()).unwrap()
        };
        let old = up(json!({"progress": {}, "env": {"params": {}, "state": [0.0]}, "rng": {}}));
        assert_eq!(old["env"]["cartpole"]["state"], json!([0.0]));
        let other = up(json!({"progress": {}, "task_env": {"acrobot": {"params": {}}}, "rng": 1}));
        assert_eq!(other["env"]["acrobot"], json!({"params": {}}));
        assert!(other.get("task_env").is_none());
        let both = json!({"progress": {}, "env": {"params": {}}, "task_env": {}, "rng": 1});
        assert!(progress(both.to_string().as_bytes()).is_err());
        let today = up(json!({"progress": {}, "env": {"acrobot": {"params": {}}}, "rng": 1}));
        assert_eq!(today["env"]["acrobot"], json!({"params": {}}));
        // A generator's 128-bit state passes through as written.
        let big = r#"{"progress":{},"env":{"params":{},"rng":340282366920938463463374607431768211455},"rng":1}"#;
        let text = String::from_utf8(progress(big.as_bytes()).unwrap()).unwrap();
        assert!(
            text.contains("340282366920938463463374607431768211455"),
            "{text}"
        );
    }

    #[test]
    fn an_env_table_without_a_task_is_cartpoles_and_solved_length_is_solved_return() {
        let mut t: toml::Table =
            toml::from_str("solved_length = 30\n[env]\nlength = 0.6\n").unwrap();
        config_table(&mut t);
        assert_eq!(t["env"]["task"].as_str(), Some("cartpole"));
        assert_eq!(t["solved_return"].as_integer(), Some(30));
        assert!(!t.contains_key("solved_length"));
        let mut named: toml::Table = toml::from_str("[env]\ntask = \"acrobot\"\n").unwrap();
        config_table(&mut named);
        assert_eq!(named["env"]["task"].as_str(), Some("acrobot"));
    }

    #[test]
    fn old_evaluations_and_results_gain_their_later_fields() {
        let mut c = json!({"config": {"env": {}}, "evaluation": {"mean": 1.0}});
        checkpoint(&mut c);
        assert_eq!(c["config"]["env"]["task"], "cartpole");
        assert_eq!(c["evaluation"]["episodes"], 0);
        assert_eq!(c["evaluation"]["share_succeeded"], Value::Null);
        let mut q = json!({"config": {}, "result": {"episode_lengths": [3, 5]}});
        q_table_file(&mut q);
        assert_eq!(q["result"]["episode_returns"], json!([3.0, 5.0]));
    }
}
