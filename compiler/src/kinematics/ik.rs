//! Inverse kinematics: Levenberg–Marquardt (damped least squares) on the tool pose
//! error, with the geometric Jacobian (each joint's axis crossed with the lever to the
//! tool point and with the tool's axes: one forward kinematics per step), joint limits enforced by clamping every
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

/// The residual at `q` and its Jacobian (rows as in [`residual`], a column per joint).
fn residual_and_jacobian(p: &Placed, q: &[f64], t: &Target) -> (DVector<f64>, DMatrix<f64>) {
    let frames = p.model.frames(q);
    let tcp = p.base * frames[frames.len() - 1] * p.model.flange_offset * p.tool;
    let at = tcp.translation.vector;
    let z = tcp.rotation * Vector3::z();
    let x = tcp.rotation * Vector3::x();
    let m = if t.x.is_some() { 9 } else { 6 };
    let mut r: Vec<f64> = vec![at.x - t.pos.x, at.y - t.pos.y, at.z - t.pos.z];
    r.extend([z.x - t.z.x, z.y - t.z.y, z.z - t.z.z]);
    if let Some(tx) = t.x {
        r.extend([x.x - tx.x, x.y - tx.y, x.z - tx.z]);
    }
    let mut jac = DMatrix::<f64>::zeros(m, p.model.dof());
    for (k, j) in p.model.joints.iter().enumerate() {
        // Frame k + 1 is joint k's frame after its motion: on its axis, turned about it.
        let f = p.base * frames[k + 1];
        let axis = f.rotation * j.axis;
        let mut col = [0.0; 9];
        if j.prismatic {
            col[..3].copy_from_slice(axis.as_slice());
        } else {
            let lever = at - f.translation.vector;
            col[..3].copy_from_slice(axis.cross(&lever).as_slice());
            col[3..6].copy_from_slice(axis.cross(&z).as_slice());
            col[6..9].copy_from_slice(axis.cross(&x).as_slice());
        }
        for (row, v) in col.iter().take(m).enumerate() {
            jac[(row, k)] = *v;
        }
    }
    (DVector::from_vec(r), jac)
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
    for _ in 0..100 {
        if e.sqrt() < TOLERANCE * 1e-2 {
            break;
        }
        let (_, jac) = residual_and_jacobian(p, &q, t);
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

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::sync::Arc;

    use rand::{Rng, SeedableRng};

    use super::*;
    use crate::kinematics::load::load_urdf;

    fn robot(rel: &str) -> Placed {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../examples/robots")
            .join(rel);
        let model = load_urdf(&path, Some("tool0")).expect("the fixture loads");
        Placed::new(Arc::new(model), [0.0; 3], 0.0, [0.0; 3])
    }

    const ROBOTS: [&str; 2] = [
        "abb_irb6640_185_280/irb6640_185_280.urdf",
        "abb_irb4600_60_205/irb4600_60_205.urdf",
    ];

    #[test]
    fn forward_kinematics_at_hand_computed_poses() {
        // IRB 6640 at zero: the flange at the sum of the joint offsets, x = 0.32 + 1.392
        // + 0.2, z = 0.78 + 1.075 + 0.2; tool0 turned so that its z axis points along x.
        let p = robot(ROBOTS[0]);
        assert_eq!(p.model.flange, "tool0");
        assert_eq!(p.model.dof(), 6);
        let zero = vec![0.0; 6];
        let f = p.tcp(&zero);
        let t = f.translation.vector;
        assert!((t - Vector3::new(1.912, 0.0, 2.055)).norm() < 1e-9, "{t}");
        assert!((f.rotation * Vector3::z() - Vector3::x()).norm() < 1e-9);
        // Joint 1 at 90°: the same point turned onto +y.
        let mut q = zero.clone();
        q[0] = std::f64::consts::FRAC_PI_2;
        let t = p.tcp(&q).translation.vector;
        assert!((t - Vector3::new(0.0, 1.912, 2.055)).norm() < 1e-9, "{t}");
        // Joint 3 at -90° turns the forearm about y so that its x axis points up: the
        // 0.2 m step up from the elbow to axis 4 now points along -x, and the 1.392 +
        // 0.2 m of forearm and wrist straight up.
        let mut q = zero.clone();
        q[2] = -std::f64::consts::FRAC_PI_2;
        let t = p.tcp(&q).translation.vector;
        let want = Vector3::new(0.32 - 0.2, 0.0, 0.78 + 1.075 + 1.392 + 0.2);
        assert!((t - want).norm() < 1e-9, "{t} vs {want}");
        // A placed robot: base moved and turned by 90° about z.
        let moved = Placed::new(
            p.model.clone(),
            [1.0, 2.0, 0.5],
            std::f64::consts::FRAC_PI_2,
            [0.0, 0.0, 0.45],
        );
        let t = moved.tcp(&zero).translation.vector;
        assert!(
            (t - Vector3::new(1.0, 2.0 + 1.912 + 0.45, 0.5 + 2.055)).norm() < 1e-9,
            "{t}"
        );
    }

    #[test]
    fn ik_round_trip_within_limits() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        for rel in ROBOTS {
            let p = robot(rel);
            let zero = p.model.zero_config();
            let mut solved = 0;
            for _ in 0..12 {
                let q: Vec<f64> = p
                    .model
                    .joints
                    .iter()
                    .map(|j| rng.random_range(j.lower * 0.8..=j.upper * 0.8))
                    .collect();
                let f = p.tcp(&q);
                let t = f.translation.vector;
                let z = f.rotation * Vector3::z();
                let target = target([t.x, t.y, t.z], [z.x, z.y, z.z]);
                let s = solve(&p, &target, &zero, &mut |_| true)
                    .unwrap_or_else(|| panic!("{rel}: no solution for {q:?}"));
                for (x, j) in s.iter().zip(&p.model.joints) {
                    assert!(
                        *x >= j.lower && *x <= j.upper,
                        "{rel}: {x} outside {}",
                        j.name
                    );
                }
                let g = p.tcp(&s);
                let dp = (g.translation.vector - t).norm();
                let dz = (g.rotation * Vector3::z()).angle(&z);
                assert!(dp < 1e-6 && dz < 1e-6, "{rel}: {dp} m, {dz} rad off");
                solved += 1;
            }
            assert_eq!(solved, 12);
        }
    }

    #[test]
    fn the_solution_closest_to_the_reference_wins() {
        // From a reference near one solution, the solver stays on that branch.
        let p = robot(ROBOTS[0]);
        let q = vec![0.3, 0.2, -0.4, 0.5, 0.6, -0.2];
        let f = p.tcp(&q);
        let (t, z) = (f.translation.vector, f.rotation * Vector3::z());
        let target = target([t.x, t.y, t.z], [z.x, z.y, z.z]);
        let near: Vec<f64> = q.iter().map(|x| x + 0.05).collect();
        let s = solve(&p, &target, &near, &mut |_| true).unwrap();
        assert!(distance(&p, &s, &q) < 0.05, "{s:?} vs {q:?}");
        // A configuration the acceptor refuses is not returned.
        let refused = solve(&p, &target, &near, &mut |c: &[f64]| {
            distance(&p, c, &q) > 0.5
        });
        if let Some(r) = refused {
            assert!(distance(&p, &r, &q) > 0.5);
        }
    }

    #[test]
    fn unreachable_targets_say_why() {
        let p = robot(ROBOTS[1]);
        let zero = p.model.zero_config();
        let far = target([5.0, 0.0, 0.5], [0.0, 0.0, -1.0]);
        assert!(solve(&p, &far, &zero, &mut |_| true).is_none());
        assert_eq!(blocking_limit(&p, &far, &zero), None);
    }
}
