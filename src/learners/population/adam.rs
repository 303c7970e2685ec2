//! Adam over a population's stacked parameters, one pass over each parameter tensor: Burn's
//! `Adam` (burn-optim 0.22.1 as the DQN configures it: no weight decay, no AMSGrad) operation
//! for operation in f32, so that every weight and moment is the bit Burn's optimizer gives (a
//! test steps both side by side on both backends), without the dozen tensor operations, each
//! allocating its output, that Burn's takes per parameter per step. Its state converts to and from
//! Burn's optimizer record, the form checkpoints keep.

use burn::module::Param;
use burn::optim::GradientsParams;
use burn::store::burn_pack::Scalar;
use burn::tensor::{Bytes, DType, Device, Tensor, TensorData};

use super::network::QNetwork;
use super::{
    ByPath, OptimizerStateError, ParamState, Population, StackedLinear, floats, read_by_path,
    split_optimizer, stack_optimizer, write_by_path,
};

/// The fields of Burn's Adam state in its record.
const TIME: &str = "momentum.time";
const FIRST: &str = "momentum.moment_1";
const SECOND: &str = "momentum.moment_2";

/// One parameter tensor's moments (every seed's slice, seed axis first) and steps taken.
#[derive(Debug, Clone, PartialEq)]
struct Moments {
    time: usize,
    first: Vec<f32>,
    second: Vec<f32>,
}

/// Adam over the parameters of a [`Population`]: the weight and bias of each layer in turn.
#[derive(Debug, Clone)]
pub(crate) struct PopulationAdam {
    beta_1: f32,
    beta_2: f32,
    epsilon: f32,
    /// Per parameter tensor (layer `k`'s weight at `2k`, its bias at `2k + 1`); `None` before
    /// its first step.
    moments: Vec<Option<Moments>>,
}

/// A layer's parameter tensors, in the order of [`PopulationAdam::moments`].
fn params(layer: &StackedLinear) -> [&Param<Tensor<3>>; 2] {
    [&layer.weight, &layer.bias]
}

/// The path of parameter `p`, as Burn's record names it.
fn path(p: usize) -> String {
    let field = if p.is_multiple_of(2) {
        "weight"
    } else {
        "bias"
    };
    format!("layers.{}.{field}", p / 2)
}

impl PopulationAdam {
    /// Burn's defaults (`beta_1` 0.9, `beta_2` 0.999) with `epsilon`, without state.
    pub fn new(epsilon: f32, population: &Population) -> PopulationAdam {
        PopulationAdam {
            beta_1: 0.9,
            beta_2: 0.999,
            epsilon,
            moments: vec![None; 2 * population.layers.len()],
        }
    }

    /// One step with learning rate `lr` of every parameter of `population` that has a gradient
    /// in `grads` (which it takes out).
    #[cfg(test)]
    pub fn step(
        &mut self,
        lr: f64,
        population: Population,
        grads: &mut GradientsParams,
    ) -> Population {
        let rates = vec![lr; population.len()];
        self.step_each(&rates, population, grads)
    }

    /// [`PopulationAdam::step`] with seed `i`'s learning rate `rates[i]`.
    pub fn step_each(
        &mut self,
        rates: &[f64],
        population: Population,
        grads: &mut GradientsParams,
    ) -> Population {
        let Population {
            layers,
            activation,
            input,
        } = population;
        let layers = layers
            .into_iter()
            .enumerate()
            .map(|(k, layer)| StackedLinear {
                weight: self.step_param(2 * k, rates, layer.weight, grads),
                bias: self.step_param(2 * k + 1, rates, layer.bias, grads),
            })
            .collect();
        Population {
            layers,
            activation,
            input,
        }
    }

    /// Burn's `Adam::step` of one parameter tensor, in place on its values.
    fn step_param(
        &mut self,
        p: usize,
        rates: &[f64],
        param: Param<Tensor<3>>,
        grads: &mut GradientsParams,
    ) -> Param<Tensor<3>> {
        let Some(grad) = grads.remove::<3>(param.id) else {
            return param;
        };
        let (beta_1, beta_2) = (self.beta_1, self.beta_2);
        let g = floats(grad);
        let (f1, f2) = (1.0 - beta_1, 1.0 - beta_2);
        let moments = match self.moments[p].take() {
            None => Moments {
                time: 1,
                first: g.iter().map(|&g| g * f1).collect(),
                second: g.iter().map(|&g| (g * g) * f2).collect(),
            },
            Some(mut m) => {
                for ((m1, m2), &g) in m.first.iter_mut().zip(&mut m.second).zip(&g) {
                    *m1 = *m1 * beta_1 + g * f1;
                    *m2 = *m2 * beta_2 + (g * g) * f2;
                }
                m.time += 1;
                m
            }
        };
        let time = moments.time as i32;
        let bias_correction2_sqrt = (1.0 - beta_2.powi(time)).sqrt();
        let combined = bias_correction2_sqrt / (1.0 - beta_1.powi(time));
        let eps = self.epsilon * bias_correction2_sqrt;
        let tensor = param.val();
        let (shape, device) = (tensor.dims(), tensor.device());
        let mut values = floats(tensor);
        // Each seed's values are one contiguous block of the stacked tensor.
        let per_seed = values.len() / rates.len().max(1);
        debug_assert_eq!(per_seed * rates.len(), values.len(), "a rate per seed");
        for (seed, &lr) in rates.iter().enumerate() {
            let lr = lr as f32;
            let block = seed * per_seed..(seed + 1) * per_seed;
            for ((v, &m1), &m2) in values[block.clone()]
                .iter_mut()
                .zip(&moments.first[block.clone()])
                .zip(&moments.second[block])
            {
                let delta = ((m1 * combined) / (m2.sqrt() + eps)) * lr;
                *v -= delta;
            }
        }
        self.moments[p] = Some(moments);
        param.map(|_| {
            Tensor::from_inner(Tensor::<3>::from_data(
                TensorData::new(values, shape),
                &device.without_autodiff(),
            ))
            .require_grad()
        })
    }

    /// The state of the seeds at `keep` (in that order) of a population of `seeds`, the others'
    /// moments not copied.
    pub fn select(&self, keep: &[usize], seeds: usize) -> PopulationAdam {
        let pick = |values: &[f32]| -> Vec<f32> {
            let block = values.len() / seeds;
            keep.iter()
                .flat_map(|&i| values[i * block..(i + 1) * block].iter().copied())
                .collect()
        };
        PopulationAdam {
            moments: self
                .moments
                .iter()
                .map(|m| {
                    m.as_ref().map(|m| Moments {
                        time: m.time,
                        first: pick(&m.first),
                        second: pick(&m.second),
                    })
                })
                .collect(),
            ..*self
        }
    }

    /// The state as Burn's optimizer record for `population` (the parameters stepped), as its
    /// `ModuleOptimizer::into_bytes` writes it.
    pub fn to_record(&self, population: &Population) -> Result<Bytes, OptimizerStateError> {
        let mut state = ByPath::new();
        let tensors = population.layers.iter().flat_map(params);
        for (p, (moments, param)) in self.moments.iter().zip(tensors).enumerate() {
            let Some(m) = moments else { continue };
            let shape = param.val().dims().to_vec();
            state.insert(
                path(p),
                ParamState {
                    tensors: vec![
                        (FIRST.into(), DType::F32, shape.clone(), le_bytes(&m.first)),
                        (SECOND.into(), DType::F32, shape, le_bytes(&m.second)),
                    ],
                    scalars: vec![(TIME.into(), Scalar::UInt(m.time as u64))],
                },
            );
        }
        write_by_path(&state, &population.param_ids(), &|_| 3)
    }

    /// The optimizer of Burn's record `bytes` (as [`PopulationAdam::to_record`] writes it) for
    /// `population`.
    pub fn from_record(
        epsilon: f32,
        bytes: Bytes,
        population: &Population,
    ) -> Result<PopulationAdam, OptimizerStateError> {
        let mut adam = PopulationAdam::new(epsilon, population);
        let mut state = read_by_path(bytes)?;
        let tensors = population.layers.iter().flat_map(params);
        for (p, param) in tensors.enumerate() {
            let Some(saved) = state.remove(&path(p)) else {
                continue;
            };
            if saved.tensors.is_empty() {
                continue;
            }
            let reload = |what: &str| OptimizerStateError::Reload(format!("{}: {what}", path(p)));
            let time = match saved.scalars.iter().find(|(f, _)| f == TIME) {
                Some((_, Scalar::UInt(t))) => *t as usize,
                _ => return Err(reload("no step count")),
            };
            let shape = param.val().dims().to_vec();
            let field = |name: &str| -> Result<Vec<f32>, OptimizerStateError> {
                let (_, dtype, s, bytes) = saved
                    .tensors
                    .iter()
                    .find(|(f, ..)| f == name)
                    .ok_or_else(|| reload(&format!("no {name}")))?;
                if *dtype != DType::F32 || *s != shape {
                    return Err(reload(&format!("{name} is not f32 of shape {shape:?}")));
                }
                Ok(bytes
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect())
            };
            adam.moments[p] = Some(Moments {
                time,
                first: field(FIRST)?,
                second: field(SECOND)?,
            });
        }
        if let Some(path) = state.keys().next() {
            return Err(OptimizerStateError::UnknownParameter(path.clone()));
        }
        Ok(adam)
    }

    /// Seed `i`'s state (of a population of `seeds`) as a single network's optimizer writes it,
    /// for `network`, that seed's network cut out of the population.
    pub fn seed_record(
        &self,
        i: usize,
        seeds: usize,
        network: &QNetwork,
        device: &Device,
    ) -> Result<Bytes, OptimizerStateError> {
        let alone = Population::stack(std::slice::from_ref(network), device);
        let record = self.select(&[i], seeds).to_record(&alone)?;
        Ok(
            split_optimizer(record, &alone, std::slice::from_ref(network))?
                .pop()
                .expect("one seed, one record"),
        )
    }

    /// The optimizer of `population` whose seeds' states are `records` (each as
    /// [`PopulationAdam::seed_record`] writes it, one per seed).
    pub fn from_seed_records(
        epsilon: f32,
        records: Vec<Bytes>,
        population: &Population,
    ) -> Result<PopulationAdam, OptimizerStateError> {
        let state = stack_optimizer(records, population)?;
        PopulationAdam::from_record(epsilon, state, population)
    }
}

/// Little-endian bytes of `values`, as a record stores them.
fn le_bytes(values: &[f32]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learners::dqn::config::Backend;
    use crate::learners::population::network::QNetworkConfig;
    use crate::rng;
    use burn::module::Module as _;
    use burn::optim::AdamConfig;

    fn population(device: &Device, seeds: u64) -> (Population, Vec<QNetwork>) {
        let config = QNetworkConfig::default();
        let nets: Vec<QNetwork> = (0..seeds)
            .map(|s| config.init(4, 2, &mut rng::seeded(s), device))
            .collect();
        (Population::stack(&nets, device), nets)
    }

    fn grads(pop: &Population, step: usize, device: &Device) -> GradientsParams {
        let x: Vec<f32> = (0..pop.len() * 8 * 4)
            .map(|v| ((v * 7 + step * 13) as f32 * 0.37).sin())
            .collect();
        let q = pop.forward(pop.input(x, 8, device));
        GradientsParams::from_grads(q.square().sum().backward(), pop)
    }

    fn weights(pop: &Population) -> Vec<Vec<f32>> {
        pop.layers
            .iter()
            .flat_map(|l| [floats(l.weight.val()), floats(l.bias.val())])
            .collect()
    }

    #[test]
    fn every_step_is_burns_adam_bit_for_bit_and_so_is_its_record() {
        for backend in [Backend::Flex, Backend::Ndarray] {
            let device = backend.device().autodiff();
            let (mut burns, _) = population(&device, 3);
            let (mut ours, _) = population(&device, 3);
            let mut reference = AdamConfig::new().with_epsilon(1e-8).init();
            let mut adam = PopulationAdam::new(1e-8, &ours);
            for step in 0..20 {
                let lr = if step < 10 { 5e-3 } else { 6.3e-4 };
                let g = grads(&burns, step, &device);
                burns = reference.step(lr, burns, g);
                let mut g = grads(&ours, step, &device);
                ours = adam.step(lr, ours, &mut g);
                assert_eq!(weights(&burns), weights(&ours), "{backend:?}, step {step}");
            }
            // The records cut per seed are byte for byte those of Burn's optimizer.
            let seeds: Vec<QNetwork> = (0..3).map(|i| ours.valid().network(i)).collect();
            let theirs = split_optimizer(reference.into_bytes().unwrap(), &burns, &seeds).unwrap();
            let mine = split_optimizer(adam.to_record(&ours).unwrap(), &ours, &seeds).unwrap();
            assert_eq!(theirs, mine, "{backend:?}");
            // And read back, the optimizer goes on as before.
            let mut again =
                PopulationAdam::from_record(1e-8, adam.to_record(&ours).unwrap(), &ours).unwrap();
            assert_eq!(again.moments, adam.moments);
            let mut g = grads(&ours, 99, &device);
            let a = again.step(1e-3, ours.clone(), &mut g);
            let mut g = grads(&ours, 99, &device);
            let b = adam.step(1e-3, ours, &mut g);
            assert_eq!(weights(&a), weights(&b));
        }
    }

    #[test]
    fn keeping_seeds_keeps_their_moments() {
        let device = Backend::Flex.device().autodiff();
        let (pop, _) = population(&device, 3);
        let mut adam = PopulationAdam::new(1e-8, &pop);
        let mut g = grads(&pop, 0, &device);
        let pop = adam.step(1e-3, pop, &mut g);
        let before = adam.clone();
        let adam = adam.select(&[2, 0], 3);
        for (kept, all) in adam
            .moments
            .iter()
            .flatten()
            .zip(before.moments.iter().flatten())
        {
            let block = all.first.len() / 3;
            assert_eq!(kept.first[..block], all.first[2 * block..]);
            assert_eq!(kept.second[block..], all.second[..block]);
            assert_eq!(kept.time, all.time);
        }
        let picked = pop.select(&[2, 0], &device);
        let record = adam.to_record(&picked).unwrap();
        let back = PopulationAdam::from_record(1e-8, record, &picked).unwrap();
        assert_eq!(back.moments, adam.moments);
    }

    #[test]
    fn a_record_of_another_network_is_refused() {
        let device = Backend::Flex.device().autodiff();
        let (pop, _) = population(&device, 2);
        let mut adam = PopulationAdam::new(1e-8, &pop);
        let mut g = grads(&pop, 0, &device);
        let pop = adam.step(1e-3, pop, &mut g);
        let record = adam.to_record(&pop).unwrap();
        let wider = QNetworkConfig {
            hidden: vec![32, 24],
            ..QNetworkConfig::default()
        };
        let nets: Vec<QNetwork> = (0..2)
            .map(|s| wider.init(4, 2, &mut rng::seeded(s), &device))
            .collect();
        let other = Population::stack(&nets, &device);
        assert!(PopulationAdam::from_record(1e-8, record, &other).is_err());
    }
}
