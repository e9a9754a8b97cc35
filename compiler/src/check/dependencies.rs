//! The checker's phase over the dependencies: self-dependencies (E0304), cycles (E0303,
//! naming every task on the cycle), and the deterministic order of the tasks.

use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap, HashSet};

use petgraph::graph::{DiGraph, NodeIndex};

use super::checker::Checker;
use crate::diagnostics::{Code, Diagnostic};
use crate::model::TaskId;
use crate::source::Span;
use crate::syntax::ast;

impl Checker<'_, '_> {
    /// Self-dependencies (E0304), cycles (E0303, naming every task on the cycle), and a
    /// deterministic topological order (smallest index first among the ready tasks).
    pub(super) fn dependencies(
        &mut self,
        tasks: &[&ast::TaskDecl],
        edges: &[Vec<(TaskId, Span)>],
    ) -> Vec<TaskId> {
        let n = tasks.len();
        let mut g: DiGraph<TaskId, Span> = DiGraph::with_capacity(n, 0);
        let nodes: Vec<NodeIndex> = (0..n).map(|i| g.add_node(i)).collect();
        let mut self_loop = false;
        for (t, deps) in edges.iter().enumerate() {
            for &(d, span) in deps {
                if d == t {
                    self_loop = true;
                    self.diags.push(
                        Diagnostic::new(
                            Code::E0304,
                            format!("task `{}` depends on itself", tasks[t].name.name),
                        )
                        .primary(span, "listed in its own `after` set")
                        .help("remove it from the set"),
                    );
                } else {
                    g.add_edge(nodes[d], nodes[t], span);
                }
            }
        }
        let mut cyclic = false;
        let mut sccs = petgraph::algo::tarjan_scc(&g);
        sccs.iter_mut().for_each(|s| s.sort());
        sccs.sort();
        for scc in sccs.iter().filter(|s| s.len() > 1) {
            cyclic = true;
            let cycle = find_cycle(&g, scc);
            let names: Vec<&str> = cycle
                .iter()
                .map(|&i| tasks[g[i]].name.name.as_str())
                .collect();
            let mut text = names.join(" -> ");
            text.push_str(&format!(" -> {}", names[0]));
            // Edge spans: the dependency entry in the `after` set of each later task.
            let mut d = Diagnostic::new(Code::E0303, format!("dependency cycle: {text}"))
                .help("none of these tasks can ever start; remove one of the dependencies");
            // The primary label goes to the dependency written first in the file.
            let first = (0..cycle.len())
                .filter_map(|k| {
                    g.find_edge(cycle[k], cycle[(k + 1) % cycle.len()])
                        .map(|e| (g[e].start, k))
                })
                .min()
                .map_or(0, |(_, k)| k);
            for (k, &node) in cycle.iter().enumerate() {
                let next = cycle[(k + 1) % cycle.len()];
                let e = g.find_edge(node, next).map(|e| g[e]);
                let msg = format!(
                    "`{}` waits for `{}`",
                    tasks[g[next]].name.name, tasks[g[node]].name.name
                );
                if let Some(span) = e {
                    d = if k == first {
                        d.primary(span, msg)
                    } else {
                        d.secondary(span, msg)
                    };
                }
            }
            self.diags.push(d);
        }
        if self_loop || cyclic {
            return (0..n).collect();
        }
        // Kahn's algorithm with a min-heap: the order is the same on every run.
        let mut indeg = vec![0usize; n];
        for (t, deps) in edges.iter().enumerate() {
            indeg[t] = deps.len();
        }
        let mut dependents: Vec<Vec<TaskId>> = vec![Vec::new(); n];
        for (t, deps) in edges.iter().enumerate() {
            for &(d, _) in deps {
                dependents[d].push(t);
            }
        }
        let mut ready: BinaryHeap<Reverse<TaskId>> =
            (0..n).filter(|&t| indeg[t] == 0).map(Reverse).collect();
        let mut order = Vec::with_capacity(n);
        while let Some(Reverse(t)) = ready.pop() {
            order.push(t);
            for &u in &dependents[t] {
                indeg[u] -= 1;
                if indeg[u] == 0 {
                    ready.push(Reverse(u));
                }
            }
        }
        order
    }
}

/// One cycle through the first node of a strongly connected component, in edge order.
fn find_cycle(g: &DiGraph<TaskId, Span>, scc: &[NodeIndex]) -> Vec<NodeIndex> {
    let members: HashSet<NodeIndex> = scc.iter().copied().collect();
    let start = scc[0];
    // Breadth-first search back to `start` gives the shortest cycle through it.
    let mut prev: HashMap<NodeIndex, NodeIndex> = HashMap::new();
    let mut queue = std::collections::VecDeque::from([start]);
    while let Some(u) = queue.pop_front() {
        let mut succ: Vec<NodeIndex> = g.neighbors(u).filter(|v| members.contains(v)).collect();
        succ.sort();
        for v in succ {
            if v == start {
                let mut cycle = vec![u];
                let mut x = u;
                while x != start {
                    x = prev[&x];
                    cycle.push(x);
                }
                cycle.reverse();
                return cycle;
            }
            if let std::collections::hash_map::Entry::Vacant(e) = prev.entry(v) {
                e.insert(u);
                queue.push_back(v);
            }
        }
    }
    scc.to_vec()
}
