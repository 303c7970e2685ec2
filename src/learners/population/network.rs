//! The Q-network: a multilayer perceptron from the task's observations to one Q-value per
//! action.

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use crate::rng::{self, Rng};

/// A layer of `fan_in` inputs and `fan_out` outputs from its weights (row-major
/// `[fan_in, fan_out]`) and biases, on `device`.
pub(crate) fn linear(
    weight: Vec<f32>,
    bias: Vec<f32>,
    fan_in: usize,
    fan_out: usize,
    device: &Device,
) -> Linear {
    Linear {
        weight: Param::from_data(TensorData::new(weight, [fan_in, fan_out]), device),
        bias: Some(Param::from_data(TensorData::new(bias, [fan_out]), device)),
    }
}

/// The hidden layers' nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Activation {
    /// max(0, x): the report's choice.
    #[default]
    Relu,
    /// tanh(x): the report tried it too.
    Tanh,
}

/// How the weights are drawn at the start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Init {
    /// PyTorch's `nn.Linear` default: weights and biases U(-1/sqrt(fan_in), 1/sqrt(fan_in)).
    #[default]
    TorchDefault,
    /// Keras' `Dense` default, as in the report: Glorot-uniform weights, zero biases.
    GlorotUniform,
    /// Stable-Baselines3's actor-critic default (`ortho_init`): every weight matrix orthogonal
    /// (as `torch.nn.init.orthogonal_` makes it, from standard normal draws), scaled by sqrt(2)
    /// in the hidden layers and in the output layer by 0.01 for a policy's logits and by 1
    /// otherwise (a value or Q-network); zero biases.
    Orthogonal,
}

/// What a network's outputs are, which SB3's orthogonal initialisation scales differently.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outputs {
    /// Q-values or a state value.
    Values,
    /// A policy's action logits.
    Logits,
    /// A Gaussian policy's mean of the task's continuous action (one output).
    Mean,
    /// SAC's actor: a Gaussian's mean and log standard deviation (two outputs) of the action
    /// before it is squashed by tanh and scaled to the task's bounds.
    Squashed,
    /// TD3's actor: the action before it is squashed by tanh and scaled to the task's bounds
    /// (one output).
    Tanh,
}

impl Outputs {
    /// How many outputs a network of this kind has for `task`.
    pub fn count(self, task: &crate::tasks::Task) -> usize {
        match self {
            Outputs::Squashed => 2,
            Outputs::Mean | Outputs::Tanh => 1,
            Outputs::Values | Outputs::Logits => task.actions(),
        }
    }
}

/// The network's shape.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QNetworkConfig {
    /// Widths of the hidden layers (the report's 24, 24).
    pub hidden: Vec<usize>,
    /// Nonlinearity after every hidden layer; the output is linear.
    pub activation: Activation,
    /// Weight initialisation.
    pub init: Init,
}

impl Default for QNetworkConfig {
    fn default() -> Self {
        QNetworkConfig {
            hidden: vec![24, 24],
            activation: Activation::Relu,
            init: Init::TorchDefault,
        }
    }
}

/// A network shape that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NetworkError {
    #[error("network.hidden[{layer}] is {width}; widths must be 1 to 65536")]
    Width { layer: usize, width: usize },
    #[error("network.hidden has {0} layers; at most 16 are allowed")]
    Depth(usize),
}

impl QNetworkConfig {
    /// Every layer's `(inputs, outputs)`, input layer first, for `inputs` observed values and
    /// `outputs` actions.
    pub fn layer_sizes(&self, inputs: usize, outputs: usize) -> Vec<(usize, usize)> {
        let mut widths = vec![inputs];
        widths.extend(&self.hidden);
        widths.push(outputs);
        widths.windows(2).map(|w| (w[0], w[1])).collect()
    }

    /// Checks the shape.
    pub fn validate(&self) -> Result<(), NetworkError> {
        if let Some(layer) = self.hidden.iter().position(|&w| w == 0 || w > 65_536) {
            return Err(NetworkError::Width {
                layer,
                width: self.hidden[layer],
            });
        }
        if self.hidden.len() > 16 {
            return Err(NetworkError::Depth(self.hidden.len()));
        }
        Ok(())
    }

    /// A network from `inputs` observed values to `outputs` Q-values with weights drawn from
    /// `rng`, on `device`. Drawing the weights from the crate's own generator makes
    /// initialisation identical on every backend and every run with a seed.
    pub fn init(&self, inputs: usize, outputs: usize, rng: &mut Rng, device: &Device) -> QNetwork {
        self.init_outputs(inputs, outputs, Outputs::Values, rng, device)
    }

    /// [`QNetworkConfig::init`] for a network whose outputs are `kind`.
    pub fn init_outputs(
        &self,
        inputs: usize,
        outputs: usize,
        kind: Outputs,
        rng: &mut Rng,
        device: &Device,
    ) -> QNetwork {
        let sizes = self.layer_sizes(inputs, outputs);
        let last = sizes.len() - 1;
        let layers = sizes
            .into_iter()
            .enumerate()
            .map(|(k, (fan_in, fan_out))| {
                let mut draw = |n: usize, bound: f64| -> Vec<f32> {
                    (0..n)
                        .map(|_| rng::uniform(rng, -bound, bound) as f32)
                        .collect()
                };
                let (weight, bias) = match self.init {
                    Init::TorchDefault => {
                        let k = 1.0 / (fan_in as f64).sqrt();
                        (draw(fan_in * fan_out, k), draw(fan_out, k))
                    }
                    Init::GlorotUniform => {
                        let bound = (6.0 / (fan_in + fan_out) as f64).sqrt();
                        (draw(fan_in * fan_out, bound), draw(fan_out, 0.0))
                    }
                    Init::Orthogonal => {
                        let gain = match (k == last, kind) {
                            (false, _) => std::f64::consts::SQRT_2,
                            (
                                true,
                                Outputs::Logits | Outputs::Mean | Outputs::Squashed | Outputs::Tanh,
                            ) => 0.01,
                            (true, Outputs::Values) => 1.0,
                        };
                        (orthogonal(fan_in, fan_out, gain, rng), vec![0.0; fan_out])
                    }
                };
                linear(weight, bias, fan_in, fan_out, device)
            })
            .collect();
        QNetwork {
            layers,
            activation: self.activation,
            input: None,
        }
    }
}

impl QNetworkConfig {
    /// A network for `task` ([`QNetworkConfig::init`] from its observations to its actions),
    /// its observations first mapped from their plausible ranges onto [-1, 1] when `normalize`
    /// is set: what every learner's config starts from.
    pub fn init_for(
        &self,
        task: &crate::tasks::Task,
        normalize: bool,
        rng: &mut Rng,
        device: &Device,
    ) -> QNetwork {
        self.init_outputs_for(task, normalize, Outputs::Values, rng, device)
    }

    /// [`QNetworkConfig::init_for`] for a network whose outputs are `kind`: one per action,
    /// or for a mean the one continuous action.
    pub fn init_outputs_for(
        &self,
        task: &crate::tasks::Task,
        normalize: bool,
        kind: Outputs,
        rng: &mut Rng,
        device: &Device,
    ) -> QNetwork {
        let mut net = self.init_outputs(task.obs_dim(), kind.count(task), kind, rng, device);
        if normalize {
            net.input = Some(InputScale::onto_unit(task.obs_ranges()));
        }
        net
    }
}

/// A `[fan_in, fan_out]` weight (row-major) whose `fan_out x fan_in` matrix, as PyTorch holds a
/// layer's weight, is what `torch.nn.init.orthogonal_(w, gain)` makes of standard normal draws
/// (these from `rng`, row by row): the draws as a tall matrix (transposed if wide), its QR
/// factor Q with R's diagonal made positive (modified Gram-Schmidt, each column orthogonalised
/// twice, in f64), transposed back if wide, times `gain`.
fn orthogonal(fan_in: usize, fan_out: usize, gain: f64, rng: &mut Rng) -> Vec<f32> {
    let (rows, cols) = (fan_out, fan_in);
    let draws: Vec<f64> = (0..rows * cols)
        .map(|_| rng::standard_normal(rng))
        .collect();
    // The tall matrix, column by column: n entries per column, k columns, n >= k.
    let wide = rows < cols;
    let (n, k) = if wide { (cols, rows) } else { (rows, cols) };
    let at = |i: usize, j: usize| -> f64 {
        // Entry (i, j) of the tall matrix.
        if wide {
            draws[j * cols + i]
        } else {
            draws[i * cols + j]
        }
    };
    let mut q: Vec<Vec<f64>> = Vec::with_capacity(k);
    for j in 0..k {
        let mut v: Vec<f64> = (0..n).map(|i| at(i, j)).collect();
        for _ in 0..2 {
            for u in &q {
                let dot: f64 = u.iter().zip(&v).map(|(a, b)| a * b).sum();
                for (x, a) in v.iter_mut().zip(u) {
                    *x -= dot * a;
                }
            }
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        for x in &mut v {
            *x /= norm;
        }
        q.push(v);
    }
    // Torch's (row, col) entry of the result, then our layout: weight[in][out] = torch[out][in].
    let torch = |r: usize, c: usize| -> f64 { if wide { q[r][c] } else { q[c][r] } };
    let mut weight = vec![0.0f32; fan_in * fan_out];
    for i in 0..fan_in {
        for o in 0..fan_out {
            weight[i * fan_out + o] = (gain * torch(o, i)) as f32;
        }
    }
    weight
}

/// A fixed affine map of the observation before the first layer: `(x - offset) * scale`.
#[derive(Debug, Clone, PartialEq)]
pub struct InputScale {
    pub offset: Vec<f32>,
    pub scale: Vec<f32>,
}

impl InputScale {
    /// The map that sends each range `(lo, hi)` onto [-1, 1].
    pub fn onto_unit(ranges: &[(f64, f64)]) -> InputScale {
        InputScale {
            offset: ranges
                .iter()
                .map(|(lo, hi)| ((lo + hi) / 2.0) as f32)
                .collect(),
            scale: ranges
                .iter()
                .map(|(lo, hi)| (2.0 / (hi - lo)) as f32)
                .collect(),
        }
    }

    /// Scales row-major observations of this map's width in place.
    pub fn apply(&self, observations: &mut [f32]) {
        for row in observations.chunks_exact_mut(self.offset.len()) {
            for ((v, o), k) in row.iter_mut().zip(&self.offset).zip(&self.scale) {
                *v = (*v - o) * k;
            }
        }
    }
}

/// `tau * online + (1 - tau) * target`, the online tensor taken without autodiff: one tensor's
/// soft target update.
pub(crate) fn blend<const D: usize>(target: Tensor<D>, online: Tensor<D>, tau: f64) -> Tensor<D> {
    online
        .without_autodiff()
        .mul_scalar(tau)
        .add(target.mul_scalar(1.0 - tau))
}

/// The Q-network. Layer `i` stores `weight` as `[inputs, outputs]` and computes `x W + b`.
#[derive(Module, Debug)]
pub struct QNetwork {
    /// Hidden layers, then the linear output layer.
    pub layers: Vec<Linear>,
    /// Nonlinearity after every hidden layer.
    #[module(skip)]
    pub activation: Activation,
    /// The observation's scaling, if the config asks for one, applied by [`QNetwork::input`] (not
    /// a weight: it follows from the task and the config, so checkpoints do not store it).
    #[module(skip)]
    pub input: Option<InputScale>,
}

impl QNetwork {
    /// Observed values the network reads.
    pub fn inputs(&self) -> usize {
        self.layers[0].weight.dims()[0]
    }

    /// Q-values it outputs: one per action.
    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1].weight.dims()[1]
    }

    /// The network's input for a row-major `[rows, inputs]` batch of observations: each value
    /// scaled as the config asks (in place, before the tensor is made, so that the scaling costs
    /// no tensor operations in the training loop), as a tensor on `device`.
    pub fn input(&self, mut observations: Vec<f32>, rows: usize, device: &Device) -> Tensor<2> {
        if let Some(s) = &self.input {
            s.apply(&mut observations);
        }
        Tensor::<2>::from_data(TensorData::new(observations, [rows, self.inputs()]), device)
    }

    /// Q-values for a batch of inputs (observations through [`QNetwork::input`]).
    ///
    /// # Shapes
    /// - input: `[batch, inputs]`
    /// - output: `[batch, actions]`
    pub fn forward(&self, input: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        let mut x = input;
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(x);
            if i < last {
                x = match self.activation {
                    Activation::Relu => burn::tensor::activation::relu(x),
                    Activation::Tanh => burn::tensor::activation::tanh(x),
                };
            }
        }
        x
    }

    /// `tau * online + (1 - tau) * self`, layer by layer (a soft target update).
    pub fn soft_update(self, online: &QNetwork, tau: f64) -> QNetwork {
        let layers = self
            .layers
            .into_iter()
            .zip(&online.layers)
            .map(|(t, o)| Linear {
                weight: Param::from_tensor(blend(t.weight.val(), o.weight.val(), tau)),
                bias: t
                    .bias
                    .zip(o.bias.as_ref())
                    .map(|(tb, ob)| Param::from_tensor(blend(tb.val(), ob.val(), tau))),
            })
            .collect();
        QNetwork {
            layers,
            activation: self.activation,
            input: self.input,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orthogonal_init_gives_orthogonal_weights_scaled_by_their_gains_and_zero_biases() {
        let device = Device::flex();
        let config = QNetworkConfig {
            hidden: vec![64, 3],
            activation: Activation::Tanh,
            init: Init::Orthogonal,
        };
        // Layers whose weight, as torch holds it, is tall (64 x 4), wide (3 x 64) and square.
        let net = config.init_outputs(4, 3, Outputs::Logits, &mut rng::seeded(7), &device);
        let gains = [std::f64::consts::SQRT_2, std::f64::consts::SQRT_2, 0.01];
        let value = config.init(4, 3, &mut rng::seeded(7), &device);
        let layers = net.layers.iter().zip(gains);
        for (layer, gain) in layers.chain([(&value.layers[2], 1.0)]) {
            let [fan_in, fan_out] = layer.weight.dims();
            let w: Vec<f64> = layer
                .weight
                .val()
                .into_data()
                .try_to_vec::<f32>()
                .unwrap()
                .into_iter()
                .map(f64::from)
                .collect();
            // Orthonormal rows or columns, whichever are fewer, once the gain is divided out.
            let (count, len) = (fan_in.min(fan_out), fan_in.max(fan_out));
            let vector = |a: usize, t: usize| -> f64 {
                let (i, o) = if fan_in <= fan_out { (a, t) } else { (t, a) };
                w[i * fan_out + o] / gain
            };
            for a in 0..count {
                for b in 0..count {
                    let dot: f64 = (0..len).map(|t| vector(a, t) * vector(b, t)).sum();
                    let want = if a == b { 1.0 } else { 0.0 };
                    assert!(
                        (dot - want).abs() < 1e-5,
                        "{fan_in}x{fan_out}: {a}.{b} = {dot}"
                    );
                }
            }
            let bias = layer.bias.as_ref().unwrap().val().into_data();
            assert!(bias.try_to_vec::<f32>().unwrap().iter().all(|&b| b == 0.0));
        }
        // The same seed draws the same network; another seed another.
        let again = config.init_outputs(4, 3, Outputs::Logits, &mut rng::seeded(7), &device);
        let other = config.init_outputs(4, 3, Outputs::Logits, &mut rng::seeded(8), &device);
        let weights = |n: &QNetwork| {
            n.layers[0]
                .weight
                .val()
                .into_data()
                .try_to_vec::<f32>()
                .unwrap()
        };
        assert_eq!(weights(&net), weights(&again));
        assert_ne!(weights(&net), weights(&other));
        // The output layer's gain is the only difference between the two kinds.
        assert_eq!(weights(&net), weights(&value));
    }

    #[test]
    fn input_scaling_maps_each_range_onto_minus_one_to_one_and_survives_valid() {
        let s = InputScale::onto_unit(&[(-1.2, 0.6), (-0.07, 0.07)]);
        let map = |v: [f32; 2]| {
            [
                (v[0] - s.offset[0]) * s.scale[0],
                (v[1] - s.offset[1]) * s.scale[1],
            ]
        };
        assert!((map([-1.2, -0.07])[0] + 1.0).abs() < 1e-6);
        assert!((map([0.6, 0.07])[1] - 1.0).abs() < 1e-6);
        let device = Device::flex();
        let config = QNetworkConfig::default();
        let plain = config.init(2, 3, &mut rng::seeded(4), &device);
        let mut scaled = config.init(2, 3, &mut rng::seeded(4), &device.clone().autodiff());
        scaled.input = Some(s.clone());
        let x = [-0.5f32, 0.01];
        let q = |net: &QNetwork, v: [f32; 2]| {
            let t = net.input(v.to_vec(), 1, &device);
            net.forward(t).into_data().try_to_vec::<f32>().unwrap()
        };
        let valid = scaled.valid();
        assert_eq!(
            valid.input.as_ref(),
            Some(&s),
            "the inference copy keeps the scaling"
        );
        let (a, b) = (q(&valid, x), q(&plain, map(x)));
        for (a, b) in a.iter().zip(&b) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }
}
