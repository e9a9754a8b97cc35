//! Sound bounds for value iteration: a lower and an upper bound on every state's value,
//! so that each exact number comes with a guaranteed error.
//!
//! Both analyses ([`super::values`], [`super::exact`]) ask for the least fixed point of
//! a monotone Bellman operator `T` (a reachability probability or an expected total
//! time, with min, max or a uniform average over the choices), after graph analysis has
//! fixed the states of value 0, 1 or infinity. [`solve`] works component by component
//! in reverse topological order, keeping two vectors:
//! - the lower bound: Gauss-Seidel from 0, stopped by the plain rule (largest relative
//!   change below `tolerance`), exactly the iteration the analyses always did; every
//!   iterate from 0 stays below the least fixed point;
//! - the upper bound, by optimistic value iteration (Hartmanns and Kaminski, CAV 2020):
//!   a candidate a little above the lower bound, swept by Gauss-Seidel until a whole
//!   sweep lowers no value. Such a vector `u` satisfies `T(u) <= u` (each state's value
//!   was computed from values that only fell afterwards, and `T` is monotone), and by
//!   Knaster-Tarski the least fixed point lies below every such `u`: the bound is
//!   proved, not guessed. When the check fails the lower bound is iterated further and
//!   the candidate widened; after [`ATTEMPTS`] failures the upper bound starts from the
//!   trivial one (`top`: 1 for probabilities, whose sweeps stay proved bounds; infinity
//!   for times, an honest infinite error).
//!
//! Successors outside a component enter the lower sweep with their lower bounds and the
//! upper sweep with their upper bounds, so the bounds hold everywhere by induction.

/// How the error is measured: absolute for probabilities, relative for times.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Scale {
    Absolute,
    Relative,
}

/// The problem's constants.
#[derive(Clone, Copy, Debug)]
pub struct Problem {
    pub scale: Scale,
    /// The plain rule's bound on the largest relative change of a sweep.
    pub tolerance: f64,
    /// At most this many lower sweeps per component.
    pub max_sweeps: u64,
    /// The slack of the first candidate upper bound (in `scale`).
    pub slack: f64,
    /// A trivial upper bound on every value (1 for probabilities, infinity for times).
    pub top: f64,
}

/// Lower and upper bounds per state.
#[derive(Clone, Debug)]
pub struct Bounds {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Lower sweeps over all components (one per acyclic state).
    pub sweeps: u64,
    /// False if some component's lower sweeps hit `max_sweeps`.
    pub converged: bool,
}

/// Candidates tried before the upper bound falls back to `top`.
pub const ATTEMPTS: u32 = 24;
/// The widest candidate, as a multiple of the first slack.
const MAX_WIDEN: f64 = 100.0;
/// Gauss-Seidel sweeps that may try to make a candidate inductive.
const VERIFY_SWEEPS: u32 = 256;

/// One Gauss-Seidel sweep of `comp` on `v`; the largest relative change.
fn sweep(
    comp: &[u32],
    fixed: &[Option<f64>],
    v: &mut [f64],
    update: &impl Fn(usize, &[f64]) -> f64,
) -> f64 {
    let mut change = 0f64;
    for &s in comp {
        let s = s as usize;
        if fixed[s].is_some() {
            continue;
        }
        let new = update(s, v);
        let old = v[s];
        if new != old {
            let d = (new - old).abs() / new.abs().max(old.abs());
            change = if d.is_nan() { f64::INFINITY } else { change.max(d) };
        }
        v[s] = new;
    }
    change
}

/// Gauss-Seidel sweeps of the upper bound until one lowers no value (then `upper` is
/// a proved bound); false if that does not happen within `sweeps` sweeps.
fn verify(
    comp: &[u32],
    fixed: &[Option<f64>],
    upper: &mut [f64],
    update: &impl Fn(usize, &[f64]) -> f64,
    sweeps: u32,
) -> bool {
    for _ in 0..sweeps {
        let mut rose = false;
        for &s in comp {
            let s = s as usize;
            if fixed[s].is_some() {
                continue;
            }
            let new = update(s, upper);
            // NaN counts as a rise: nothing is proved by it.
            rose |= new.is_nan() || new > upper[s];
            upper[s] = new;
        }
        if !rose {
            return true;
        }
    }
    false
}

/// The least fixed point's bounds: `fixed` states keep their value, the others take
/// `update(s, v)`; components in `comps` come successors first, `acyclic(comp)` says
/// whether one pass solves it (a single state without a self-loop).
pub fn solve<'c>(
    comps: impl IntoIterator<Item = &'c [u32]>,
    acyclic: impl Fn(&[u32]) -> bool,
    fixed: &[Option<f64>],
    p: &Problem,
    update: impl Fn(usize, &[f64]) -> f64,
) -> Bounds {
    let mut lower: Vec<f64> = fixed.iter().map(|f| f.unwrap_or(0.0)).collect();
    let mut upper = lower.clone();
    let mut converged = true;
    let mut sweeps = 0u64;
    for comp in comps {
        let single = acyclic(comp);
        let mut rounds = 0u64;
        loop {
            let change = sweep(comp, fixed, &mut lower, &update);
            rounds += 1;
            if single || change < p.tolerance {
                break;
            }
            if rounds >= p.max_sweeps {
                converged = false;
                break;
            }
        }
        if single {
            sweep(comp, fixed, &mut upper, &update);
        } else {
            let (ok, more) = upper_bound(comp, fixed, p, &mut lower, &mut upper, &update);
            rounds += more;
            if !ok {
                fall_back(comp, fixed, p, &mut upper, &update, rounds);
            }
        }
        for &s in comp {
            let s = s as usize;
            upper[s] = upper[s].max(lower[s]);
        }
        sweeps += rounds;
    }
    Bounds { lower, upper, sweeps, converged }
}

/// Optimistic candidates for a cyclic component's upper bound, each checked; the lower
/// bound iterated further after each failure. Whether one was proved, and the extra
/// lower sweeps.
fn upper_bound(
    comp: &[u32],
    fixed: &[Option<f64>],
    p: &Problem,
    lower: &mut [f64],
    upper: &mut [f64],
    update: &impl Fn(usize, &[f64]) -> f64,
) -> (bool, u64) {
    let mut slack = p.slack;
    let mut extra = 0u64;
    let mut batch = 64u64;
    for _ in 0..ATTEMPTS {
        for &s in comp {
            let s = s as usize;
            if fixed[s].is_none() {
                let l = lower[s];
                let c = match p.scale {
                    Scale::Absolute => l + slack,
                    Scale::Relative => l * (1.0 + slack) + slack,
                };
                upper[s] = c.min(p.top);
            }
        }
        if verify(comp, fixed, upper, update, VERIFY_SWEEPS) {
            return (true, extra);
        }
        if extra >= p.max_sweeps {
            break;
        }
        // Closer from below (twice as many sweeps each time), a slightly wider
        // candidate (at most `MAX_WIDEN` times the first).
        for _ in 0..batch {
            sweep(comp, fixed, lower, update);
        }
        extra += batch;
        batch = batch.saturating_mul(2);
        slack = (slack * 2.0).min(p.slack * MAX_WIDEN);
    }
    (false, extra)
}

/// The upper bound from `top` (a fixed point's upper bound whose sweeps stay bounds),
/// swept as many times as the lower bound was.
fn fall_back(
    comp: &[u32],
    fixed: &[Option<f64>],
    p: &Problem,
    upper: &mut [f64],
    update: &impl Fn(usize, &[f64]) -> f64,
    rounds: u64,
) {
    for &s in comp {
        let s = s as usize;
        if fixed[s].is_none() {
            upper[s] = p.top;
        }
    }
    if p.top.is_finite() {
        for _ in 0..rounds.max(1) {
            sweep(comp, fixed, upper, update);
        }
    }
}

/// The error bound of a value given as its lower bound: `upper - lower`, in the
/// problem's scale (relative to the lower bound for times).
pub fn error(lower: f64, upper: f64, scale: Scale) -> f64 {
    if lower == upper {
        return 0.0;
    }
    match scale {
        Scale::Absolute => upper - lower,
        Scale::Relative => (upper - lower) / lower.abs(),
    }
}
