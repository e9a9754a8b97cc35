//! PRISM source for external checking with PRISM or Storm, exactly SEMANTICS.md's
//! automaton ("In PRISM"): one module per robot (`loc`, `tgt`, `ph`, `rt`) and per task
//! (`done`), one command per `assign`, `home` and `recover` action, `advance` as one
//! action synchronised over every module, a label for every atom of the property
//! language, and the reward structure `"time"` in seconds.
//!
//! One cycle. Every property speaks of one cycle (docs/SEMANTICS.md, "What a property
//! means"), so by default ([`Cycles::One`]) a `cycle_completed` state is absorbing: its
//! only command is a self-loop `[cycle_end]`, and PRISM and Storm read every path
//! formula of the properties file as written, over the one cycle. [`Cycles::Repeat`]
//! keeps the older cyclic model, where a `[reset]` from `cycle_completed` starts the
//! next cycle; its properties file then translates each path formula so that it still
//! speaks of the first cycle (`F b` becomes `!"cycle_completed" U b`, and so on, see
//! [`Emitter::path`]), because on the cyclic model `F b` of any event that is possible
//! in some cycle has probability 1.
//!
//! The text is generated from the same [`CellSpec`] as the runtime automaton; the
//! checked model only supplies names and source lines for comments. Output is
//! deterministic: the same input gives byte-identical text.
//!
//! Encoding. Locations are the robot's local indices (0 = home, k = the k-th task of
//! its reach set, listed in a comment per module); `tgt = -1` means no target; phases
//! are the constants `IDLE`..`REPAIRING`. Every timing and probability is a named
//! constant at the top, so an engineer can change it by hand (keep each `rt` range
//! large enough: its bound is the largest timing of that robot).
//!
//! What PRISM cannot say:
//! - a task of zero duration would have to be marked done in the same synchronised step
//!   as the interruption draw of the robot arriving there, but the draw and `done` live
//!   in different modules; such cells are rejected with E0701 (the runtime handles
//!   them);
//! - `F <= T` bounds time, not steps, and PRISM has no time-bounded operator for steps of
//!   varying length; such properties are written in Storm's reward-bounded form
//!   (`F{"time"}<=T`) and commented out, so that PRISM can still read the file.

mod emitter;
mod formulas;
mod model;
mod modules;
mod options;
mod props;

pub use options::{Cycles, ModelType, PrismOptions, PrismOutput};

use cell_runtime::model::spec::{CellSpec, PairBlock};

use crate::diagnostics::{Code, Diagnostic};
use crate::model::Cell;
use crate::source::Sources;
use emitter::Emitter;
use props::{reward_expressible, time_bound};

/// Emit the model and the properties. Errors (E0701) when the cell has a task of zero
/// duration, which PRISM's synchronised step cannot express.
pub fn emit(
    spec: &CellSpec,
    cell: &Cell,
    sources: &Sources,
    opts: &PrismOptions,
) -> Result<PrismOutput, Vec<Diagnostic>> {
    let mut errors = Vec::new();
    for (r, robot) in spec.robots.iter().enumerate() {
        for (i, &t) in robot.reach.iter().enumerate() {
            if robot.work_ticks[i] == 0 {
                errors.push(
                    Diagnostic::new(
                        Code::E0701,
                        format!("task `{}` takes zero time for robot `{}`, which PRISM cannot express", spec.tasks[t].name, robot.name),
                    )
                    .primary(cell.tasks[t].span, "zero duration")
                    .secondary(cell.robots[r].span, "this robot can do it")
                    .help("give the task a duration of at least one tick; the runtime back end accepts it as it is"),
                );
            }
        }
    }
    if !errors.is_empty() {
        return Err(errors);
    }
    // Per robot, the conflicts of its motions with each other robot's (ascending), read
    // from the relation's bit blocks: the block itself for the lower robot of a pair,
    // its transpose for the higher one.
    let mut transposed: Vec<PairBlock> = Vec::new();
    for blk in spec.conflicts.blocks() {
        transposed.push(blk.transposed());
    }
    let mut oriented: Vec<Vec<&PairBlock>> = vec![Vec::new(); spec.robots.len()];
    for blk in spec.conflicts.blocks().iter().chain(&transposed) {
        oriented[blk.a()].push(blk);
    }
    for o in &mut oriented {
        o.sort_by_key(|blk| blk.b());
    }
    let e = Emitter {
        spec,
        cell,
        sources,
        opts,
        oriented,
    };
    let mut warnings = Vec::new();
    for p in &cell.properties {
        if let Some(b) = time_bound(&p.query) {
            warnings.push(
                Diagnostic::new(
                    Code::W0702,
                    format!(
                        "property `{}` has a time bound ({} s), which PRISM cannot check",
                        p.name,
                        crate::text::fmt_num(b)
                    ),
                )
                .primary(p.span, "time-bounded")
                .help("the properties file keeps it in Storm's reward-bounded form, commented out; check it with Storm, `cellc explore` or `cellc verify`"),
            );
        }
        if opts.cycles == Cycles::Repeat && !reward_expressible(&p.query) {
            warnings.push(
                Diagnostic::new(
                    Code::W0703,
                    format!(
                        "property `{}`: the cyclic model (--cycles repeat) cannot express an expected time until a state other than cycle_completed",
                        p.name
                    ),
                )
                .primary(p.span, "left out of the properties file")
                .help("emit the default one-cycle model (without --cycles repeat), where `R =? [ F s ]` is the expected time until `s` within the cycle"),
            );
        }
    }
    Ok(PrismOutput {
        model: e.model(),
        props: e.props(),
        warnings,
    })
}
