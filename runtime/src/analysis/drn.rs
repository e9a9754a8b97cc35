//! An explored chain in Storm's explicit format (DRN), so that Storm checks the chain of
//! a scheduler without cellc's help: `cellc prism --scheduler S --format drn`.
//!
//! The file is a DTMC with one state per explored state (index 0 the initial one, label
//! `init`), the labels of the PRISM output (`cycle_completed`, `stuck`, `collision`,
//! `done_T`, `interrupted_R`, `idle_R`, `busy_R`, `at_R_L`) and its two reward models,
//! `time` in seconds and `ticks` (for Storm's reward-bounded `F{"ticks"}<=N`): a
//! state's reward is the time its step lets pass. A state with
//! several choices (the whole MDP, read under the uniform scheduler as the PRISM dtmc
//! reads it) has them merged, each weighted alike; its reward is their mean (right for
//! expected times, not for reward bounds). DRN declares a label by its use, so one that
//! holds in no state is absent from the file. A state
//! where the path ends (`cycle_completed`, or stuck) gets the self-loop Storm gives it
//! in the PRISM model, with no reward, so state counts are the same.
//!
//! A chain explored only up to some number of interruptions
//! ([`super::levels`]) has unexplored *frontier* states: each gets the label `frontier`,
//! the bound on the time left of [`super::tail::TailBound::ticks_left`] as its reward
//! and one transition to a `cycle_completed` state. Storm's expected cycle time on such
//! a file is then the upper end of cellc's bracket, `P=? [F "frontier"]` the weight of
//! the part left out, and every probability within that weight of the chain's.

use std::io::{self, Write};

use super::explore::StateSpace;
use crate::model::automaton::Automaton;
use crate::model::spec::LocalLoc;

/// Write `space` (explored from `aut`) as DRN to `out`.
pub fn write_drn(aut: &Automaton, space: &StateSpace, out: &mut dyn Write) -> io::Result<()> {
    let spec = aut.spec();
    let n = space.n_states();
    let mut w = io::BufWriter::new(out);
    writeln!(w, "// The chain of cell `{}` over one cycle, written by cellc.", spec.name)?;
    writeln!(w, "@type: DTMC")?;
    writeln!(w, "@parameters")?;
    writeln!(w)?;
    writeln!(w, "@reward_models")?;
    writeln!(w, "time ticks")?;
    writeln!(w, "@nr_states")?;
    writeln!(w, "{n}")?;
    writeln!(w, "@nr_choices")?;
    writeln!(w, "{n}")?;
    writeln!(w, "@model")?;
    let mut stuck = vec![false; n];
    for &d in space.deadlocks() {
        stuck[d as usize] = true;
    }
    let mut row: Vec<(usize, f64)> = Vec::new();
    let mut labels = String::new();
    // Where a frontier state leads: the first `cycle_completed` state (see the module
    // documentation), itself if there is none.
    let end = (0..n).find(|&s| space.is_goal(s));
    let tail = super::tail::TailBound::new(aut);
    for (s, &stuck) in stuck.iter().enumerate() {
        let st = space.state(aut, s).expect("an explored state");
        labels.clear();
        if s == 0 {
            labels.push_str(" init");
        }
        if space.is_goal(s) {
            labels.push_str(" cycle_completed");
        }
        if stuck {
            labels.push_str(" stuck");
        }
        if space.is_collision(s) {
            labels.push_str(" collision");
        }
        for (t, task) in spec.tasks.iter().enumerate() {
            if aut.label_done(&st, t) {
                labels.push_str(" done_");
                labels.push_str(&task.name);
            }
        }
        for (r, robot) in spec.robots.iter().enumerate() {
            let name = &robot.name;
            if aut.label_interrupted(&st, r) {
                labels.push_str(&format!(" interrupted_{name}"));
            }
            if aut.label_idle(&st, r) {
                labels.push_str(&format!(" idle_{name}"));
            }
            if aut.label_busy(&st, r) {
                labels.push_str(&format!(" busy_{name}"));
            }
            for l in 0..robot.locations() as LocalLoc {
                if aut.label_at(&st, r, l) {
                    let at = robot.task_at(l).map_or("home", |t| spec.tasks[t].name.as_str());
                    labels.push_str(&format!(" at_{name}_{at}"));
                }
            }
        }
        let cs = space.choices(s);
        row.clear();
        let mut ticks = 0.0;
        if space.is_frontier(s) {
            labels.push_str(" frontier");
            ticks = tail.ticks_left(&st);
            row.push((end.unwrap_or(s), 1.0));
        } else if cs.is_empty() {
            row.push((s, 1.0));
        } else {
            let k = cs.len() as f64;
            for c in cs {
                ticks += space.reward(s, c) / k;
                for b in space.branches(c) {
                    let (to, p) = space.branch(b);
                    row.push((to, p / k));
                }
            }
            row.sort_unstable_by_key(|e| e.0);
            row.dedup_by(|next, kept| {
                if next.0 == kept.0 {
                    kept.1 += next.1;
                    true
                } else {
                    false
                }
            });
        }
        let seconds = ticks * space.tick_s();
        writeln!(w, "state {s} [{seconds}, {ticks}]{labels}")?;
        writeln!(w, "\taction 0 [0, 0]")?;
        for &(to, p) in &row {
            writeln!(w, "\t\t{to} : {p}")?;
        }
    }
    w.flush()
}
