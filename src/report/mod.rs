//! What people look at: plots (learning curves, robustness curves, policy maps, episode GIFs)
//! and the terminal animation. Both draw a task through its [`crate::tasks::Sketch`], so every
//! task is drawn by the same code.

pub mod plot;
pub mod render;
