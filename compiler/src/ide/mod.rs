//! The queries an editor asks about one `.cell` file: its symbols, where a name is
//! defined and used, what the thing under the cursor means, and what may be typed
//! there. The language server (`crate::lsp`) answers requests with them; they know
//! nothing of the protocol (offsets are bytes, spans are `source::Span`), so commands
//! and tests can reuse them.
//!
//! An [`Analysis`] is one run of the checker over a text, keeping the syntax trees of
//! the file and of everything it imports. The index of names is built from the trees,
//! so it exists even when the file has errors (the parser's recovery keeps the rest of
//! the file); facts that need the checked model (a task's durations in ticks, a derived
//! reach set) come from the last model the file produced, which may be stale while the
//! file is broken. Hover says so when it is.

mod analysis;
mod complete;
mod edit;
mod hover;
mod lines;

pub use analysis::{Analysis, SymKind, Symbol};
pub use complete::{Completion, CompletionKind, completions};
pub use edit::{Fix, Hint, fixes, inlay_hints, rename};
pub use hover::hover;
pub use lines::LineIndex;
