//! Network checkpoints: the weights as safetensors plus a JSON file with everything needed to
//! use and trust them. The DQN writes them, and so does neuroevolution
//! ([`crate::learners::evolution`]), whose networks are of the same kind; `config` tells which
//! trained the network.
//!
//! A checkpoint folder holds `checkpoint.json` and the weights file it names
//! (`weights-<step>.safetensors`); a resumable one also names a `state-<step>/` folder with the
//! online and target networks and the optimizer as burnpack files, the replay buffer and the
//! counters and generators. Every file is written atomically, and `checkpoint.json` is written
//! last and names only files already complete, so a run killed at any moment leaves the previous
//! checkpoint loadable. The JSON records the weights file's size and FNV-1a hash, so weights
//! and metadata that do not belong together are refused.
//!
//! Tensor names in the safetensors file: `layers.{i}.weight` with shape `[inputs, outputs]` and
//! `layers.{i}.bias` with shape `[outputs]`, float32, for `i` from 0 (input layer) to the output
//! layer; Q-values are `relu(... relu(x W0 + b0) ...) Wn + bn`.

use std::path::{Path, PathBuf};

use burn::store::{ModuleSnapshot, SafetensorsStore};
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use super::config::DqnConfig;
use crate::eval::EvalSummary;
use crate::learners::evolution::EvolutionConfig;
use crate::learners::imitation::ImitationConfig;
use crate::learners::policy_gradient::PgConfig;
use crate::learners::population::network::{Outputs, QNetwork, QNetworkConfig};
use crate::rng;
use crate::store::{
    CheckpointError, DQN_FORMAT, check_format, fnv1a64, parse_model_json, shipped, write_atomic,
};
use crate::tasks::Task;

/// The Burn version this build is pinned to (Cargo.toml: `burn = "=0.22.1"`).
pub const BURN_VERSION: &str = "0.22.1";

/// The metadata file's name inside a checkpoint folder.
pub const METADATA_FILE: &str = "checkpoint.json";

/// The weights file a checkpoint uses, and how to know it is the right one.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightsFile {
    /// File name inside the checkpoint folder.
    pub file: String,
    /// Size in bytes.
    pub bytes: u64,
    /// FNV-1a 64-bit hash of the file, in hex.
    pub fnv1a64: String,
}

/// One tensor of the weights file.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TensorInfo {
    pub name: String,
    pub shape: Vec<usize>,
    pub dtype: String,
}

/// Counters at the moment a checkpoint was written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Counters {
    /// Environment steps taken.
    pub env_steps: u64,
    /// Gradient steps taken.
    pub gradient_steps: u64,
    /// Episodes finished.
    pub episodes: u64,
}

/// An evaluation made during training.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvalRecord {
    pub env_steps: u64,
    /// Training episodes finished.
    pub episodes: u64,
    pub gradient_steps: u64,
    pub wall_seconds: f64,
    /// Mean return.
    pub mean: f64,
    pub std: f64,
    /// Lowest and highest return.
    pub min: f64,
    pub max: f64,
    pub share_reaching_limit: f64,
    /// Share of episodes that succeeded by the task's measure.
    pub share_succeeded: Option<f64>,
    /// Whether the policy succeeded in every long episode of the stable check, where the
    /// evaluation reached the threshold and the config has the check.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stable_passed: Option<bool>,
}

impl EvalRecord {
    /// An evaluation summary with when it was made.
    pub fn new(counters: Counters, wall_seconds: f64, s: &EvalSummary) -> EvalRecord {
        EvalRecord {
            env_steps: counters.env_steps,
            episodes: counters.episodes,
            gradient_steps: counters.gradient_steps,
            wall_seconds,
            mean: s.mean,
            std: s.std,
            min: s.min,
            max: s.max,
            share_reaching_limit: s.share_reaching_limit,
            share_succeeded: Some(s.share_succeeded),
            stable_passed: None,
        }
    }
}

/// Which of a run's two checkpoints a folder holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The highest evaluation so far, or once the run is solved its solving one (`best/`).
    Best,
    /// The end of the run so far, with what resuming needs (`last/`).
    Last,
}

impl Role {
    /// The checkpoint's folder name inside a run folder.
    pub fn folder(self) -> &'static str {
        match self {
            Role::Best => "best",
            Role::Last => "last",
        }
    }
}

/// Safetensors bytes that are not the weights of the network their metadata describes.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WeightsError {
    #[error("it has {found} bytes but its metadata says {expected}")]
    Length { found: u64, expected: u64 },
    #[error(
        "its tensors do not fit a network with hidden layers {hidden:?}, or it is not a safetensors file ({reason})"
    )]
    Unreadable { hidden: Vec<usize>, reason: String },
    #[error(
        "its tensors do not fit a network with hidden layers {hidden:?} (missing {missing:?}, unexpected {unexpected:?}, errors {errors:?})"
    )]
    Mismatch {
        hidden: Vec<usize>,
        missing: Vec<String>,
        unexpected: Vec<String>,
        errors: Vec<String>,
    },
}

/// `checkpoint.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DqnMetadata {
    /// Always [`DQN_FORMAT`].
    pub format: String,
    /// Always [`FORMAT_VERSION`] when written by this build.
    pub format_version: u32,
    pub role: Role,
    pub crate_version: String,
    pub burn_version: String,
    /// The network's shape (also inside `config`; repeated here for readers of the weights).
    pub network: QNetworkConfig,
    /// The full training configuration.
    pub config: TrainingConfig,
    pub seed: u64,
    pub counters: Counters,
    /// The evaluation of these weights, where one was made.
    pub evaluation: Option<EvalRecord>,
    pub weights: WeightsFile,
    pub tensors: Vec<TensorInfo>,
    /// The folder with what resuming needs, for `last` checkpoints.
    pub train_state: Option<String>,
}

/// The configuration a checkpoint's network was trained with: a DQN's, a neuroevolution run's,
/// an imitation run's or a policy-gradient run's (whose network is its policy), told apart by
/// their keys (only a policy-gradient run has a `policy_network`, only imitation an `expert`;
/// of the others, only neuroevolution has a `method`).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum TrainingConfig {
    Dqn(DqnConfig),
    Evolution(EvolutionConfig),
    Imitation(ImitationConfig),
    PolicyGradient(PgConfig),
}

impl<'de> Deserialize<'de> for TrainingConfig {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error as _;
        let value = serde_json::Value::deserialize(d)?;
        if value.get("policy_network").is_some() {
            PgConfig::deserialize(value).map(TrainingConfig::PolicyGradient)
        } else if value.get("expert").is_some() {
            ImitationConfig::deserialize(value).map(TrainingConfig::Imitation)
        } else if value.get("method").is_some() {
            EvolutionConfig::deserialize(value).map(TrainingConfig::Evolution)
        } else {
            DqnConfig::deserialize(value).map(TrainingConfig::Dqn)
        }
        .map_err(D::Error::custom)
    }
}

impl TrainingConfig {
    /// The network's shape.
    pub fn network(&self) -> &QNetworkConfig {
        match self {
            TrainingConfig::Dqn(c) => &c.network,
            TrainingConfig::Evolution(c) => &c.network,
            TrainingConfig::Imitation(c) => &c.network,
            TrainingConfig::PolicyGradient(c) => &c.policy_network,
        }
    }

    /// The task trained on.
    pub fn task(&self) -> &Task {
        match self {
            TrainingConfig::Dqn(c) => &c.env,
            TrainingConfig::Evolution(c) => &c.env,
            TrainingConfig::Imitation(c) => &c.env,
            TrainingConfig::PolicyGradient(c) => &c.env,
        }
    }

    /// What trained the network: `dqn`, `cma-es`, `ga`, `bc`, `dagger`, `ppo`, `a2c`,
    /// `reinforce`, `sac` or `td3`.
    pub fn learner(&self) -> &'static str {
        match self {
            TrainingConfig::Dqn(_) => "dqn",
            TrainingConfig::Evolution(c) => c.method.name(),
            TrainingConfig::Imitation(c) => c.method.name(),
            TrainingConfig::PolicyGradient(c) => c.method.name(),
        }
    }

    /// What trained the network, as output names it: `DQN`, `CMA-ES`, `GA`, `BC`, `DAgger`,
    /// `PPO`, `A2C`, `REINFORCE`, `SAC` or `TD3`.
    pub fn label(&self) -> &'static str {
        match self {
            TrainingConfig::Dqn(_) => "DQN",
            TrainingConfig::Evolution(c) => c.method.label(),
            TrainingConfig::Imitation(c) => c.method.label(),
            TrainingConfig::PolicyGradient(c) => c.method.label(),
        }
    }

    /// Whether the network maps its observations onto [-1, 1] first.
    pub fn normalize_observations(&self) -> bool {
        match self {
            TrainingConfig::Dqn(c) => c.normalize_observations,
            TrainingConfig::Evolution(c) => c.normalize_observations,
            TrainingConfig::Imitation(c) => c.normalize_observations,
            TrainingConfig::PolicyGradient(c) => c.normalize_observations,
        }
    }

    /// What the network outputs: a value or logit per action, a Gaussian policy's mean, or
    /// SAC's mean and log standard deviation.
    pub fn outputs(&self) -> Outputs {
        match self {
            TrainingConfig::PolicyGradient(c) if c.continuous() => c.outputs(),
            _ => Outputs::Values,
        }
    }

    /// Whether the network's output is the task's continuous action (a Gaussian policy's
    /// mean, squashed or not) rather than a value per discrete action.
    pub fn continuous(&self) -> bool {
        matches!(
            self.outputs(),
            Outputs::Mean | Outputs::Squashed | Outputs::Tanh
        )
    }

    /// The bounds of the continuous action the network outputs, if it outputs one.
    pub fn continuous_bounds(&self) -> Option<(f32, f32)> {
        self.task()
            .continuous_bounds()
            .filter(|_| self.continuous())
    }

    /// The network's outputs in number: one per action, or one continuous action (with SAC's
    /// log standard deviation beside it).
    pub fn output_count(&self) -> usize {
        self.outputs().count(self.task())
    }

    /// A network of the config's shape, weights drawn from `rng`, with the config's
    /// observation scaling.
    pub fn init_network(&self, rng: &mut rng::Rng, device: &Device) -> QNetwork {
        self.network().init_outputs_for(
            self.task(),
            self.normalize_observations(),
            self.outputs(),
            rng,
            device,
        )
    }
}

/// The safetensors bytes of a network.
pub fn weights_bytes(network: &QNetwork) -> Vec<u8> {
    // One metadata entry only: the store's default entries live in a hash map, whose order would
    // make the bytes (and the recorded hash) differ between identical networks.
    let mut store = SafetensorsStore::from_bytes(None)
        .clear_metadata()
        .metadata("producer", "cartpole-rl");
    network
        .save_into(&mut store)
        .expect("an in-memory safetensors store accepts every module");
    store
        .get_bytes()
        .expect("an in-memory store holds the bytes it was given")
}

/// The tensors a network of this shape stores for `task`, with `outputs` outputs.
pub fn tensor_infos(network: &QNetworkConfig, task: &Task, outputs: usize) -> Vec<TensorInfo> {
    network
        .layer_sizes(task.obs_dim(), outputs)
        .into_iter()
        .enumerate()
        .flat_map(|(i, (fan_in, fan_out))| {
            [
                TensorInfo {
                    name: format!("layers.{i}.weight"),
                    shape: vec![fan_in, fan_out],
                    dtype: "F32".into(),
                },
                TensorInfo {
                    name: format!("layers.{i}.bias"),
                    shape: vec![fan_out],
                    dtype: "F32".into(),
                },
            ]
        })
        .collect()
}

/// Writes `weights-<step>.safetensors` into `dir` and returns its description.
pub fn write_weights(
    dir: &Path,
    network: &QNetwork,
    step: u64,
) -> Result<WeightsFile, CheckpointError> {
    let bytes = weights_bytes(network);
    let file = format!("weights-{step:09}.safetensors");
    write_atomic(&dir.join(&file), &bytes)?;
    Ok(WeightsFile {
        file,
        bytes: bytes.len() as u64,
        fnv1a64: format!("{:016x}", fnv1a64(&bytes)),
    })
}

/// What a checkpoint records besides its weights.
#[derive(Debug, Clone)]
pub struct CheckpointInfo {
    pub role: Role,
    pub config: TrainingConfig,
    pub seed: u64,
    pub counters: Counters,
    pub evaluation: Option<EvalRecord>,
    /// The folder with what resuming needs, for a DQN's and a policy-gradient run's `last`
    /// checkpoints.
    pub train_state: Option<String>,
}

impl CheckpointInfo {
    /// A checkpoint without training state whose counters are those of the evaluation it
    /// records (neuroevolution's and imitation's).
    pub fn evaluated(role: Role, config: TrainingConfig, seed: u64, record: &EvalRecord) -> Self {
        CheckpointInfo {
            role,
            config,
            seed,
            counters: Counters {
                env_steps: record.env_steps,
                gradient_steps: record.gradient_steps,
                episodes: record.episodes,
            },
            evaluation: Some(record.clone()),
            train_state: None,
        }
    }
}

/// Writes a checkpoint of `network` into `dir` (made if missing): its weights, then
/// `checkpoint.json` with `info`. Every learner of networks saves through this.
pub fn save(dir: &Path, network: &QNetwork, info: CheckpointInfo) -> Result<(), CheckpointError> {
    crate::store::create_dir_all(dir)?;
    let weights = write_weights(dir, network, info.counters.env_steps)?;
    let meta = DqnMetadata {
        format: DQN_FORMAT.into(),
        format_version: crate::store::FORMAT_VERSION,
        role: info.role,
        crate_version: env!("CARGO_PKG_VERSION").into(),
        burn_version: BURN_VERSION.into(),
        network: info.config.network().clone(),
        tensors: tensor_infos(
            info.config.network(),
            info.config.task(),
            info.config.output_count(),
        ),
        config: info.config,
        seed: info.seed,
        counters: info.counters,
        evaluation: info.evaluation,
        weights,
        train_state: info.train_state,
    };
    commit(dir, &meta)
}

/// Writes `checkpoint.json` (the commit point) and removes files of older checkpoints in `dir`.
pub fn commit(dir: &Path, metadata: &DqnMetadata) -> Result<(), CheckpointError> {
    let text = serde_json::to_string_pretty(metadata).expect("metadata always serialises");
    write_atomic(&dir.join(METADATA_FILE), text.as_bytes())?;
    let keep = [
        Some(metadata.weights.file.as_str()),
        metadata.train_state.as_deref(),
        Some(METADATA_FILE),
    ];
    if let Ok(entries) = std::fs::read_dir(dir) {
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().to_string();
            let stale = (name.starts_with("weights-") || name.starts_with("state-"))
                && !keep.contains(&Some(&name));
            if stale {
                let path = entry.path();
                let _ = if path.is_dir() {
                    std::fs::remove_dir_all(path)
                } else {
                    std::fs::remove_file(path)
                };
            }
        }
    }
    Ok(())
}

/// Where a model path's `checkpoint.json` is: the file itself, `DIR/checkpoint.json`, or for a
/// training output folder `DIR/best/checkpoint.json` (falling back to `DIR/last`).
pub fn metadata_path(path: &Path) -> PathBuf {
    if !shipped::is_dir(path) {
        return path.to_path_buf();
    }
    for candidate in [
        path.join(METADATA_FILE),
        path.join("best").join(METADATA_FILE),
        path.join("last").join(METADATA_FILE),
    ] {
        if shipped::is_file(&candidate) {
            return candidate;
        }
    }
    path.join(METADATA_FILE)
}

/// Reads and checks `checkpoint.json`.
pub fn read_metadata(path: &Path) -> Result<DqnMetadata, CheckpointError> {
    let bytes = shipped::read(path).map_err(|source| CheckpointError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    metadata_from_slice(&bytes, path)
}

/// Parses and checks the bytes of a `checkpoint.json` read from `path` (named in errors). A
/// file whose tensors would not fit in its weights file is refused here, before any network is
/// made for it.
pub fn metadata_from_slice(bytes: &[u8], path: &Path) -> Result<DqnMetadata, CheckpointError> {
    let mut value = parse_model_json(bytes, path)?;
    check_format(path, &value, DQN_FORMAT)?;
    crate::store::upgrade::checkpoint(&mut value);
    let meta: DqnMetadata =
        serde_json::from_value(value).map_err(|e| CheckpointError::Corrupt {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
    if &meta.network != meta.config.network() {
        return Err(CheckpointError::Corrupt {
            path: path.to_path_buf(),
            reason: "its \"network\" differs from \"config.network\"".into(),
        });
    }
    // The network and the task must be sound to make a network for them; the training
    // settings are checked only when a run trains (so models trained under older rules load).
    let unsound = match (
        meta.config.network().validate(),
        meta.config.task().validate(),
    ) {
        (Err(e), _) => Some(e.to_string()),
        (_, Err(e)) => Some(e.to_string()),
        _ => None,
    };
    if let Some(e) = unsound {
        return Err(CheckpointError::Corrupt {
            path: path.to_path_buf(),
            reason: format!("its config is not valid: {e}"),
        });
    }
    if meta.tensors
        != tensor_infos(
            &meta.network,
            meta.config.task(),
            meta.config.output_count(),
        )
    {
        return Err(CheckpointError::Corrupt {
            path: path.to_path_buf(),
            reason: format!(
                "its tensor list does not match a network with hidden layers {:?} for task {}",
                meta.network.hidden,
                meta.config.task().name()
            ),
        });
    }
    let values: u64 = meta
        .tensors
        .iter()
        .map(|t| t.shape.iter().map(|&d| d as u64).product::<u64>())
        .sum();
    if values.saturating_mul(4) > meta.weights.bytes {
        return Err(CheckpointError::Corrupt {
            path: path.to_path_buf(),
            reason: format!(
                "its network has {values} weights ({} bytes as f32) but its weights file is said to hold {} bytes",
                values.saturating_mul(4),
                meta.weights.bytes
            ),
        });
    }
    Ok(meta)
}

/// A loaded checkpoint: its metadata and its network on `device`.
#[derive(Debug)]
pub struct LoadedDqn {
    pub metadata: DqnMetadata,
    pub metadata_path: PathBuf,
    pub network: QNetwork,
}

/// The network `metadata` describes, with its weights from the safetensors `bytes` (checked
/// to hold exactly the network's tensors). The bytes must be as long as the metadata says, so
/// no network larger than the file is made.
pub fn network_from_safetensors(
    metadata: &DqnMetadata,
    bytes: Vec<u8>,
    device: &Device,
) -> Result<QNetwork, WeightsError> {
    if bytes.len() as u64 != metadata.weights.bytes {
        return Err(WeightsError::Length {
            found: bytes.len() as u64,
            expected: metadata.weights.bytes,
        });
    }
    let mut network = metadata.config.init_network(&mut rng::seeded(0), device);
    let mut store = SafetensorsStore::from_bytes(Some(bytes));
    let applied = network
        .load_from(&mut store)
        .map_err(|e| WeightsError::Unreadable {
            hidden: metadata.network.hidden.clone(),
            reason: e.to_string(),
        })?;
    if !applied.errors.is_empty() || !applied.missing.is_empty() || !applied.unused.is_empty() {
        return Err(WeightsError::Mismatch {
            hidden: metadata.network.hidden.clone(),
            missing: applied.missing.iter().map(|m| m.0.clone()).collect(),
            unexpected: applied.unused.clone(),
            errors: applied.errors.iter().map(|e| e.to_string()).collect(),
        });
    }
    Ok(network)
}

/// Loads a checkpoint's network, checking the weights against the metadata.
pub fn load(path: &Path, device: &Device) -> Result<LoadedDqn, CheckpointError> {
    let metadata_path = metadata_path(path);
    let metadata = read_metadata(&metadata_path)?;
    let dir = metadata_path.parent().unwrap_or(Path::new("."));
    let weights_path = dir.join(&metadata.weights.file);
    let bytes = shipped::read(&weights_path).map_err(|source| CheckpointError::Read {
        path: weights_path.clone(),
        source,
    })?;
    let corrupt = |reason: String| CheckpointError::Corrupt {
        path: weights_path.clone(),
        reason,
    };
    if bytes.len() as u64 != metadata.weights.bytes {
        return Err(corrupt(format!(
            "it has {} bytes but {} says {}: it is truncated or belongs to another checkpoint",
            bytes.len(),
            metadata_path.display(),
            metadata.weights.bytes
        )));
    }
    let hash = format!("{:016x}", fnv1a64(&bytes));
    if hash != metadata.weights.fnv1a64 {
        return Err(corrupt(format!(
            "its hash {hash} differs from the {} that {} records: the weights are damaged or do not belong to this metadata",
            metadata.weights.fnv1a64,
            metadata_path.display()
        )));
    }
    let network = network_from_safetensors(&metadata, bytes.into_owned(), device)
        .map_err(|e| corrupt(e.to_string()))?;
    Ok(LoadedDqn {
        metadata,
        metadata_path,
        network,
    })
}
