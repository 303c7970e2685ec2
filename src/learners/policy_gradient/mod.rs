//! Policy-gradient learning: what a rollout of several lanes teaches, as Stable-Baselines3's
//! PPO and A2C compute it ([`rollout`]).

pub mod rollout;
