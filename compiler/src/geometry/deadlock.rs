//! The deadlock checks of SEMANTICS.md on the conflict relation.
//!
//! - E0503: a robot standing at home conflicts with some motion of another robot. Home
//!   must be a safe place to park; one error per (robot at home, other robot), with the
//!   number of motions concerned and an example.
//! - W0504: a motion home of robot A, from a task, conflicts with robot B standing at a
//!   task: if each blocks the other's way home the cell can deadlock. One warning per
//!   ordered robot pair (A, B), with the count and an example, so that a large cell
//!   does not print thousands.

use super::layout::{Layout, Motion};
use crate::diagnostics::{Code, Diagnostic};
use crate::model::{Cell, Loc, RobotId};

pub fn check(cell: &Cell, layout: &Layout, diags: &mut Vec<Diagnostic>) {
    // Only robot pairs with some conflict can matter; query their bits directly
    // rather than walking the whole relation (it can hold millions of pairs).
    let mut pairs: Vec<(RobotId, RobotId)> = layout
        .blocks
        .iter()
        .flat_map(|blk| [(blk.a, blk.b), (blk.b, blk.a)])
        .collect();
    pairs.sort_unstable();
    for (a, b) in pairs {
        let (la, lb) = (&layout.robots[a], &layout.robots[b]);
        let (na, nb) = (la.len(), lb.len());
        // E0503: `a` standing at home (motion index 0) against every motion of `b`.
        let hits: Vec<Motion> = (0..nb * nb)
            .filter(|&m| layout.conflict_ix(a, 0, b, m).is_some())
            .map(|m| lb.motion(b, m))
            .collect();
        if !hits.is_empty() {
            diags.push(home_unsafe(cell, a, b, &hits));
        }
        // W0504: `a` going home from task i against `b` standing at task j, where the
        // two standing still at i and j is itself possible.
        let mut ways = Vec::new();
        for i in 1..na {
            for j in 1..nb {
                if layout.conflict_ix(a, i * na, b, j * nb + j).is_some()
                    && layout.conflict_ix(a, i * na + i, b, j * nb + j).is_none()
                {
                    ways.push((la.locations[i], lb.locations[j]));
                }
            }
        }
        if !ways.is_empty() {
            diags.push(way_home_blocked(cell, layout, a, b, &ways));
        }
    }
}

fn motion_text(cell: &Cell, m: &Motion) -> String {
    if m.from == m.to {
        format!("standing at {}", cell.loc_name(m.from))
    } else {
        format!("{} -> {}", cell.loc_name(m.from), cell.loc_name(m.to))
    }
}

fn loc_span(cell: &Cell, r: RobotId, l: Loc) -> Option<crate::source::Span> {
    match l {
        Loc::Home => cell.robots[r].home_span,
        Loc::Task(t) => cell.tasks[t].pos_span,
    }
}

fn home_unsafe(cell: &Cell, a: RobotId, b: RobotId, hits: &[Motion]) -> Diagnostic {
    let (ra, rb) = (&cell.robots[a], &cell.robots[b]);
    // The example: prefer a motion that ends at a task (its position is a good span).
    let ex = hits.iter().find(|m| m.from == m.to).unwrap_or(&hits[0]);
    let mut d = Diagnostic::new(
        Code::E0503,
        format!(
            "robot `{}` standing at home conflicts with {} of robot `{}` (e.g. `{}` {})",
            ra.name,
            if hits.len() == 1 {
                "a motion".to_string()
            } else {
                format!("{} motions", hits.len())
            },
            rb.name,
            rb.name,
            motion_text(cell, ex)
        ),
    )
    .primary(
        ra.home_span.unwrap_or(ra.span),
        format!("`{}` parked here is too close to `{}`", ra.name, rb.name),
    );
    let ex_loc = if ex.to == Loc::Home { ex.from } else { ex.to };
    if let Some(s) = loc_span(cell, b, ex_loc) {
        d = d.secondary(s, format!("`{}` {}", rb.name, motion_text(cell, ex)));
    }
    let listed: Vec<String> = hits.iter().take(6).map(|m| motion_text(cell, m)).collect();
    d = d.note(format!(
        "motions of `{}` that come within clearance of `{}`'s arm at home: {}{}",
        rb.name,
        ra.name,
        listed.join(", "),
        if hits.len() > listed.len() {
            ", …"
        } else {
            ""
        }
    ));
    d.help(format!(
        "home must be a safe place to park: move `{}`'s home (or base) away from `{}`'s working area, or take the tasks that bring `{}` there out of its reach",
        ra.name, rb.name, rb.name
    ))
}

fn way_home_blocked(
    cell: &Cell,
    layout: &Layout,
    a: RobotId,
    b: RobotId,
    ways: &[(Loc, Loc)],
) -> Diagnostic {
    let (ra, rb) = (&cell.robots[a], &cell.robots[b]);
    let (from, standing) = ways[0];
    // Mutual: `b`'s way home from `standing` is blocked by `a` standing at `from` too.
    let mutual = ways
        .iter()
        .filter(|&&(x, y)| {
            let back = Motion {
                robot: b,
                from: y,
                to: Loc::Home,
            };
            let stay = Motion {
                robot: a,
                from: x,
                to: x,
            };
            layout.conflict(back, stay).is_some()
        })
        .count();
    let mut d = Diagnostic::new(
        Code::W0504,
        format!(
            "robot `{}`'s way home can be blocked by robot `{}` standing at a task ({} case{}, e.g. `{}` {} -> home while `{}` stands at {})",
            ra.name,
            rb.name,
            ways.len(),
            if ways.len() == 1 { "" } else { "s" },
            ra.name,
            cell.loc_name(from),
            rb.name,
            cell.loc_name(standing)
        ),
    );
    if let Some(s) = loc_span(cell, a, from) {
        d = d.primary(s, format!("`{}` leaves from here for home", ra.name));
    }
    if let Some(s) = loc_span(cell, b, standing) {
        d = d.secondary(s, format!("`{}` standing here is in the way", rb.name));
    }
    d.note(if mutual > 0 {
        format!(
            "in {mutual} of these cases `{}`'s way home is blocked by `{}` in turn: if neither has another move, neither can go home (a deadlock)",
            rb.name, ra.name
        )
    } else {
        format!(
            "`{}` must move away before `{}` can go home; should it wait for `{}`, the cell deadlocks",
            rb.name, ra.name, ra.name
        )
    })
    .note("the runtime and Storm report whether such a state is reachable")
    .help("move a home or a task, or declare the order of these tasks with `after`")
}
