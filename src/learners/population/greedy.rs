//! Networks acting greedily: one network on a batch of observations, or every seed of a
//! population on its own rows, ties to the lowest index as `np.argmax` breaks them.

use burn::tensor::Device;

use super::Population;
use super::network::{Outputs, QNetwork};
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

/// A network whose first output is the task's continuous action (a Gaussian policy's mean),
/// acting with it clipped to the action's bounds, or for SAC's squashed Gaussian (whose second
/// output is its log standard deviation) and TD3's actor with tanh of it scaled onto the bounds as SB3's
/// `unscale_action` does: what `evaluate` runs for such a checkpoint. Asked for a discrete
/// action, it picks the one nearest its own ([`crate::eval::nearest_index`]).
#[derive(Debug)]
pub struct MeanPolicy {
    pub network: QNetwork,
    pub device: Device,
    /// The task's continuous action's bounds.
    pub bounds: (f32, f32),
    /// The mean is squashed by tanh and scaled onto the bounds (SAC's actor).
    pub squashed: bool,
}

/// A squashed action in [-1, 1] scaled onto `[low, high]`, as SB3's `unscale_action` does.
pub fn unscale(action: f32, (low, high): (f32, f32)) -> f32 {
    low + 0.5 * (action + 1.0) * (high - low)
}

impl MeanPolicy {
    /// Every row's action, clipped to the bounds (or squashed onto them).
    fn means(&self, observations: &[f32], actions: &mut [f32]) {
        let n = actions.len();
        let input = self.network.input(
            observations[..self.network.inputs() * n].to_vec(),
            n,
            &self.device,
        );
        let out = self.network.forward(input).into_data();
        let (low, high) = self.bounds;
        let out = out.as_slice::<f32>().expect("the network outputs f32");
        let width = out.len() / n.max(1);
        for (a, row) in actions.iter_mut().zip(out.chunks(width.max(1))) {
            *a = if self.squashed {
                unscale(row[0].tanh(), self.bounds)
            } else {
                row[0].clamp(low, high)
            };
        }
    }
}

impl Policy for MeanPolicy {
    fn act_batch(&mut self, observations: &[f32], actions: &mut [usize]) {
        let mut values = vec![0.0; actions.len()];
        self.means(observations, &mut values);
        for (a, v) in actions.iter_mut().zip(values) {
            *a = crate::eval::nearest_index(v, self.bounds);
        }
    }

    fn continuous(&self) -> Option<(f32, f32)> {
        Some(self.bounds)
    }

    fn act_batch_continuous(
        &mut self,
        observations: &[f32],
        _twin: (f32, f32),
        actions: &mut [f32],
    ) {
        self.means(observations, actions);
    }
}

/// A network whose outputs are `outputs` acting greedily: the best action by its outputs, or,
/// where `continuous` gives the bounds of the task's continuous action, its mean as that
/// action (squashed for SAC's actor).
pub fn policy_of(
    network: QNetwork,
    outputs: Outputs,
    continuous: Option<(f32, f32)>,
    device: Device,
) -> Box<dyn Policy> {
    match continuous {
        Some(bounds) => Box::new(MeanPolicy {
            network,
            device,
            bounds,
            squashed: matches!(outputs, Outputs::Squashed | Outputs::Tanh),
        }),
        None => Box::new(GreedyPolicy { network, device }),
    }
}
