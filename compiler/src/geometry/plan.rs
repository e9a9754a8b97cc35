//! Tool-path planning around the obstacle boxes.
//!
//! Every obstacle is inflated by the robot's `arm_radius + clearance`; the tool path
//! of a motion is the straight segment when that segment does not enter the open
//! interior of any inflated box, and otherwise the shortest path found by A* over a
//! roadmap (see [`Roadmap`]). Touching a box's surface is allowed: paths that run along
//! a face or over an edge of an inflated box keep exactly the required distance.
//!
//! The segment/box tests are written by hand in `f64` (a slab test): they need an exact,
//! tolerance-controlled notion of "on the surface is clear", which parry's `f32`
//! ray casts cannot give for paths that run along a face.

use petgraph::algo::astar;
use petgraph::graph::{NodeIndex, UnGraph};

use crate::model::{Obstacle, Vec3, dist};

/// Points closer than this to the open interior of a box count as on its surface.
const SURFACE_EPS: f64 = 1e-9;
/// Roadmap nodes are pushed this far out of their box so that they lie outside it.
const PUSH: f64 = 1e-7;
/// Target spacing of the roadmap's points along a box edge, in metres.
const EDGE_STEP: f64 = 0.025;
/// At most this many intervals per box edge (long edges get coarser spacing).
const MAX_EDGE_INTERVALS: usize = 400;

/// An axis-aligned box, already inflated, with the obstacle it came from.
#[derive(Clone, Debug, PartialEq)]
pub struct InflatedBox {
    pub obstacle: usize,
    pub min: Vec3,
    pub max: Vec3,
}

impl InflatedBox {
    /// Whether `p` lies in the open interior (farther than the surface tolerance).
    pub fn contains(&self, p: Vec3) -> bool {
        (0..3).all(|k| p[k] > self.min[k] + SURFACE_EPS && p[k] < self.max[k] - SURFACE_EPS)
    }

    /// Whether the segment `a`–`b` enters the open interior (slab test on the box
    /// shrunk by the surface tolerance).
    pub fn blocks(&self, a: Vec3, b: Vec3) -> bool {
        let mut t0 = 0.0_f64;
        let mut t1 = 1.0_f64;
        for k in 0..3 {
            let lo = self.min[k] + SURFACE_EPS;
            let hi = self.max[k] - SURFACE_EPS;
            let d = b[k] - a[k];
            if d.abs() < 1e-15 {
                if a[k] <= lo || a[k] >= hi {
                    return false;
                }
            } else {
                let (mut u, mut v) = ((lo - a[k]) / d, (hi - a[k]) / d);
                if u > v {
                    std::mem::swap(&mut u, &mut v);
                }
                t0 = t0.max(u);
                t1 = t1.min(v);
                if t0 >= t1 {
                    return false;
                }
            }
        }
        t0 < t1
    }
}

/// The obstacles inflated by `by` metres on every side.
pub fn inflate(obstacles: &[Obstacle], by: f64) -> Vec<InflatedBox> {
    obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let h = [
                o.size[0] / 2.0 + by,
                o.size[1] / 2.0 + by,
                o.size[2] / 2.0 + by,
            ];
            InflatedBox {
                obstacle: i,
                min: [o.center[0] - h[0], o.center[1] - h[1], o.center[2] - h[2]],
                max: [o.center[0] + h[0], o.center[1] + h[1], o.center[2] + h[2]],
            }
        })
        .collect()
}

/// Whether the straight segment `a`–`b` is clear of every box.
pub fn segment_clear(boxes: &[InflatedBox], a: Vec3, b: Vec3) -> bool {
    boxes.iter().all(|bx| !bx.blocks(a, b))
}

/// The roadmap for one set of inflated boxes: a visibility graph.
///
/// Why this roadmap: in 3D the shortest path around boxes is a polyline whose bends
/// lie on box *edges* (rarely at corners), so a graph over the corners alone can be
/// far from shortest, and a grid is off by up to ~8 % (its directions are quantised)
/// however fine it is. The nodes here are the corners of every inflated box AND points
/// spaced at most [`EDGE_STEP`] apart along each of its twelve edges (coarser only on
/// edges longer than `MAX_EDGE_INTERVALS * EDGE_STEP`), pushed a hair outside the box;
/// nodes inside another box are dropped. Two nodes are joined when the segment
/// between them is clear, so paths may slide across faces and bend over edges. With
/// the robot's locations added, A* (Euclidean heuristic, admissible) finds the
/// shortest path in this graph. A bend moved by δ along its edge changes the length
/// only to second order (the true shortest path is stationary there), so the error is
/// about δ²/ℓ for legs of length ℓ: well under 1 % for δ ≤ 12.5 mm and legs of
/// decimetres, far inside the 5 % the project requires (see the tests).
pub struct Roadmap {
    pub graph: UnGraph<Vec3, f64>,
    /// How many of the graph's first nodes are the roadmap's own (the rest are
    /// locations added by [`Roadmap::with_locations`]).
    pub base_nodes: usize,
}

impl Roadmap {
    pub fn new(boxes: &[InflatedBox]) -> Roadmap {
        let mut points: Vec<Vec3> = Vec::new();
        for bx in boxes {
            let lo = [bx.min[0] - PUSH, bx.min[1] - PUSH, bx.min[2] - PUSH];
            let hi = [bx.max[0] + PUSH, bx.max[1] + PUSH, bx.max[2] + PUSH];
            // The twelve edges: along axis k, at the four combinations of the others.
            for k in 0..3 {
                let (i, j) = ((k + 1) % 3, (k + 2) % 3);
                let len = hi[k] - lo[k];
                let n = ((len / EDGE_STEP).ceil() as usize).clamp(1, MAX_EDGE_INTERVALS);
                for (ci, cj) in [
                    (lo[i], lo[j]),
                    (lo[i], hi[j]),
                    (hi[i], lo[j]),
                    (hi[i], hi[j]),
                ] {
                    // Corners are included once: only the edges along x (k = 0) carry
                    // both end points.
                    let (start, end) = if k == 0 { (0, n) } else { (1, n - 1) };
                    for s in start..=end {
                        if s > n {
                            break;
                        }
                        let mut p = [0.0; 3];
                        p[k] = lo[k] + len * s as f64 / n as f64;
                        p[i] = ci;
                        p[j] = cj;
                        points.push(p);
                    }
                }
            }
        }
        points.retain(|&p| boxes.iter().all(|bx| !bx.contains(p)));
        let mut graph = UnGraph::with_capacity(points.len(), 0);
        for &p in &points {
            graph.add_node(p);
        }
        for a in 0..points.len() {
            for b in a + 1..points.len() {
                if segment_clear(boxes, points[a], points[b]) {
                    graph.add_edge(
                        NodeIndex::new(a),
                        NodeIndex::new(b),
                        dist(points[a], points[b]),
                    );
                }
            }
        }
        let base_nodes = points.len();
        Roadmap { graph, base_nodes }
    }

    /// A copy of the roadmap with `locs` added as nodes (index `base_nodes + i`), each
    /// joined to every roadmap node and every other location it sees.
    pub fn with_locations(&self, boxes: &[InflatedBox], locs: &[Vec3]) -> Roadmap {
        let mut graph = self.graph.clone();
        let first = graph.node_count();
        for &p in locs {
            let n = graph.add_node(p);
            for m in 0..n.index() {
                let q = graph[NodeIndex::new(m)];
                if segment_clear(boxes, p, q) {
                    graph.add_edge(n, NodeIndex::new(m), dist(p, q));
                }
            }
        }
        Roadmap {
            graph,
            base_nodes: first,
        }
    }

    /// The shortest path between two added locations, as a polyline from `a` to `b`,
    /// and its length; `None` when no path exists.
    pub fn shortest(&self, a: usize, b: usize) -> Option<(f64, Vec<Vec3>)> {
        let start = NodeIndex::new(self.base_nodes + a);
        let goal = NodeIndex::new(self.base_nodes + b);
        let target = self.graph[goal];
        let (len, nodes) = astar(
            &self.graph,
            start,
            |n| n == goal,
            |e| *e.weight(),
            |n| dist(self.graph[n], target),
        )?;
        Some((len, nodes.into_iter().map(|n| self.graph[n]).collect()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_box() -> InflatedBox {
        InflatedBox {
            obstacle: 0,
            min: [-1.0, -1.0, -1.0],
            max: [1.0, 1.0, 1.0],
        }
    }

    #[test]
    fn slab_test() {
        let b = unit_box();
        assert!(b.blocks([-2.0, 0.0, 0.0], [2.0, 0.0, 0.0]));
        assert!(
            !b.blocks([-2.0, 1.0, 0.0], [2.0, 1.0, 0.0]),
            "along a face is clear"
        );
        assert!(!b.blocks([-2.0, 2.0, 0.0], [2.0, 2.0, 0.0]));
        assert!(!b.blocks([-3.0, 0.0, 0.0], [-2.0, 0.0, 0.0]));
        assert!(b.blocks([0.0, 0.0, 0.0], [0.0, 0.0, 0.0]));
        assert!(!b.blocks([1.0, 1.0, 0.0], [-1.0, 1.0, 0.5]));
    }

    #[test]
    fn detour_over_a_wall() {
        // A thin wall between two points: the shortest path bends over its top edge.
        let b = InflatedBox {
            obstacle: 0,
            min: [-0.1, -1.0, 0.0],
            max: [0.1, 1.0, 1.0],
        };
        let boxes = vec![b];
        let rm = Roadmap::new(&boxes).with_locations(&boxes, &[[-1.0, 0.0, 0.5], [1.0, 0.0, 0.5]]);
        let (len, path) = rm.shortest(0, 1).expect("a path");
        let analytic = 2.0 * (0.9f64.powi(2) + 0.5f64.powi(2)).sqrt() + 0.2;
        assert!(
            len >= analytic - 1e-6 && len <= analytic * 1.01,
            "{len} vs {analytic}"
        );
        assert_eq!(path.first(), Some(&[-1.0, 0.0, 0.5]));
    }
}
