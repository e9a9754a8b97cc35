//! The model at run time, with no I/O: the [`executor`] that keeps a real cell's
//! state and commands it through the shield, the [`learn`]er that estimates the cell
//! from its events, and [`gym`], the cell as a reinforcement-learning environment.

pub mod executor;
pub mod gym;
pub mod learn;
