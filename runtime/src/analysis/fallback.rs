//! The *fallback schedule*: a simple scheduler whose expected cycle time from any state
//! is computed exactly and cheaply, so that it bounds the optimum from above where the
//! state space is not explored ([`super::partial`]).
//!
//! From a state, the fallback starts nothing new until every robot is idle at home: it
//! takes every broken robot home for repair and sends every idle robot home as soon as
//! the shield allows (zero-time actions first, in robot order), and lets time pass
//! otherwise. Once all robots are home it does the open tasks one trip at a time: a robot
//! goes to one task and back (if it is interrupted there, it is repaired and the trip is
//! tried again), the others wait at home. The next trip is the one of least expected
//! time among those the shield allows (a choice made from the state alone, so the
//! fallback is a policy of the cell and its value an upper bound on the optimum; a
//! best order over the sets of tasks done would cost 2^tasks).
//!
//! Its value is exact: from a state, the paths until every robot is home are few (one
//! branch per robot that may be interrupted on arriving), and they are enumerated; a
//! trip that ends interrupted returns to the state it started from, which makes its
//! expected time a geometric sum. A state where the fallback is stuck (a robot that
//! cannot get home because another stands in its way, and nothing is busy) is given an
//! infinite value: still a bound, only a useless one.

use crate::model::automaton::{Action, Automaton, Outcomes, Phase, State};
use crate::model::spec::HOME;

/// At most this many paths from one state until all robots are home (2^4 arrivals at
/// once, a few times over); beyond, the state gets an infinite value.
const MAX_PATHS: usize = 4096;
/// At most this many steps on one path (every robot finishing its phases, going home
/// and being repaired takes a few dozen).
const MAX_STEPS: usize = 512;

/// The fallback schedule's exact expected ticks to `cycle_completed`, per state.
pub struct Fallback<'a> {
    aut: &'a Automaton,
    /// Values of the states where every robot is idle at home, by packed key.
    home: hashbrown::HashMap<Vec<u8>, f64, foldhash::fast::FixedState>,
}

/// One way from a state to all robots at home: its probability, its ticks and where it
/// ends (`None`: stuck).
type Path = (f64, f64, Option<State>);

impl<'a> Fallback<'a> {
    pub fn new(aut: &'a Automaton) -> Fallback<'a> {
        Fallback {
            aut,
            home: hashbrown::HashMap::with_hasher(foldhash::fast::FixedState::with_seed(7)),
        }
    }

    /// The fallback's expected ticks from `s` to `cycle_completed` (infinite when it
    /// may get stuck).
    pub fn value(&mut self, s: &State) -> f64 {
        if self.aut.cycle_completed(s) {
            return 0.0;
        }
        let Some(paths) = self.settle(s.clone()) else {
            return f64::INFINITY;
        };
        let mut total = 0.0;
        for (p, t, end) in paths {
            let Some(end) = end else {
                return f64::INFINITY;
            };
            total += p * (t + self.at_home(&end));
        }
        total
    }

    fn all_home(&self, s: &State) -> bool {
        s.robots().iter().all(|r| r.phase == Phase::Idle && r.loc == HOME)
    }

    /// The value of a state where every robot is idle at home: the cheapest next trip,
    /// then the value where it ends.
    fn at_home(&mut self, s: &State) -> f64 {
        if self.aut.cycle_completed(s) {
            return 0.0;
        }
        let key = self.aut.key(s);
        if let Some(&v) = self.home.get(&key) {
            return v;
        }
        // Guards against a cycle of trips (none exists: a trip that does not end where
        // it began ends with one more task done).
        self.home.insert(key.clone(), f64::INFINITY);
        let mut actions = Vec::new();
        self.aut.allowed(s, &mut actions);
        // The cheapest trip: its expected time (tried again until it is not
        // interrupted) and where it ends, with the probabilities given that.
        let mut best: Option<(f64, Vec<(f64, State)>)> = None;
        for a in actions.iter().filter(|a| matches!(a, Action::Assign { .. })) {
            let mut next = s.clone();
            self.aut.apply(&mut next, *a);
            let Some(paths) = self.settle(next) else { continue };
            // Paths back to `s` (the trip was interrupted) are tried again.
            let (mut back, mut time, mut stuck) = (0.0, 0.0, false);
            let mut ends = Vec::new();
            for (p, t, end) in paths {
                time += p * t;
                match end {
                    None => stuck = true,
                    Some(e) if self.aut.key(&e) == key => back += p,
                    Some(e) => ends.push((p, e)),
                }
            }
            if stuck || back >= 1.0 {
                continue;
            }
            let trip = time / (1.0 - back);
            if best.as_ref().is_none_or(|(b, _)| trip < *b) {
                ends.iter_mut().for_each(|(p, _)| *p /= 1.0 - back);
                best = Some((trip, ends));
            }
        }
        let value = match best {
            Some((trip, ends)) => trip + ends.iter().map(|(p, e)| p * self.at_home(e)).sum::<f64>(),
            None => f64::INFINITY,
        };
        self.home.insert(key, value);
        value
    }

    /// Every path from `s` until all robots are idle at home (or the cycle is
    /// complete) under the fallback; `None` beyond [`MAX_PATHS`] paths.
    fn settle(&self, s: State) -> Option<Vec<Path>> {
        let aut = self.aut;
        let mut out = Vec::new();
        let mut stack = vec![(s, 1.0, 0.0, 0usize)];
        let mut actions = Vec::new();
        let mut outcomes = Outcomes::new();
        while let Some((mut s, p, t, steps)) = stack.pop() {
            if out.len() + stack.len() > MAX_PATHS {
                return None;
            }
            if aut.cycle_completed(&s) || self.all_home(&s) {
                out.push((p, t, Some(s)));
                continue;
            }
            if steps >= MAX_STEPS {
                out.push((p, t, None));
                continue;
            }
            aut.allowed(&s, &mut actions);
            let zero = actions
                .iter()
                .find(|a| matches!(a, Action::Recover { .. }))
                .or_else(|| actions.iter().find(|a| matches!(a, Action::Home { .. })));
            if let Some(&a) = zero {
                aut.apply(&mut s, a);
                stack.push((s, p, t, steps + 1));
            } else if actions.contains(&Action::Advance) {
                let Ok(dt) = aut.advance_outcomes(&s, &mut outcomes) else {
                    return None;
                };
                for (next, q) in outcomes.iter() {
                    stack.push((next.clone(), p * q, t + dt as f64, steps + 1));
                }
            } else {
                out.push((p, t, None));
            }
        }
        Some(out)
    }
}
