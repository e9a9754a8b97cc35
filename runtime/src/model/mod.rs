//! The cell as the runtime sees it: the plain-number [`spec::CellSpec`] and the
//! [`automaton::Automaton`] built from it, whose shield is the only source of actions.
//! Nothing here depends on another folder of the crate.

pub mod automaton;
pub mod spec;
