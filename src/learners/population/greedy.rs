//! Networks acting greedily: one network on a batch of observations, or every seed of a
//! population on its own rows, ties to the lowest index as `np.argmax` breaks them.

use burn::tensor::Device;

use super::Population;
use super::network::QNetwork;
use crate::eval::{Policies, Policy};

/// Greedy actions of a network for a batch of observations (row-major `[n, inputs]`); ties go
/// to the lowest index, as `np.argmax` does.
pub fn greedy_actions(
    network: &QNetwork,
    observations: &[f32],
    device: &Device,
    actions: &mut [usize],
) {
    let n = actions.len();
    let input = network.input(observations[..network.inputs() * n].to_vec(), n, device);
    let q = network.forward(input).into_data();
    argmax_rows(
        q.as_slice::<f32>().expect("the Q-network outputs f32"),
        network.outputs(),
        actions,
    );
}

/// One greedy action per seed of a population, for one observation per seed (row-major
/// `[seeds, inputs]`); ties go to the lowest index.
pub fn greedy_population_actions(
    population: &Population,
    observations: &[f32],
    device: &Device,
    actions: &mut [usize],
) {
    greedy_population_rows(population, observations, 1, device, actions);
}

/// Greedy actions of every seed of a population for `rows` observations each (row-major
/// `[seeds, rows, inputs]`, actions `[seeds, rows]`): one batched forward pass, each row's action
/// what the seed's network alone picks for it.
fn greedy_population_rows(
    population: &Population,
    observations: &[f32],
    rows: usize,
    device: &Device,
    actions: &mut [usize],
) {
    let input = population.input(observations.to_vec(), rows, device);
    let q = population.forward(input).into_data();
    argmax_rows(
        q.as_slice::<f32>().expect("the Q-network outputs f32"),
        population.outputs(),
        actions,
    );
}

fn argmax_rows(q: &[f32], width: usize, actions: &mut [usize]) {
    for (row, action) in q.chunks_exact(width).zip(actions.iter_mut()) {
        let mut best = 0;
        for (a, &v) in row.iter().enumerate().skip(1) {
            if v > row[best] {
                best = a;
            }
        }
        *action = best;
    }
}

/// A network without autodiff, acting greedily: what `evaluate` runs.
#[derive(Debug)]
pub struct GreedyPolicy {
    pub network: QNetwork,
    pub device: Device,
}

impl Policy for GreedyPolicy {
    fn act_batch(&mut self, observations: &[f32], actions: &mut [usize]) {
        greedy_actions(&self.network, observations, &self.device, actions);
    }
}

/// A population's networks (without autodiff) acting greedily, each on its own rows: what the
/// training loop's evaluations run, every seed's episodes stepped together.
pub struct GreedyPopulation<'a> {
    pub population: &'a Population,
    pub device: Device,
}

impl Policies for GreedyPopulation<'_> {
    fn act_members(&mut self, observations: &[f32], rows: usize, actions: &mut [usize]) {
        greedy_population_rows(self.population, observations, rows, &self.device, actions);
    }
}
