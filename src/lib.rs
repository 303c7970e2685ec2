//! cartpole-rl: the classic-control tasks (CartPole-v1, Acrobot-v1, MountainCar-v0, Pendulum-v1,
//! MountainCarContinuous-v0 and the cart-pole swing-up, each exact to its reference
//! implementation, and a physical cart-pole),
//! learned with tabular Q-learning, a Deep Q-Network on Burn, neuroevolution and imitation, with
//! the classical controllers beside them; checkpoints, evaluation of any saved model (a Q-table,
//! a network checkpoint or a controller file), disturbances and experiments over seeds.
//!
//! The layout is the architecture, and data flows one way, down this list (each module imports
//! only those below it):
//! - [`report`]: what people look at, drawn from the plain data the others return: markdown
//!   tables, plots, GIFs and the terminal animation. It sits on top, beside the binary.
//! - [`experiments`]: sweeps and their shards, the learner comparison and robustness curves;
//!   they train and evaluate, and return data.
//! - [`rig`]: a real rig: its log format, the physical model identified from logs, the line
//!   protocol, a rig emulated in real time, and the control loop running a saved policy against
//!   a rig inside a safety envelope.
//! - [`export`]: a saved network model as source for another program (C99 without heap),
//!   reading the learners' checkpoints.
//! - [`learners`]: tabular Q-learning, the DQN (network, populations, replay, the training loop
//!   by phase, run folders, resuming, many seeds), neuroevolution and imitation, and loading a
//!   saved model of any kind.
//! - [`control`]: the classical controllers (LQR, the energy-based swing-up) as policies that
//!   load and play as saved models do; below the learners, which load them.
//! - [`eval`]: greedy evaluation over many episodes in the batched task, with disturbances;
//!   below the learners, since training evaluates as it goes.
//! - [`tasks`]: the environments, one shape for all; they know nothing of learners. [`bench`]
//!   measures their throughput.
//! - [`config`], [`stats`], [`store`], [`rng`], [`linalg`]: small shared pieces at the bottom:
//!   TOML reading, quartiles, seed ranges and the parallel runner, atomic writes, locks, file
//!   formats and the upgrade of older layouts, NumPy's generator, small dense linear algebra.
//!
//! The `cartpole` binary (`src/cli/`, one file per command family) uses only this public API.

pub mod bench;
pub mod config;
pub mod control;
pub mod eval;
pub mod experiments;
pub mod export;
pub mod learners;
pub mod linalg;
pub mod report;
pub mod rig;
pub mod rng;
pub mod serve;
pub mod stats;
pub mod store;
pub mod tasks;
