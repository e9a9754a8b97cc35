//! The joint-space planner for URDF robots whose straight joint move is blocked:
//! RRT-Connect (two trees, one from each end, grown towards random configurations
//! within the joint limits and towards each other), then shortcutting (a corner is
//! dropped whenever the straight move between its neighbours is free). Seeded from the
//! motion, so the same cell gives the same path on every machine; bounded in work.

use rand::{Rng, SeedableRng};

use crate::kinematics::Placed;
use crate::kinematics::world::World;

/// Iterations of the two trees before giving up.
pub const MAX_ITERATIONS: usize = 1500;
/// The longest step a tree grows by, radians in the largest joint.
const STEP_RAD: f64 = 0.25;
/// Shortcut attempts on the path found.
const SHORTCUTS: usize = 60;

struct Tree {
    nodes: Vec<(Vec<f64>, usize)>,
}

impl Tree {
    fn nearest(&self, q: &[f64]) -> usize {
        let d = |a: &[f64]| a.iter().zip(q).map(|(x, y)| (x - y).powi(2)).sum::<f64>();
        (0..self.nodes.len())
            .min_by(|&i, &j| d(&self.nodes[i].0).total_cmp(&d(&self.nodes[j].0)))
            .unwrap_or(0)
    }

    fn path_to_root(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = vec![self.nodes[i].0.clone()];
        while i != 0 {
            i = self.nodes[i].1;
            out.push(self.nodes[i].0.clone());
        }
        out
    }
}

fn steer(from: &[f64], to: &[f64]) -> (Vec<f64>, bool) {
    let m = from
        .iter()
        .zip(to)
        .map(|(a, b)| (b - a).abs())
        .fold(0.0, f64::max);
    if m <= STEP_RAD {
        return (to.to_vec(), true);
    }
    let s = STEP_RAD / m;
    (
        from.iter().zip(to).map(|(a, b)| a + s * (b - a)).collect(),
        false,
    )
}

/// A free joint path from `a` to `b` (both free), corners only; `None` when none is
/// found within the budget.
pub fn plan(
    p: &Placed,
    world: &World,
    a: &[f64],
    b: &[f64],
    gap: f32,
    seed: u64,
) -> Option<Vec<Vec<f64>>> {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0x7272_7463);
    let free = |x: &[f64], y: &[f64]| world.segment_free(p, x, y, gap);
    let mut ta = Tree {
        nodes: vec![(a.to_vec(), 0)],
    };
    let mut tb = Tree {
        nodes: vec![(b.to_vec(), 0)],
    };
    let mut a_first = true;
    for _ in 0..MAX_ITERATIONS {
        let target: Vec<f64> = p
            .model
            .joints
            .iter()
            .map(|j| rng.random_range(j.lower..=j.upper))
            .collect();
        let near = ta.nearest(&target);
        let (q, _) = steer(&ta.nodes[near].0, &target);
        if !free(&ta.nodes[near].0, &q) {
            std::mem::swap(&mut ta, &mut tb);
            a_first = !a_first;
            continue;
        }
        ta.nodes.push((q.clone(), near));
        let new_a = ta.nodes.len() - 1;
        // Connect: grow the other tree towards the new node until it is reached or blocked.
        let mut at = tb.nearest(&q);
        loop {
            let (next, reached) = steer(&tb.nodes[at].0, &q);
            if !free(&tb.nodes[at].0, &next) {
                break;
            }
            tb.nodes.push((next, at));
            at = tb.nodes.len() - 1;
            if reached {
                let mut from_a = ta.path_to_root(new_a);
                from_a.reverse();
                let to_b = tb.path_to_root(at);
                let mut path: Vec<Vec<f64>> = from_a;
                path.extend(to_b.into_iter().skip(1));
                if !a_first {
                    path.reverse();
                }
                return Some(shortcut(path, &free, &mut rng));
            }
        }
        std::mem::swap(&mut ta, &mut tb);
        a_first = !a_first;
    }
    None
}

fn shortcut(
    mut path: Vec<Vec<f64>>,
    free: &dyn Fn(&[f64], &[f64]) -> bool,
    rng: &mut rand_pcg::Pcg64,
) -> Vec<Vec<f64>> {
    for _ in 0..SHORTCUTS {
        if path.len() < 3 {
            break;
        }
        let i = rng.random_range(0..path.len() - 2);
        let j = rng.random_range(i + 2..path.len());
        if free(&path[i], &path[j]) {
            path.drain(i + 1..j);
        }
    }
    path
}
