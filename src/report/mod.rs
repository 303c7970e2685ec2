//! What people look at, drawn from the plain data that the layers below return: markdown tables
//! of results, plots (learning curves, robustness curves, policy maps, episode GIFs) and the
//! terminal animation. The pictures draw a task through its [`crate::tasks::Sketch`], so every
//! task is drawn by the same code. This is the top of the library, beside the command line.

pub mod plot;
pub mod render;
pub mod tables;
