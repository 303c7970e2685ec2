//! Experiments over seeds: sweeps of configurations, the report's learner comparison, the
//! benchmark of every learner over the task family, the reality gap between CartPole and the
//! physical cart-pole, and robustness curves of saved models. Each
//! trains and evaluates through the layers below.

pub mod benchmark;
pub mod compare;
pub mod reality_gap;
pub mod robustness;
pub mod shard;
pub mod sweep;
