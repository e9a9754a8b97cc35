//! Interval bounds where the plain stopping rule fails: a slow random walk whose value
//! iteration changes by less than the tolerance per sweep while far from the answer.

use cell_runtime::analysis::interval::{self, Problem, Scale};

/// A lazy random walk on `0..n` (from 0: stay or go to 1; from `i`: to `i - 1` or
/// `i + 1`, each with probability 1/2), the target `n`, one tick per step. From `i` the
/// expected time to the target is `n(n+1) - i(i+1)`; the probability of reaching it
/// within the walk is 1. Returns the fixed values and the update.
fn walk(n: usize) -> (Vec<Option<f64>>, impl Fn(usize, &[f64]) -> f64) {
    let mut fixed = vec![None; n + 1];
    fixed[n] = Some(0.0);
    let update = move |s: usize, v: &[f64]| {
        let left = if s == 0 { v[0] } else { v[s - 1] };
        1.0 + 0.5 * left + 0.5 * v[s + 1]
    };
    (fixed, update)
}

fn problem(tolerance: f64) -> Problem {
    Problem {
        scale: Scale::Relative,
        tolerance,
        max_sweeps: 10_000_000,
        slack: 1e-9,
        top: f64::INFINITY,
    }
}

#[test]
fn the_plain_rule_stops_far_from_the_truth_and_the_interval_holds_it() {
    let n = 200;
    let truth = (n * (n + 1)) as f64;
    let comp: Vec<u32> = (0..n as u32).collect();
    let (fixed, update) = walk(n);
    // The plain rule alone, with PRISM's and Storm's default: Gauss-Seidel from 0 until
    // the largest relative change of a sweep is below 1e-6.
    let mut v: Vec<f64> = fixed.iter().map(|f| f.unwrap_or(0.0)).collect();
    let mut plain_sweeps = 0;
    loop {
        let mut change = 0f64;
        for s in 0..n {
            let new = update(s, &v);
            change = change.max((new - v[s]).abs() / new.abs());
            v[s] = new;
        }
        plain_sweeps += 1;
        if change < 1e-6 {
            break;
        }
    }
    let plain = v[0];
    // The same rule inside the interval iteration.
    let naive = interval::solve([comp.as_slice()], |_| false, &fixed, &problem(1e-6), &update);
    let naive_error = interval::error(naive.lower[0], naive.upper[0], Scale::Relative);
    eprintln!(
        "truth {truth}, plain rule {plain} after {plain_sweeps} sweeps; interval [{}, {}] after {} sweeps, error {naive_error}",
        naive.lower[0], naive.upper[0], naive.sweeps
    );
    // The plain rule's value is far off: more than 0.5 % below the truth, 2000 times
    // its tolerance.
    assert!(plain < 0.995 * truth, "{plain} vs {truth}");
    // The interval contains the truth anyway, with an error small as promised.
    assert!(naive.lower[0] <= truth && truth <= naive.upper[0]);
    assert!(naive_error <= 1e-6, "{naive_error}");
    // Every state's interval holds its true value.
    for i in 0..n {
        let t = (n * (n + 1) - i * (i + 1)) as f64;
        assert!(naive.lower[i] <= t && t <= naive.upper[i], "state {i}");
    }
}

#[test]
fn a_probability_is_bounded_absolutely() {
    // The same walk, but from state 0 the walk may also fall into a sink (probability
    // 1/4): the probability of reaching `n` from 0 is below 1.
    let n = 100;
    let mut fixed = vec![None; n + 2];
    fixed[n] = Some(1.0);
    fixed[n + 1] = Some(0.0);
    let update = |s: usize, v: &[f64]| {
        if s == 0 { 0.25 * v[n + 1] + 0.75 * v[1] } else { 0.5 * v[s - 1] + 0.5 * v[s + 1] }
    };
    let comp: Vec<u32> = (0..n as u32).collect();
    let p = Problem { scale: Scale::Absolute, top: 1.0, ..problem(1e-6) };
    let b = interval::solve([comp.as_slice()], |_| false, &fixed, &p, update);
    // Gambler's ruin with a leaky bottom: v_i = a + (1 - a) i / n with v_0 = 0.75 v_1,
    // so a = 0.75 (a + (1 - a)/n), a = 3 / (n + 3).
    let a = 3.0 / (n as f64 + 3.0);
    eprintln!("truth {a}, bounds [{}, {}]", b.lower[0], b.upper[0]);
    assert!(b.lower[0] <= a && a <= b.upper[0]);
    assert!(b.upper[0] - b.lower[0] <= 1e-6);
}
