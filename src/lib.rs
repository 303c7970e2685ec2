//! cartpole-rl: a Gymnasium-exact CartPole-v1 environment, tabular Q-learning and a Deep
//! Q-Network on Burn, with checkpoints and evaluation.
//!
//! Data flows one way: config -> environment + learner -> transitions -> replay -> Burn update
//! -> checkpoint -> evaluation. The environment ([`env`]) knows nothing of learners; learners
//! see it through [`env::Environment`]; the `cartpole` binary uses only this public API.

pub mod bench;
pub mod checkpoint;
pub mod compare;
pub mod config;
pub mod disturb;
pub mod dqn;
pub mod env;
pub mod eval;
pub mod plot;
pub mod render;
pub mod rng;
pub mod robustness;
pub mod schedule;
pub mod sweep;
pub mod tabular;
