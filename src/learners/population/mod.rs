//! Networks of one shape, one per seed, trained as one Burn module: the shared mechanism of
//! every learner that trains many seeds at once. The network itself ([`network`]: a multilayer
//! perceptron from a task's observations to one output per action), every layer's weights
//! stacked along a leading seed axis ([`Population`]), so that a forward pass, its backward pass
//! and an Adam step of the whole population ([`adam`]) are one batched matrix product and one set
//! of elementwise operations each, and seed `i`'s slice computes exactly what seed `i`'s network
//! alone would (the DQN's population test compares the bits); and acting greedily ([`greedy`]).
//!
//! Checkpoints stay per seed and in the single network's format: [`Population::network`] cuts
//! a seed's [`QNetwork`] out, [`Population::select`] keeps the seeds that stay when others
//! leave, [`Population::stack`] puts networks back together, and [`split_optimizer`] /
//! [`stack_optimizer`] do the same to the Adam state (Burn's optimizer record, keyed by
//! parameter id, translated through the parameters' paths, which the two modules share:
//! `layers.K.weight`, `layers.K.bias`).

pub(crate) mod adam;
pub mod greedy;
pub mod network;

use std::collections::BTreeMap;

use burn::module::{Module, Param, ParamId};
use burn::optim::GradientsParams;
use burn::store::burn_pack::{self, Reader, Scalar, Writer};
use burn::tensor::{Bytes, DType, Device, Tensor, TensorData};

use burn::nn::Linear;
use network::{Activation, InputScale, QNetwork, blend};

/// One layer of every seed: `x W_i + b_i` for each seed `i`.
#[derive(Module, Debug)]
pub struct StackedLinear {
    /// `[seeds, inputs, outputs]`
    pub weight: Param<Tensor<3>>,
    /// `[seeds, 1, outputs]`
    pub bias: Param<Tensor<3>>,
}

/// The Q-networks of a population, seed axis first.
#[derive(Module, Debug)]
pub struct Population {
    pub layers: Vec<StackedLinear>,
    #[module(skip)]
    pub activation: Activation,
    #[module(skip)]
    pub input: Option<InputScale>,
}

pub(super) fn floats<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("Q-network weights are f32")
}

impl Population {
    /// The networks side by side (all of one shape, scaling and activation), on `device`.
    ///
    /// # Panics
    /// If `networks` is empty or their shapes differ (the trainer makes them from one config).
    pub fn stack(networks: &[QNetwork], device: &Device) -> Population {
        let first = &networks[0];
        let seeds = networks.len();
        let layers = (0..first.layers.len())
            .map(|k| {
                let [inputs, outputs] = first.layers[k].weight.dims();
                let mut weight = Vec::with_capacity(seeds * inputs * outputs);
                let mut bias = Vec::with_capacity(seeds * outputs);
                for net in networks {
                    let layer = &net.layers[k];
                    assert_eq!(layer.weight.dims(), [inputs, outputs], "one shape");
                    weight.extend(floats(layer.weight.val()));
                    bias.extend(floats(
                        layer.bias.as_ref().expect("layers have biases").val(),
                    ));
                }
                StackedLinear {
                    weight: Param::from_data(
                        TensorData::new(weight, [seeds, inputs, outputs]),
                        device,
                    ),
                    bias: Param::from_data(TensorData::new(bias, [seeds, 1, outputs]), device),
                }
            })
            .collect();
        Population {
            layers,
            activation: first.activation,
            input: first.input.clone(),
        }
    }

    /// Seeds in the population.
    pub fn len(&self) -> usize {
        self.layers[0].weight.dims()[0]
    }

    /// Whether it holds no seed (never, for a population made by [`Population::stack`]).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Observed values each network reads.
    pub fn inputs(&self) -> usize {
        self.layers[0].weight.dims()[1]
    }

    /// Q-values each network outputs.
    pub fn outputs(&self) -> usize {
        self.layers[self.layers.len() - 1].weight.dims()[2]
    }

    /// Seed `i`'s network, on the population's device (with new parameter ids).
    pub fn network(&self, i: usize) -> QNetwork {
        let layers = self
            .layers
            .iter()
            .map(|layer| {
                let [_, inputs, outputs] = layer.weight.dims();
                let weight = layer
                    .weight
                    .val()
                    .narrow(0, i, 1)
                    .reshape([inputs, outputs]);
                let bias = layer.bias.val().narrow(0, i, 1).reshape([outputs]);
                Linear {
                    weight: Param::from_tensor(weight),
                    bias: Some(Param::from_tensor(bias)),
                }
            })
            .collect();
        QNetwork {
            layers,
            activation: self.activation,
            input: self.input.clone(),
        }
    }

    /// The population of the seeds at `indices` (in that order), with new parameter ids.
    pub fn select(&self, indices: &[usize], device: &Device) -> Population {
        let pick = |data: Vec<f32>, block: usize| -> Vec<f32> {
            indices
                .iter()
                .flat_map(|&i| data[i * block..(i + 1) * block].iter().copied())
                .collect()
        };
        let layers = self
            .layers
            .iter()
            .map(|layer| {
                let [_, inputs, outputs] = layer.weight.dims();
                let w = pick(floats(layer.weight.val()), inputs * outputs);
                let b = pick(floats(layer.bias.val()), outputs);
                StackedLinear {
                    weight: Param::from_data(
                        TensorData::new(w, [indices.len(), inputs, outputs]),
                        device,
                    ),
                    bias: Param::from_data(TensorData::new(b, [indices.len(), 1, outputs]), device),
                }
            })
            .collect();
        Population {
            layers,
            activation: self.activation,
            input: self.input.clone(),
        }
    }

    /// The input for `rows` observations per seed (row-major `[seeds, rows, inputs]`), each
    /// value scaled as the config asks, as a tensor on `device`.
    pub fn input(&self, mut observations: Vec<f32>, rows: usize, device: &Device) -> Tensor<3> {
        let width = self.inputs();
        if let Some(s) = &self.input {
            s.apply(&mut observations);
        }
        let seeds = observations.len() / (rows * width).max(1);
        Tensor::<3>::from_data(TensorData::new(observations, [seeds, rows, width]), device)
    }

    /// Q-values of every seed's network for its own rows.
    ///
    /// # Shapes
    /// - input: `[seeds, rows, inputs]`
    /// - output: `[seeds, rows, actions]`
    pub fn forward(&self, input: Tensor<3>) -> Tensor<3> {
        let last = self.layers.len() - 1;
        let mut x = input;
        for (i, layer) in self.layers.iter().enumerate() {
            x = x.matmul(layer.weight.val()).add(layer.bias.val());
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
    pub fn soft_update(&self, online: &Population, tau: f64) -> Population {
        let layers = self
            .layers
            .iter()
            .zip(&online.layers)
            .map(|(t, o)| StackedLinear {
                weight: Param::from_tensor(blend(t.weight.val(), o.weight.val(), tau)),
                bias: Param::from_tensor(blend(t.bias.val(), o.bias.val(), tau)),
            })
            .collect();
        Population {
            layers,
            activation: self.activation,
            input: self.input.clone(),
        }
    }

    /// Every parameter's id under its path (`layers.K.weight`, `layers.K.bias`).
    pub(super) fn param_ids(&self) -> BTreeMap<String, ParamId> {
        let mut ids = BTreeMap::new();
        for (k, layer) in self.layers.iter().enumerate() {
            ids.insert(format!("layers.{k}.weight"), layer.weight.id);
            ids.insert(format!("layers.{k}.bias"), layer.bias.id);
        }
        ids
    }
}

/// The seeds of a multi-seed run split into populations of consecutive seeds: of `size` seeds
/// each, or by default one per thread (`threads`, at least 1). Every learner that trains seeds
/// together splits them so.
pub fn split_seeds(list: &[u64], threads: usize, size: Option<usize>) -> Vec<&[u64]> {
    let parts = size
        .map_or(threads, |size| list.len().div_ceil(size.max(1)))
        .max(1);
    (0..parts)
        .map(|k| &list[k * list.len() / parts..(k + 1) * list.len() / parts])
        .collect()
}

/// Every seed of `list` trained in populations of consecutive seeds ([`split_seeds`]) on
/// `threads` threads, one row per seed back in the seeds' order: the one mechanism by which
/// every learner that trains seeds together runs many of them. `train(chunk, leave)` trains one
/// population, calling `leave(seed, row)` as each seed of `chunk` leaves; if it fails as a whole,
/// `failed(seed, &error)` is the row of every seed of it that had left without one. `on_done`
/// sees every row as it comes (from the training threads).
pub fn train_in_populations<R: Send, E>(
    list: &[u64],
    threads: usize,
    size: Option<usize>,
    train: impl Fn(&[u64], &mut dyn FnMut(u64, R)) -> Result<(), E> + Sync,
    failed: impl Fn(u64, &E) -> R + Sync,
    on_done: &(dyn Fn(&R) + Sync),
) -> Vec<R> {
    let chunks = split_seeds(list, threads, size);
    crate::stats::parallel_map(&chunks, threads, |chunk| {
        let mut rows: Vec<Option<R>> = (0..chunk.len()).map(|_| None).collect();
        let error = train(chunk, &mut |seed, row| {
            on_done(&row);
            let i = chunk
                .iter()
                .position(|&s| s == seed)
                .expect("a seed of the population leaves");
            rows[i] = Some(row);
        })
        .err();
        chunk
            .iter()
            .zip(rows)
            .map(|(&seed, row)| {
                row.unwrap_or_else(|| {
                    let e = error
                        .as_ref()
                        .expect("a population that trains to its end reports every seed");
                    let row = failed(seed, e);
                    on_done(&row);
                    row
                })
            })
            .collect::<Vec<R>>()
    })
    .into_iter()
    .flatten()
    .collect()
}

/// The run folders `out/seed-N/` of a population's seeds, made here.
pub fn seed_dirs(
    out: &std::path::Path,
    seeds: &[u64],
) -> Result<Vec<Option<std::path::PathBuf>>, crate::store::WriteError> {
    seeds
        .iter()
        .map(|seed| {
            let dir = out.join(format!("seed-{seed}"));
            crate::store::create_dir_all(&dir)?;
            Ok(Some(dir))
        })
        .collect()
}

/// Scales each seed's gradient of several populations together (a policy and a value network)
/// to at most the L2 norm `max_norm`, as `torch.nn.utils.clip_grad_norm_` does to one network's
/// parameters: the norm over every parameter tensor of the seed, each gradient multiplied by
/// `min(1, max_norm / (norm + 1e-6))`.
pub fn clip_global_norm_per_seed(parts: &mut [(&mut GradientsParams, &Population)], max_norm: f32) {
    let ids = |population: &Population| -> Vec<ParamId> {
        population
            .layers
            .iter()
            .flat_map(|layer| [layer.weight.id, layer.bias.id])
            .collect()
    };
    let mut squares: Option<Tensor<3>> = None;
    for (grads, population) in parts.iter() {
        for id in ids(population) {
            if let Some(g) = grads.get::<3>(id) {
                let s = g.square().sum_dim(2).sum_dim(1);
                squares = Some(match squares.take() {
                    None => s,
                    Some(t) => t.add(s),
                });
            }
        }
    }
    let Some(squares) = squares else { return };
    let coef = squares
        .sqrt()
        .add_scalar(1e-6)
        .recip()
        .mul_scalar(max_norm)
        .clamp_max(1.0);
    for (grads, population) in parts.iter_mut() {
        for id in ids(population) {
            if let Some(g) = grads.remove::<3>(id) {
                grads.register(id, g.mul(coef.clone()));
            }
        }
    }
}

/// Every parameter's id under its path, for a single network.
fn network_param_ids(net: &QNetwork) -> BTreeMap<String, ParamId> {
    let mut ids = BTreeMap::new();
    for (k, layer) in net.layers.iter().enumerate() {
        ids.insert(format!("layers.{k}.weight"), layer.weight.id);
        if let Some(b) = &layer.bias {
            ids.insert(format!("layers.{k}.bias"), b.id);
        }
    }
    ids
}

/// One parameter's optimizer state: its tensors (field name, shape, raw little-endian bytes)
/// and its scalars (field name, value), the rank scalar left out.
#[derive(Debug, Clone, Default)]
pub(super) struct ParamState {
    pub tensors: Vec<(String, DType, Vec<usize>, Vec<u8>)>,
    pub scalars: Vec<(String, Scalar)>,
}

/// An optimizer state that could not be read, cut per seed or put back together: never expected
/// of a state this crate wrote.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OptimizerStateError {
    #[error("a population's optimizer state is not a readable burnpack: {0}")]
    Pack(String),
    #[error("a population's optimizer state names parameter {0} without its path")]
    NoPath(String),
    #[error("a population's optimizer state has an entry '{0}' that names no parameter")]
    Unnamed(String),
    #[error("the optimizer state has a parameter '{0}' the network lacks")]
    UnknownParameter(String),
    #[error("optimizer tensor {tensor} of shape {shape:?} is not one slice per seed of {seeds}")]
    NotPerSeed {
        tensor: String,
        shape: Vec<usize>,
        seeds: usize,
    },
    #[error("the seeds' optimizer states hold different parameters")]
    DifferentParameters,
    #[error("the seeds' optimizer states differ at '{0}'")]
    Differ(String),
    #[error("optimizer tensor {tensor} has shape {shape:?}, not its parameter's")]
    Shape { tensor: String, shape: Vec<usize> },
    #[error("a population's optimizer state does not load into its optimizer: {0}")]
    Reload(String),
}

fn pack(e: impl std::fmt::Display) -> OptimizerStateError {
    OptimizerStateError::Pack(e.to_string())
}

/// An optimizer record keyed by parameter path.
pub(super) type ByPath = BTreeMap<String, ParamState>;

const RANK: &str = "__rank";

/// Reads a Burn optimizer record and keys it by path.
pub(super) fn read_by_path(bytes: Bytes) -> Result<ByPath, OptimizerStateError> {
    let reader = Reader::from_bytes(bytes).map_err(pack)?;
    let paths = reader.metadata().clone();
    let scalars = reader.scalars().clone();
    let mut out = ByPath::new();
    let path_of = |id: &str| -> Result<String, OptimizerStateError> {
        paths
            .get(id)
            .cloned()
            .ok_or_else(|| OptimizerStateError::NoPath(id.to_string()))
    };
    for (name, value) in scalars {
        let (id, field) = name
            .split_once('.')
            .ok_or_else(|| OptimizerStateError::Unnamed(name.clone()))?;
        if field == RANK {
            continue;
        }
        out.entry(path_of(id)?)
            .or_default()
            .scalars
            .push((field.to_string(), value));
    }
    for tensor in reader.into_tensors().map_err(pack)? {
        let (name, dtype, shape, _, bytes) = tensor.into_parts().map_err(pack)?;
        let (id, field) = name
            .split_once('.')
            .ok_or_else(|| OptimizerStateError::Unnamed(name.to_string()))?;
        let entry = out.entry(path_of(id)?).or_default();
        entry
            .tensors
            .push((field.to_string(), dtype, shape.to_vec(), bytes.to_vec()));
    }
    // Parameters with only a rank scalar (no state) still have an entry.
    for path in paths.values() {
        out.entry(path.clone()).or_default();
    }
    Ok(out)
}

/// Writes a record keyed by path as Burn's optimizer record for the parameters `ids`, each of
/// rank `rank(path)`.
pub(super) fn write_by_path(
    state: &ByPath,
    ids: &BTreeMap<String, ParamId>,
    rank: &dyn Fn(&str) -> usize,
) -> Result<Bytes, OptimizerStateError> {
    let mut tensors = Vec::new();
    let mut scalars = Vec::new();
    let mut metadata = Vec::new();
    for (path, p) in state {
        let id = ids
            .get(path)
            .ok_or_else(|| OptimizerStateError::UnknownParameter(path.clone()))?
            .val();
        metadata.push((id.to_string(), path.clone()));
        scalars.push((format!("{id}.{RANK}"), Scalar::from(rank(path))));
        for (field, value) in &p.scalars {
            scalars.push((format!("{id}.{field}"), *value));
        }
        for (field, dtype, shape, bytes) in &p.tensors {
            tensors.push(burn_pack::Tensor::new(
                format!("{id}.{field}"),
                *dtype,
                shape.clone(),
                Some(id),
                Bytes::from_bytes_vec(bytes.clone()),
            ));
        }
    }
    let mut writer = Writer::new(tensors);
    for (k, v) in &scalars {
        writer = writer.with_scalar(k, *v);
    }
    for (k, v) in &metadata {
        writer = writer.with_metadata(k, v);
    }
    writer.into_bytes().map_err(pack)
}

/// A population's state cut into one state per seed, each shaped as a single network's.
fn split_by_path(state: &ByPath, seeds: usize) -> Result<Vec<ByPath>, OptimizerStateError> {
    let mut per_seed: Vec<ByPath> = (0..seeds).map(|_| ByPath::new()).collect();
    for (path, p) in state {
        for (i, seed_state) in per_seed.iter_mut().enumerate() {
            let mut cut = ParamState {
                tensors: Vec::new(),
                scalars: p.scalars.clone(),
            };
            for (field, dtype, shape, bytes) in &p.tensors {
                if shape.len() != 3 || shape[0] != seeds || bytes.len() % seeds != 0 {
                    return Err(OptimizerStateError::NotPerSeed {
                        tensor: format!("{path}.{field}"),
                        shape: shape.clone(),
                        seeds,
                    });
                }
                let block = bytes.len() / seeds;
                // [seeds, inputs, outputs] -> [inputs, outputs]; [seeds, 1, outputs] -> [outputs].
                let single = if path.ends_with(".bias") {
                    vec![shape[2]]
                } else {
                    shape[1..].to_vec()
                };
                cut.tensors.push((
                    field.clone(),
                    *dtype,
                    single,
                    bytes[i * block..(i + 1) * block].to_vec(),
                ));
            }
            seed_state.insert(path.clone(), cut);
        }
    }
    Ok(per_seed)
}

/// Single networks' states side by side as one population's. Every seed must have the same
/// layout (all trained the same number of steps, as a population's seeds are).
fn stack_by_path(states: &[ByPath]) -> Result<ByPath, OptimizerStateError> {
    let seeds = states.len();
    let mut out = ByPath::new();
    let Some(first) = states.first() else {
        return Ok(out);
    };
    if states.iter().any(|s| s.len() != first.len()) {
        return Err(OptimizerStateError::DifferentParameters);
    }
    for (path, p) in first {
        let mut stacked = ParamState {
            tensors: Vec::new(),
            scalars: p.scalars.clone(),
        };
        for (t, (field, dtype, shape, _)) in p.tensors.iter().enumerate() {
            let mut bytes = Vec::new();
            for s in states {
                let q = s
                    .get(path)
                    .filter(|q| q.scalars == p.scalars && q.tensors.len() == p.tensors.len())
                    .ok_or_else(|| OptimizerStateError::Differ(path.clone()))?;
                let (f, d, sh, b) = &q.tensors[t];
                if f != field || d != dtype || sh != shape {
                    return Err(OptimizerStateError::Differ(format!("{path}.{field}")));
                }
                bytes.extend_from_slice(b);
            }
            let shape = match (path.ends_with(".bias"), shape.as_slice()) {
                (true, [outputs]) => vec![seeds, 1, *outputs],
                (false, [inputs, outputs]) => vec![seeds, *inputs, *outputs],
                _ => {
                    return Err(OptimizerStateError::Shape {
                        tensor: format!("{path}.{field}"),
                        shape: shape.clone(),
                    });
                }
            };
            stacked.tensors.push((field.clone(), *dtype, shape, bytes));
        }
        out.insert(path.clone(), stacked);
    }
    Ok(out)
}

/// The Adam state of a population (`bytes`, from `population`'s optimizer) cut into one record
/// per seed, each in the format a single network `networks[i]`'s optimizer writes.
pub fn split_optimizer(
    bytes: Bytes,
    population: &Population,
    networks: &[QNetwork],
) -> Result<Vec<Bytes>, OptimizerStateError> {
    let per_seed = split_by_path(&read_by_path(bytes)?, population.len())?;
    per_seed
        .iter()
        .zip(networks)
        .map(|(s, net)| {
            write_by_path(s, &network_param_ids(net), &|p| {
                if p.ends_with(".bias") { 1 } else { 2 }
            })
        })
        .collect()
}

/// Single networks' Adam states (each as a single network's optimizer writes it) put together
/// as the state of `population`, the stack of those networks.
pub fn stack_optimizer(
    records: Vec<Bytes>,
    population: &Population,
) -> Result<Bytes, OptimizerStateError> {
    let states = records
        .into_iter()
        .map(read_by_path)
        .collect::<Result<Vec<_>, _>>()?;
    write_by_path(&stack_by_path(&states)?, &population.param_ids(), &|_| 3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learners::population::network::QNetworkConfig;
    use crate::rng;

    #[test]
    fn stacking_and_cutting_keep_every_weight() {
        let device = Device::flex();
        let config = QNetworkConfig::default();
        let nets: Vec<QNetwork> = (0..3)
            .map(|s| config.init(4, 2, &mut rng::seeded(s), &device))
            .collect();
        let pop = Population::stack(&nets, &device);
        assert_eq!((pop.len(), pop.inputs(), pop.outputs()), (3, 4, 2));
        for (i, net) in nets.iter().enumerate() {
            let cut = pop.network(i);
            for (a, b) in cut.layers.iter().zip(&net.layers) {
                assert_eq!(floats(a.weight.val()), floats(b.weight.val()));
                assert_eq!(
                    floats(a.bias.as_ref().unwrap().val()),
                    floats(b.bias.as_ref().unwrap().val())
                );
            }
        }
        let x: Vec<f32> = (0..3 * 5 * 4).map(|v| (v as f32 * 0.37).sin()).collect();
        let q = floats(pop.forward(pop.input(x.clone(), 5, &device)));
        for (i, net) in nets.iter().enumerate() {
            let alone =
                floats(net.forward(net.input(x[i * 20..(i + 1) * 20].to_vec(), 5, &device)));
            let slice = &q[i * 10..(i + 1) * 10];
            // Bit for bit: a seed's slice of the batched product is its own product.
            assert_eq!(alone.as_slice(), slice, "seed {i}");
        }
    }

    #[test]
    fn an_optimizer_state_splits_and_stacks_back_before_and_after_a_step() {
        use burn::optim::{AdamConfig, GradientsParams};
        let plain = Device::flex();
        let device = plain.clone().autodiff();
        let config = QNetworkConfig::default();
        let nets: Vec<QNetwork> = (0..3)
            .map(|s| config.init(4, 2, &mut rng::seeded(s), &device))
            .collect();
        let pop = Population::stack(&nets, &device);
        let mut adam = AdamConfig::new().init();
        // No state yet: every transformation gives an empty state.
        let empty = adam.into_bytes().unwrap();
        let cut = split_optimizer(empty, &pop, &nets).unwrap();
        assert_eq!(cut.len(), 3);
        stack_optimizer(cut, &pop).unwrap();
        // After a step: the seeds' cut states stacked back are the population's.
        let x = pop.input(vec![0.5; 3 * 4], 1, &device);
        let grads = GradientsParams::from_grads(pop.forward(x).sum().backward(), &pop);
        let pop = adam.step(1e-3, pop, grads);
        let bytes = adam.into_bytes().unwrap();
        let seeds: Vec<QNetwork> = (0..3).map(|i| pop.valid().network(i)).collect();
        let cut = split_optimizer(bytes.clone(), &pop, &seeds).unwrap();
        let stacked = read_by_path(stack_optimizer(cut, &pop).unwrap()).unwrap();
        let original = read_by_path(bytes).unwrap();
        assert_eq!(stacked.len(), 2 * config.hidden.len() + 2);
        for (path, p) in &stacked {
            let q = &original[path];
            assert_eq!(p.scalars, q.scalars, "{path}");
            assert_eq!(p.tensors, q.tensors, "{path}");
            assert!(!p.tensors.is_empty(), "{path} has Adam moments");
        }
        assert!(
            split_optimizer(Bytes::from_bytes_vec(b"not a pack".to_vec()), &pop, &seeds).is_err()
        );
    }
}
