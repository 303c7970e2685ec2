//! Policy-gradient learning: REINFORCE with a learned baseline, A2C and PPO, with a categorical
//! policy over a task's discrete actions or a Gaussian one on its continuous action
//! ([`config`]), many seeds trained as one population ([`train`]) and resumed exactly
//! ([`resume`]), on advantages computed as Stable-Baselines3's PPO and A2C compute them
//! ([`rollout`]); and the off-policy actor-critics SAC and TD3 on a continuous action
//! ([`off_policy`]), on the same populations of seeds and networks (`members.rs`).

pub mod config;
mod members;
pub mod off_policy;
pub mod resume;
pub mod rollout;
pub mod train;

pub use config::{ActionDistribution, Anneal, Method, PgConfig, PgConfigError};
