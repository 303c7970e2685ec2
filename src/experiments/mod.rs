//! Experiments over seeds: sweeps of configurations, the report's learner comparison, and
//! robustness curves of saved models. Each trains and evaluates through the layers below.

pub mod compare;
pub mod robustness;
pub mod shard;
pub mod sweep;
