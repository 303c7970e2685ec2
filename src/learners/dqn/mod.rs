//! Deep Q-Network on Burn, on the networks and populations of [`crate::learners::population`]:
//! a population's gradient steps ([`update`]), the replay ring buffer ([`replay`]),
//! hyper-parameters ([`config`]); the training loop by phase ([`train`]), the files of a run
//! folder ([`run_folder`]) and checkpoints ([`checkpoint`]), resuming ([`resume`]), many seeds at
//! once ([`seeds`]), the loop's timings ([`timing`]), errors ([`error`]), and a run's history
//! read back from its folder ([`history`]).

pub mod checkpoint;
pub mod config;
pub mod error;
pub mod history;
pub mod replay;
pub mod resume;
pub mod run_folder;
pub mod seeds;
pub mod timing;
pub mod train;
mod update;
