//! The networks of a population in training and how they learn: the online networks (with
//! autodiff) and Adam over their stacked parameters, the target networks, one gradient step of
//! the TD loss for every seed at once, the target's update, and seeds leaving with their state
//! cut out in the single network's format.

use burn::module::Module as _;
use burn::nn::loss::{HuberLossConfig, MseLoss};
use burn::optim::GradientsParams;
use burn::tensor::{Bytes, Device, Int, Tensor, TensorData};

use super::config::{DqnConfig, Loss};
use super::replay::Batch;
use crate::learners::population::adam::PopulationAdam;
use crate::learners::population::network::QNetwork;
use crate::learners::population::{OptimizerStateError, Population};

/// A population's networks, seed axis first, in the order of the trainer's lanes.
pub(super) struct Networks {
    /// The networks that learn, on the autodiff device.
    pub online: Population,
    /// The networks the TD targets come from, on the plain device.
    pub target: Population,
    optimizer: PopulationAdam,
    plain: Device,
    device: Device,
}

/// Wall seconds of the gradient steps' parts.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct UpdateSeconds {
    /// Inputs, targets from the target network, the online forward pass and the loss.
    pub forward: f64,
    /// The backward pass and gradient clipping.
    pub backward: f64,
    /// Adam's step.
    pub adam: f64,
}

/// One seed's networks and Adam state, as a single network's run saves them.
pub(super) struct SeedNetworks {
    pub online: QNetwork,
    pub target: QNetwork,
    pub optimizer: Bytes,
}

/// Where a seed's networks start from.
pub(super) enum Start {
    /// A fresh run: the target is a copy of the online network, Adam has no state yet.
    Fresh,
    /// A saved run: its target network and its Adam state (a single network's record).
    Saved { target: QNetwork, optimizer: Bytes },
}

impl Networks {
    /// The seeds' networks stacked: `online[i]` (on the autodiff device) starting as `starts[i]`
    /// says. Every seed starts fresh, or every seed from a saved run.
    pub fn stack(
        config: &DqnConfig,
        online: Vec<QNetwork>,
        starts: Vec<Start>,
        plain: &Device,
        device: &Device,
    ) -> Result<Networks, OptimizerStateError> {
        let stacked = Population::stack(&online, device);
        let mut targets = Vec::new();
        let mut records = Vec::new();
        for start in starts {
            if let Start::Saved { target, optimizer } = start {
                targets.push(target);
                records.push(optimizer);
            }
        }
        let epsilon = config.adam_epsilon as f32;
        let (target, optimizer) = if targets.is_empty() {
            (stacked.valid(), PopulationAdam::new(epsilon, &stacked))
        } else {
            assert_eq!(
                targets.len(),
                online.len(),
                "every seed fresh or every seed saved"
            );
            let optimizer = PopulationAdam::from_seed_records(epsilon, records, &stacked)?;
            (Population::stack(&targets, plain), optimizer)
        };
        Ok(Networks {
            online: stacked,
            target,
            optimizer,
            plain: plain.clone(),
            device: device.clone(),
        })
    }

    /// The online networks without autodiff: what acts and is evaluated.
    pub fn policy(&self) -> Population {
        self.online.valid()
    }

    /// One gradient step of every seed, each on its own minibatch in `batch` (seed after seed,
    /// `config.batch_size` rows each); returns each seed's loss (the mean over its minibatch).
    /// The loss minimised is the sum of the seeds' losses, so each seed's gradient is the one it
    /// would have alone.
    pub fn gradient_step(
        &mut self,
        config: &DqnConfig,
        rates: &[f64],
        batch: &mut Batch,
        seconds: &mut UpdateSeconds,
    ) -> Vec<f32> {
        let start = std::time::Instant::now();
        let (plain, device) = (&self.plain, &self.device);
        let n = config.batch_size;
        let seeds = self.online.len();
        let take = std::mem::take::<Vec<f32>>;
        let column = |values: Vec<f32>, device: &Device| {
            Tensor::<3>::from_data(TensorData::new(values, [seeds, n, 1]), device)
        };
        let observations = self.online.input(take(&mut batch.observations), n, device);
        let actions = Tensor::<3, Int>::from_data(
            TensorData::new(std::mem::take(&mut batch.actions), [seeds, n, 1]),
            device,
        );
        let next = self
            .target
            .input(take(&mut batch.next_observations), n, plain);
        let rewards = column(take(&mut batch.rewards), plain);
        let continues = column(take(&mut batch.continues), plain);

        // Targets, without autodiff: r + gamma * (1 - terminated) * Q_target(s', a*); with n-step
        // returns r is the discounted sum of up to n rewards and the bootstrap is discounted by
        // gamma^(m - 1) more (a factor left out for n = 1, so one-step targets keep their bits).
        let next_q = self.target.forward(next.clone());
        let next_value = if config.double_dqn {
            let best = self.online.valid().forward(next).argmax(2);
            next_q.gather(2, best)
        } else {
            next_q.max_dim(2)
        };
        let mut bootstrap = next_value.mul(continues).mul_scalar(config.gamma);
        if !batch.extra_discounts.is_empty() {
            bootstrap = bootstrap.mul(column(take(&mut batch.extra_discounts), plain));
        }
        let targets = rewards.add(bootstrap);

        let q_taken = self.online.forward(observations).gather(2, actions);
        let per_sample = match config.loss {
            Loss::Mse => MseLoss::new().forward_no_reduction(q_taken, targets.autodiff()),
            Loss::Huber => HuberLossConfig::new(1.0)
                .init()
                .forward_no_reduction(q_taken, targets.autodiff()),
        };
        let per_seed = per_sample.mean_dim(1);
        let values = per_seed
            .clone()
            .into_data()
            .try_into_vec::<f32>()
            .expect("the loss is f32");
        let forward = std::time::Instant::now();
        seconds.forward += (forward - start).as_secs_f64();
        let mut grads = GradientsParams::from_grads(per_seed.sum().backward(), &self.online);
        if let Some(threshold) = config.max_grad_norm {
            clip_per_seed(&mut grads, &self.online, threshold as f32);
        }
        let backward = std::time::Instant::now();
        seconds.backward += (backward - forward).as_secs_f64();
        let online = std::mem::replace(&mut self.online, self.target.clone());
        self.online = self.optimizer.step_each(rates, online, &mut grads);
        seconds.adam += backward.elapsed().as_secs_f64();
        values
    }

    /// The target networks move to the online ones: a copy, or by `tau` towards them.
    pub fn update_target(&mut self, config: &DqnConfig) {
        self.target = if config.tau >= 1.0 {
            self.online.valid()
        } else {
            self.target.soft_update(&self.online, config.tau)
        };
    }

    /// The networks and Adam state of the seeds at `seeds`, each in the single network's
    /// format; the others' are not copied.
    pub fn cut(&self, seeds: &[usize]) -> Result<Vec<SeedNetworks>, OptimizerStateError> {
        let all = self.online.len();
        let policy = self.online.valid();
        seeds
            .iter()
            .map(|&i| {
                let online = policy.network(i);
                let optimizer = self.optimizer.seed_record(i, all, &online, &self.plain)?;
                Ok(SeedNetworks {
                    online,
                    target: self.target.network(i),
                    optimizer,
                })
            })
            .collect()
    }

    /// Keeps the seeds at `keep` (in that order), their networks and their Adam state; the
    /// others leave.
    pub fn keep(&mut self, keep: &[usize]) {
        self.optimizer = self.optimizer.select(keep, self.online.len());
        self.online = self.online.select(keep, &self.device);
        self.target = self.target.select(keep, &self.plain);
    }
}

/// Clips each seed's gradient of each parameter tensor to the L2 norm `threshold`, as Burn's
/// norm clipping does to a single network's (per parameter tensor); Burn's own, over the stacked
/// tensor, would take one norm over all seeds at once.
fn clip_per_seed(grads: &mut GradientsParams, online: &Population, threshold: f32) {
    for layer in &online.layers {
        for id in [layer.weight.id, layer.bias.id] {
            if let Some(g) = grads.remove::<3>(id) {
                let norm = g.clone().square().sum_dim(2).sum_dim(1).sqrt();
                let coef = norm
                    .add_scalar(f32::MIN_POSITIVE)
                    .recip()
                    .mul_scalar(threshold)
                    .clamp_max(1.0);
                grads.register(id, g.mul(coef));
            }
        }
    }
}
