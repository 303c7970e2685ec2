//! A saved network model taken out of the program: its layers as plain numbers ([`Network`]),
//! written as C99 source ([`c`]) that computes, operation for operation, what the Rust policy
//! computes, so a rig's controller acts as the model does here, or as an ONNX graph ([`onnx`])
//! for any runtime that reads one.
//!
//! Every network model the project makes (the DQN's, the neuroevolution and imitation ones and
//! the policy gradients' policies) is a stack of linear layers with one nonlinearity between
//! them and an optional affine scaling of the observation; its greedy action is the index of
//! the largest output, ties to the lowest, or for SAC's actor ([`Head::Squashed`]) the tanh of
//! its first output scaled onto the task's continuous action's bounds. The Rust policy
//! (burn-flex, whose matrix product is the `gemm` crate's) computes each layer's `x W` as a sum
//! over the inputs in ascending order, each term a fused multiply-add onto an accumulator that
//! starts at 0, and a layer of one or two inputs as its products rounded and then added
//! (`gemm`'s `gevv`); then it adds the bias; tanh is the C library's `tanhf`. An export that does the same gives the same bits where the C
//! library and the floating-point unit do. A layer of one output is refused: `gemm` sums it by
//! dot-product kernels whose order depends on the batch.

pub mod c;
pub mod onnx;

use std::path::{Path, PathBuf};

use crate::learners::dqn::checkpoint;
use crate::learners::population::network::{Activation, Outputs, QNetwork};
use crate::learners::{ModelKind, detect};
use crate::store::CheckpointError;

/// A model that cannot be exported.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(
        "'{path}' is a {kind}, not a network model: export takes a network checkpoint (train-dqn, train-ga, train-pg or train-imitation write them)"
    )]
    NotANetwork { path: PathBuf, kind: &'static str },
    #[error(
        "'{path}' has a non-finite number ({what}): a model with NaN or infinite weights cannot be exported"
    )]
    NotFinite { path: PathBuf, what: String },
    #[error(
        "'{path}' is a {learner} policy whose single output is {task}'s continuous action: a layer of one output's sums depend on the batch on the Rust side, so no export can match it (export writes networks of at least two outputs: discrete actions' values or scores, or SAC's actor); evaluate it here"
    )]
    Continuous {
        path: PathBuf,
        learner: &'static str,
        task: &'static str,
    },
    #[error(
        "'{path}' has a layer of one output (layer {layer}): its sums depend on the batch on the Rust side, so no export can match them; give hidden layers at least two units"
    )]
    WidthOne { path: PathBuf, layer: usize },
    #[error(
        "--name '{0}' is not a C identifier: give letters, digits and underscores, starting with a letter, at most 32 characters"
    )]
    Name(String),
    #[error(transparent)]
    Write(#[from] crate::store::WriteError),
    #[error(transparent)]
    Output(#[from] crate::store::output::OutputError),
}

/// One linear layer: `y = x W + b`, `W` row-major `[inputs][outputs]` as Burn stores it.
#[derive(Debug, Clone, PartialEq)]
pub struct Layer {
    pub inputs: usize,
    pub outputs: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

/// How a network's outputs become its action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Head {
    /// One output per discrete action: the action is the largest's index, ties to the lowest.
    Discrete,
    /// SAC's actor (a mean and a log standard deviation before the squashing): the action is
    /// `low + 0.5 (tanh(first output) + 1) (high - low)`, rounded to a float at every step, as
    /// SB3's `unscale_action` computes it.
    Squashed { low: f32, high: f32 },
}

/// A network model's numbers and what it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Network {
    /// Hidden layers, then the linear output layer.
    pub layers: Vec<Layer>,
    /// After every hidden layer.
    pub activation: Activation,
    /// The observation's scaling before the first layer, `(x - offset) * scale`, if any.
    pub input_scale: Option<(Vec<f32>, Vec<f32>)>,
    /// Its learner, as output names it (`DQN`, `PPO`, ...).
    pub learner: &'static str,
    /// Its task's name.
    pub task: String,
    /// The task's observed values, in order.
    pub observation: Vec<&'static str>,
    /// The task's discrete actions, in order (for a squashed head, only named in comments: its
    /// action is continuous).
    pub actions: Vec<&'static str>,
    /// How its outputs become its action.
    pub head: Head,
}

impl Network {
    /// The network of the checkpoint at `path` (its folder or its metadata file).
    pub fn load(path: &Path) -> Result<Network, ExportError> {
        let kind = detect(path)?;
        if kind != ModelKind::Dqn {
            return Err(ExportError::NotANetwork {
                path: path.to_path_buf(),
                kind: kind.name(),
            });
        }
        let device = crate::learners::dqn::config::Backend::Flex.device();
        let loaded = checkpoint::load(path, &device)?;
        let config = &loaded.metadata.config;
        let task = *config.task();
        let head = match (config.outputs(), config.continuous_bounds()) {
            (Outputs::Squashed, Some((low, high))) => Head::Squashed { low, high },
            (_, None) => Head::Discrete,
            (_, Some(_)) => {
                return Err(ExportError::Continuous {
                    path: path.to_path_buf(),
                    learner: config.label(),
                    task: task.name(),
                });
            }
        };
        let mut network = Network::of(
            &loaded.network,
            config.label(),
            task.name().to_string(),
            task.obs_names().to_vec(),
            task.action_names().to_vec(),
        );
        network.head = head;
        network.check_finite(path)?;
        if let Some(layer) = network.layers.iter().position(|l| l.outputs == 1) {
            return Err(ExportError::WidthOne {
                path: path.to_path_buf(),
                layer,
            });
        }
        Ok(network)
    }

    /// The numbers of `network`.
    pub fn of(
        network: &QNetwork,
        learner: &'static str,
        task: String,
        observation: Vec<&'static str>,
        actions: Vec<&'static str>,
    ) -> Network {
        let values = |t: burn::tensor::TensorData| -> Vec<f32> {
            t.try_to_vec::<f32>().expect("network weights are f32")
        };
        let layers = network
            .layers
            .iter()
            .map(|l| {
                let [inputs, outputs] = l.weight.dims();
                Layer {
                    inputs,
                    outputs,
                    weight: values(l.weight.val().into_data()),
                    bias: l
                        .bias
                        .as_ref()
                        .map_or_else(|| vec![0.0; outputs], |b| values(b.val().into_data())),
                }
            })
            .collect();
        Network {
            layers,
            activation: network.activation,
            input_scale: network
                .input
                .as_ref()
                .map(|s| (s.offset.clone(), s.scale.clone())),
            learner,
            task,
            observation,
            actions,
            head: Head::Discrete,
        }
    }

    /// Observed values it reads.
    pub fn inputs(&self) -> usize {
        self.layers[0].inputs
    }

    /// Outputs: one per discrete action, or SAC's two.
    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1].outputs
    }

    /// Numbers it holds: weights, biases and the scaling.
    pub fn parameters(&self) -> usize {
        let layers: usize = self
            .layers
            .iter()
            .map(|l| l.weight.len() + l.bias.len())
            .sum();
        layers
            + self
                .input_scale
                .as_ref()
                .map_or(0, |(o, s)| o.len() + s.len())
    }

    /// The widest layer's outputs (or the input, if wider): the scratch a forward pass needs.
    pub fn widest(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.outputs)
            .chain([self.inputs()])
            .max()
            .unwrap_or(1)
    }

    fn check_finite(&self, path: &Path) -> Result<(), ExportError> {
        let bad = |what: String| ExportError::NotFinite {
            path: path.to_path_buf(),
            what,
        };
        for (k, l) in self.layers.iter().enumerate() {
            if l.weight.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!("a weight of layer {k}")));
            }
            if l.bias.iter().any(|v| !v.is_finite()) {
                return Err(bad(format!("a bias of layer {k}")));
            }
        }
        if let Some((o, s)) = &self.input_scale
            && o.iter().chain(s).any(|v| !v.is_finite())
        {
            return Err(bad("the observation's scaling".into()));
        }
        Ok(())
    }
}

/// Checks that `name` is a C identifier of at most 32 characters starting with a letter.
pub fn check_name(name: &str) -> Result<(), ExportError> {
    let ok = !name.is_empty()
        && name.len() <= 32
        && name.starts_with(|c: char| c.is_ascii_alphabetic())
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if ok {
        Ok(())
    } else {
        Err(ExportError::Name(name.to_string()))
    }
}
