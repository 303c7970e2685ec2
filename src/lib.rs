//! cartpole-rl: the classic-control tasks (CartPole-v1, Acrobot-v1, MountainCar-v0 and the
//! cart-pole swing-up), each exact to its reference implementation, with tabular Q-learning and a
//! Deep Q-Network on Burn, checkpoints, evaluation, disturbances and experiments over seeds.
//!
//! The layout is the architecture, and data flows one way, down this list:
//! - [`experiments`]: sweeps, the learner comparison and robustness curves; they train and
//!   evaluate, so they sit above everything they use.
//! - [`learners`]: tabular Q-learning and the DQN (network, replay, training loop,
//!   checkpoints), and loading a saved model of either kind.
//! - [`eval`]: greedy evaluation over many episodes in the batched task, with disturbances;
//!   below the learners, since training evaluates as it goes.
//! - [`tasks`]: the environments, one shape for all; they know nothing of learners.
//! - [`report`]: plots and rendering, which draw what the others produce.
//! - [`rng`], [`stats`], [`store`], [`config`]: small shared pieces at the bottom: NumPy's
//!   generator, quartiles, seed ranges and the parallel runner, atomic writes and format checks,
//!   TOML reading.
//!
//! The `cartpole` binary uses only this public API; [`bench`] measures throughput for it.

pub mod bench;
pub mod config;
pub mod eval;
pub mod experiments;
pub mod learners;
pub mod report;
pub mod rng;
pub mod stats;
pub mod store;
pub mod tasks;
