//! Lowering: from the checked model and its derived layout to the back ends.
//!
//! [`automaton::spec`] builds the runtime's [`cell_runtime::model::spec::CellSpec`], the one
//! normalized form of the cell; [`prism`] prints PRISM source from that same spec (plus
//! the names and source lines it uses for comments), so both back ends implement one
//! meaning.

pub mod automaton;
pub mod prism;
pub mod props;
