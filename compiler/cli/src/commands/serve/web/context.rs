//! What the web view takes from `cellc serve`: the cell's names, its drawing from
//! above, the bound on a cycle and the tokens ([`Context::of`]), and the executor's
//! in-process connections ([`Hub`], [`Link`]) as its [`Connector`] and [`Line`]s.

use std::path::Path;
use std::sync::Arc;
use std::sync::mpsc::RecvTimeoutError;
use std::time::Duration;

use cell_runtime::model::automaton::Automaton;
use cell_runtime::sched::Evaluator;

use super::super::auth::Tokens;
use super::super::hub::{Hub, Link};
use super::{Connector, Context, Line, TokenRole};

impl Context {
    /// The context of the cell file `path`, compiled to `aut`; `tokens` are `--auth`'s.
    pub(crate) fn of(
        path: &Path,
        aut: &Automaton,
        ev: &Evaluator,
        mode: &str,
        tokens: Option<Tokens>,
    ) -> Context {
        let spec = aut.spec();
        let ticks = ev.lower_bound(&aut.initial());
        Context {
            cell: spec.name.clone(),
            robots: spec.robots.iter().map(|r| r.name.clone()).collect(),
            tasks: spec.tasks.iter().map(|t| t.name.clone()).collect(),
            mode: mode.to_string(),
            map: top_view(path),
            bound_s: (ticks > 0).then(|| ticks as f64 * aut.tick_s()),
            auth: tokens.map(|t| {
                Arc::new(move |token: &str| t.role_of(token).map(|r| r.name().to_string()))
                    as TokenRole
            }),
        }
    }
}

/// `cellc plot`'s view from above of the cell file, if it has geometry (the file
/// compiled once more, for its layout: it checked clean a moment ago).
fn top_view(path: &Path) -> Option<cellc::geometry::plot::TopView> {
    let mut sources = cellc::source::Sources::new();
    let id = cellc::pipeline::load(&mut sources, path).ok()?;
    let compiled = cellc::pipeline::compile_for_plot(&mut sources, id);
    let (cell, layout) = (compiled.cell.as_ref()?, compiled.layout.as_ref()?);
    let view = cellc::geometry::plot::top_view(cell, layout);
    view.homes.iter().any(Option::is_some).then_some(view)
}

impl Connector for Hub {
    fn connect(&self, peer: &str) -> Option<Box<dyn Line>> {
        Hub::connect(self, peer).map(|l| Box::new(l) as Box<dyn Line>)
    }

    fn observe(&self, peer: &str) -> Option<Box<dyn Line>> {
        Hub::observe(self, peer).map(|l| Box::new(l) as Box<dyn Line>)
    }

    fn connections(&self) -> (usize, usize) {
        (self.places.open(), self.places.max)
    }

    fn cell_connected(&self) -> bool {
        self.places.cell_connected()
    }
}

impl Line for Link {
    fn send(&self, lines: Vec<String>) {
        Link::send(self, lines);
    }

    fn recv_timeout(&self, t: Duration) -> Result<String, RecvTimeoutError> {
        Link::recv_timeout(self, t)
    }
}
