//! How long work tells how far it has got, without drawing anything: the library calls
//! a [`Progress`] that its caller hands in. The command line draws spinners and bars
//! on a terminal from it; Python, the tests and the benchmarks pass [`Silent`].

/// Where long work reports its phases.
pub trait Progress: Sync {
    /// A phase named `msg` begins, of `len` units when its length is known (a bar),
    /// else of unknown length (a spinner); it ends when the returned value is dropped.
    fn begin(&self, msg: &str, len: Option<u64>) -> Box<dyn Phase + '_>;
}

/// A phase under way.
pub trait Phase {
    /// A new message (a search's live figures, say).
    fn message(&self, msg: String);
    /// How many of the phase's units are done.
    fn position(&self, done: u64);
}

/// Progress that nobody watches.
#[derive(Clone, Copy, Debug, Default)]
pub struct Silent;

impl Progress for Silent {
    fn begin(&self, _: &str, _: Option<u64>) -> Box<dyn Phase + '_> {
        Box::new(Silent)
    }
}

impl Phase for Silent {
    fn message(&self, _: String) {}
    fn position(&self, _: u64) {}
}
