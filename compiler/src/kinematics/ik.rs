//! Inverse kinematics: Levenberg–Marquardt (damped least squares) on the tool pose
//! error, with central-difference Jacobians, joint limits enforced by clamping every
//! step, several seeds (the reference configuration, the zero configuration, then a
//! fixed series from a seeded generator), and the accepted solution closest to the
//! reference in point-to-point time preferred. A target fixes the tool point and the
//! tool's z axis (the approach); the rotation about it is free unless the target also
//! fixes the x axis. Deterministic: the seeds come from a fixed seed.

use nalgebra::{DMatrix, DVector, Vector3};
use rand::{Rng, SeedableRng};

use super::Placed;

/// Where the tool must be: its point and z axis in the cell, and optionally its x axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Target {
    pub pos: Vector3<f64>,
    pub z: Vector3<f64>,
    pub x: Option<Vector3<f64>>,
}

/// The target of a tool point and approach direction (unit) in the cell.
pub fn target(pos: [f64; 3], normal: [f64; 3]) -> Target {
    Target {
        pos: Vector3::new(pos[0], pos[1], pos[2]),
        z: Vector3::new(normal[0], normal[1], normal[2]),
        x: None,
    }
}

/// A solution is accepted when the pose error (metres, and unit-vector differences)
/// is below this.
pub const TOLERANCE: f64 = 1e-10;

/// How many seeds besides the reference and the zero configuration.
pub const RANDOM_SEEDS: usize = 24;

fn residual(p: &Placed, q: &[f64], t: &Target) -> DVector<f64> {
    let f = p.tcp(q);
    let pos = f.translation.vector - t.pos;
    let z = f.rotation * Vector3::z() - t.z;
    let mut v: Vec<f64> = vec![pos.x, pos.y, pos.z, z.x, z.y, z.z];
    if let Some(x) = t.x {
        let xe = f.rotation * Vector3::x() - x;
        v.extend([xe.x, xe.y, xe.z]);
    }
    DVector::from_vec(v)
}

fn clamp(p: &Placed, q: &mut [f64]) {
    for (x, j) in q.iter_mut().zip(&p.model.joints) {
        *x = x.clamp(j.lower, j.upper);
    }
}

/// Levenberg–Marquardt from one seed; the configuration when it converges.
pub fn solve_from(p: &Placed, t: &Target, seed: &[f64], limits: bool) -> Option<Vec<f64>> {
    let n = p.model.dof();
    let mut q = seed.to_vec();
    if limits {
        clamp(p, &mut q);
    }
    let mut r = residual(p, &q, t);
    let mut e = r.norm_squared();
    let mut lambda = 1e-3;
    for _ in 0..200 {
        if e.sqrt() < TOLERANCE * 1e-2 {
            break;
        }
        let m = r.len();
        let mut jac = DMatrix::<f64>::zeros(m, n);
        let h = 1e-6;
        let mut qq = q.clone();
        for k in 0..n {
            qq[k] = q[k] + h;
            let a = residual(p, &qq, t);
            qq[k] = q[k] - h;
            let b = residual(p, &qq, t);
            qq[k] = q[k];
            jac.set_column(k, &((a - b) / (2.0 * h)));
        }
        let jt = jac.transpose();
        let jtj = &jt * &jac;
        let g = &jt * &r;
        let mut improved = false;
        while lambda < 1e10 {
            let mut a = jtj.clone();
            for k in 0..n {
                a[(k, k)] += lambda * (jtj[(k, k)] + 1e-9);
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 4.0;
                continue;
            };
            let dq = ch.solve(&(-&g));
            let mut q2: Vec<f64> = q.iter().zip(dq.iter()).map(|(a, b)| a + b).collect();
            if limits {
                clamp(p, &mut q2);
            }
            let r2 = residual(p, &q2, t);
            let e2 = r2.norm_squared();
            if e2 < e {
                q = q2;
                r = r2;
                e = e2;
                lambda = (lambda / 3.0).max(1e-12);
                improved = true;
                break;
            }
            lambda *= 4.0;
        }
        if !improved {
            break;
        }
    }
    (e.sqrt() < TOLERANCE).then_some(q)
}

/// The seeds after the reference: the zero configuration, then [`RANDOM_SEEDS`]
/// configurations drawn within the limits from a fixed seed.
pub fn seeds(p: &Placed) -> Vec<Vec<f64>> {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(0x1c_5eed);
    let mut out = vec![p.model.zero_config()];
    for _ in 0..RANDOM_SEEDS {
        out.push(
            p.model
                .joints
                .iter()
                .map(|j| rng.random_range(j.lower..=j.upper))
                .collect(),
        );
    }
    out
}

/// Point-to-point time between two configurations at full speed (the distance that
/// "closest" means).
pub fn distance(p: &Placed, a: &[f64], b: &[f64]) -> f64 {
    p.model.ptp_time(a, b, 1.0)
}

/// Move each revolute joint by whole turns, within its limits, as close to the
/// reference as it gets (the pose is the same).
fn nearest_turn(p: &Placed, q: &mut [f64], reference: &[f64]) {
    let tau = std::f64::consts::TAU;
    for ((x, j), r) in q.iter_mut().zip(&p.model.joints).zip(reference) {
        if j.prismatic {
            continue;
        }
        let k = ((*r - *x) / tau).round();
        for cand in [k, k - 1.0, k + 1.0] {
            let y = *x + cand * tau;
            if y >= j.lower && y <= j.upper && (y - r).abs() < (*x - r).abs() {
                *x = y;
            }
        }
    }
}

/// The accepted solution closest to `reference`: the reference seed is tried first
/// and wins when `accept` takes it; otherwise every seed is tried.
pub fn solve(
    p: &Placed,
    t: &Target,
    reference: &[f64],
    accept: &mut dyn FnMut(&[f64]) -> bool,
) -> Option<Vec<f64>> {
    if let Some(mut q) = solve_from(p, t, reference, true) {
        nearest_turn(p, &mut q, reference);
        if accept(&q) {
            return Some(q);
        }
    }
    let mut best: Option<(f64, Vec<f64>)> = None;
    for s in seeds(p) {
        let Some(mut q) = solve_from(p, t, &s, true) else {
            continue;
        };
        nearest_turn(p, &mut q, reference);
        let d = distance(p, &q, reference);
        if best.as_ref().is_some_and(|(bd, _)| *bd <= d) || !accept(&q) {
            continue;
        }
        best = Some((d, q));
    }
    best.map(|(_, q)| q)
}

/// Why a target has no solution within the limits: `Some((joint, value))` for the joint
/// that a solution without limits overshoots least badly (the solution chosen is the one
/// whose worst violation is smallest), `None` when even without limits no seed gets the
/// tool there (the pose is beyond the arm).
pub fn blocking_limit(p: &Placed, t: &Target, reference: &[f64]) -> Option<(usize, f64)> {
    let mut best: Option<(f64, usize, f64)> = None;
    for s in std::iter::once(reference.to_vec()).chain(seeds(p)) {
        let Some(mut q) = solve_from(p, t, &s, false) else {
            continue;
        };
        nearest_turn(p, &mut q, reference);
        let (k, over) = q
            .iter()
            .zip(&p.model.joints)
            .map(|(x, j)| (x - j.upper).max(j.lower - x).max(0.0))
            .enumerate()
            .fold((0, 0.0), |a, (k, o)| if o > a.1 { (k, o) } else { a });
        if best.as_ref().is_none_or(|b| over < b.0) {
            best = Some((over, k, q[k]));
        }
    }
    best.map(|(_, k, v)| (k, v))
}
