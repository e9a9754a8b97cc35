//! The options of the PRISM output (model type, one cycle or repeated cycles, the
//! shield) and what it returns.

use crate::diagnostics::Diagnostic;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ModelType {
    Mdp,
    Dtmc,
}

impl ModelType {
    pub fn keyword(self) -> &'static str {
        match self {
            ModelType::Mdp => "mdp",
            ModelType::Dtmc => "dtmc",
        }
    }
}

/// What happens after a completed cycle (see the module documentation).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cycles {
    /// `cycle_completed` is absorbing: the model is one cycle (the default).
    One,
    /// A `reset` starts the next cycle; the properties are translated to the first.
    Repeat,
}

#[derive(Clone, Debug)]
pub struct PrismOptions {
    pub model: ModelType,
    pub cycles: Cycles,
    /// Guard every action by the conflict relation (the shield). Only tests turn this
    /// off, to see Storm find the collisions the shield otherwise prevents.
    pub shield: bool,
    /// The file name for the header comment.
    pub source_name: String,
}

impl Default for PrismOptions {
    fn default() -> Self {
        PrismOptions {
            model: ModelType::Mdp,
            cycles: Cycles::One,
            shield: true,
            source_name: String::new(),
        }
    }
}

/// The PRISM model and its properties file.
#[derive(Clone, Debug, PartialEq)]
pub struct PrismOutput {
    pub model: String,
    pub props: String,
    /// Properties the properties file cannot give PRISM as written (W0702).
    pub warnings: Vec<Diagnostic>,
}
