//! A genome is a network's weights laid end to end, and its fitness is its mean return over a
//! generation's episodes, every genome's episodes stepped together as the lanes of one batch.
//!
//! Layout: layer by layer from the input, each layer's weight `[inputs, outputs]` row-major,
//! then its bias `[outputs]`: the order of the checkpoint's `layers.{i}.weight` and
//! `layers.{i}.bias` tensors.

use burn::tensor::Device;

use crate::learners::population::network::{
    Activation, InputScale, QNetwork, QNetworkConfig, linear,
};
use crate::tasks::{Status, Task, VecEnv};

/// The shape every genome of a run has.
#[derive(Debug, Clone)]
pub struct Shape {
    /// Each layer's `(inputs, outputs)`.
    layers: Vec<(usize, usize)>,
    activation: Activation,
    input: Option<InputScale>,
}

impl Shape {
    /// The shape of `network` from `task`'s observations to its actions, the observations scaled
    /// onto [-1, 1] first when `normalize` is set.
    pub fn new(network: &QNetworkConfig, task: &Task, normalize: bool) -> Shape {
        Shape {
            layers: network.layer_sizes(task.obs_dim(), task.actions()),
            activation: network.activation,
            input: normalize.then(|| InputScale::onto_unit(task.obs_ranges())),
        }
    }

    /// Genes in a genome: every weight and bias.
    pub fn genes(&self) -> usize {
        self.layers.iter().map(|(i, o)| i * o + o).sum()
    }

    /// The genome of a network of this shape.
    pub fn genome(&self, network: &QNetwork) -> Vec<f64> {
        let mut genome = Vec::with_capacity(self.genes());
        for layer in &network.layers {
            let weight = layer.weight.val().into_data();
            genome.extend(weight.iter::<f32>().map(f64::from));
            if let Some(bias) = &layer.bias {
                genome.extend(bias.val().into_data().iter::<f32>().map(f64::from));
            }
        }
        genome
    }

    /// The network a genome encodes, on `device`, its weights rounded to f32.
    pub fn network(&self, genome: &[f64], device: &Device) -> QNetwork {
        let mut at = 0;
        let mut take = |n: usize| -> Vec<f32> {
            let part = genome[at..at + n].iter().map(|&v| v as f32).collect();
            at += n;
            part
        };
        let layers = self
            .layers
            .iter()
            .map(|&(fan_in, fan_out)| {
                let weight = take(fan_in * fan_out);
                let bias = take(fan_out);
                linear(weight, bias, fan_in, fan_out, device)
            })
            .collect();
        QNetwork {
            layers,
            activation: self.activation,
            input: self.input.clone(),
        }
    }

    /// The greedy action of the network `genome` (as f32) for one observation, already scaled;
    /// ties go to the lowest index. `scratch` holds two layers' outputs.
    fn act(&self, genome: &[f32], observation: &[f32], scratch: &mut [Vec<f32>; 2]) -> usize {
        let [a, b] = scratch;
        a.clear();
        a.extend_from_slice(observation);
        let mut at = 0;
        let last = self.layers.len() - 1;
        for (k, &(fan_in, fan_out)) in self.layers.iter().enumerate() {
            let weight = &genome[at..at + fan_in * fan_out];
            let bias = &genome[at + fan_in * fan_out..at + fan_in * fan_out + fan_out];
            at += fan_in * fan_out + fan_out;
            b.clear();
            b.resize(fan_out, 0.0);
            for (x, row) in a.iter().zip(weight.chunks_exact(fan_out)) {
                for (o, w) in b.iter_mut().zip(row) {
                    *o += x * w;
                }
            }
            // The bias after the product, as the network adds it.
            for (o, c) in b.iter_mut().zip(bias) {
                *o += c;
            }
            if k < last {
                for o in b.iter_mut() {
                    *o = match self.activation {
                        Activation::Relu => o.max(0.0),
                        Activation::Tanh => o.tanh(),
                    };
                }
            }
            std::mem::swap(a, b);
        }
        let mut best = 0;
        for (i, &q) in a.iter().enumerate().skip(1) {
            if q > a[best] {
                best = i;
            }
        }
        best
    }
}

/// What a generation's episodes gave.
#[derive(Debug, Clone, PartialEq)]
pub struct Fitness {
    /// Each genome's mean return over its episodes.
    pub fitness: Vec<f64>,
    /// Environment steps taken in all.
    pub env_steps: u64,
}

/// Plays `episodes` greedy episodes with every genome, episode `e` of every genome starting as
/// the reference's `reset(seed = first_seed + e)`: all of them as the lanes of one batch of
/// `task`, stepped together until every episode has ended.
pub fn fitness(
    shape: &Shape,
    task: &Task,
    genomes: &[Vec<f64>],
    episodes: usize,
    first_seed: u64,
) -> Fitness {
    let weights: Vec<Vec<f32>> = genomes
        .iter()
        .map(|g| g.iter().map(|&v| v as f32).collect())
        .collect();
    let lanes = genomes.len() * episodes;
    let seeds = (0..lanes).map(|lane| first_seed.wrapping_add((lane % episodes) as u64));
    let mut batch = VecEnv::new(task, seeds);
    let width = task.obs_dim();
    let mut observation = vec![0f32; width];
    let mut scratch = [Vec::new(), Vec::new()];
    let mut actions = vec![0usize; lanes];
    let mut running: Vec<usize> = (0..lanes).collect();
    while !running.is_empty() {
        for &lane in &running {
            batch.observe(lane, &mut observation);
            if let Some(scale) = &shape.input {
                scale.apply(&mut observation);
            }
            actions[lane] = shape.act(&weights[lane / episodes], &observation, &mut scratch);
        }
        batch.step(&actions);
        running.retain(|&lane| batch.status(lane) == Status::Running);
    }
    let fitness = (0..genomes.len())
        .map(|g| {
            (0..episodes)
                .map(|e| batch.episode_return(g * episodes + e))
                .sum::<f64>()
                / episodes as f64
        })
        .collect();
    let env_steps = (0..lanes).map(|lane| u64::from(batch.steps(lane))).sum();
    Fitness { fitness, env_steps }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::disturb::Disturbance;
    use crate::learners::population::greedy::GreedyPolicy;
    use crate::rng;

    /// A genome's fitness is what `evaluate` measures of the network it encodes on the same
    /// episodes, and the genome survives the round trip through a network.
    #[test]
    fn fitness_is_the_evaluation_of_the_genomes_network() {
        let device = Device::flex();
        for name in ["cartpole", "acrobot"] {
            let task = Task::named(name).unwrap();
            let config = QNetworkConfig {
                hidden: vec![6],
                ..QNetworkConfig::default()
            };
            let shape = Shape::new(&config, &task, name == "acrobot");
            let mut rng = rng::seeded(2);
            let genomes: Vec<Vec<f64>> = (0..3)
                .map(|_| {
                    let mut net = config.init(task.obs_dim(), task.actions(), &mut rng, &device);
                    net.input = shape.input.clone();
                    shape.genome(&net)
                })
                .collect();
            assert_eq!(genomes[0].len(), shape.genes());
            let measured = fitness(&shape, &task, &genomes, 4, 50);
            for (g, genome) in genomes.iter().enumerate() {
                let network = shape.network(genome, &device);
                assert_eq!(&shape.genome(&network), genome);
                let mut policy = GreedyPolicy {
                    network,
                    device: device.clone(),
                };
                let s = crate::eval::evaluate(&mut policy, &task, &Disturbance::NONE, 4, 50);
                assert_eq!(measured.fitness[g], s.mean, "{name} genome {g}");
            }
        }
    }
}
