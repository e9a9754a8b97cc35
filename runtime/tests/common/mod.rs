//! Hand-made cells with answers computed by hand.
#![allow(dead_code)]

use cell_runtime::model::spec::{CellSpec, Conflicts, LocalLoc, Motion, RobotSpec, TaskSpec};

/// A robot whose move time between local locations `a != b` is `dist[a][b]`.
pub fn robot(
    name: &str,
    reach: Vec<usize>,
    dist: &[&[u32]],
    work: Vec<u32>,
    p: f64,
    repair: u32,
) -> RobotSpec {
    let l = reach.len() + 1;
    let mut move_ticks = vec![0; l * l];
    for a in 0..l {
        for b in 0..l {
            move_ticks[a * l + b] = dist[a][b];
        }
    }
    RobotSpec {
        name: name.into(),
        reach,
        move_ticks,
        work_ticks: work,
        interrupt: p,
        repair_ticks: repair,
    }
}

pub fn tasks(n: usize) -> Vec<TaskSpec> {
    (0..n).map(|t| TaskSpec { name: format!("t{t}"), after: vec![] }).collect()
}

/// One robot, one task: move `m` each way, work `w`, interruption `p`, repair `rep`.
pub fn one_task(m: u32, w: u32, p: f64, rep: u32) -> CellSpec {
    CellSpec {
        name: "one".into(),
        tick_s: 0.1,
        robots: vec![robot("R", vec![0], &[&[0, m], &[m, 0]], vec![w], p, rep)],
        tasks: tasks(1),
        conflicts: Default::default(),
    }
}

/// Exact expected cycle time of [`one_task`] in ticks: a successful attempt costs
/// 2m + w, each failed one 2m + rep, and the number of failures is geometric.
pub fn one_task_expected(m: u32, w: u32, p: f64, rep: u32) -> f64 {
    (2 * m + w) as f64 + p / (1.0 - p) * (2 * m + rep) as f64
}

/// One robot, two tasks a (near) and b (far); see the test for the hand computation.
pub fn two_tasks() -> CellSpec {
    CellSpec {
        name: "two-tasks".into(),
        tick_s: 0.1,
        robots: vec![robot(
            "R",
            vec![0, 1],
            &[&[0, 1, 2], &[1, 0, 10], &[2, 10, 0]],
            vec![1, 1],
            0.0,
            0,
        )],
        tasks: tasks(2),
        conflicts: Default::default(),
    }
}

/// Two robots, each with one task; every motion of A ending at its task conflicts with
/// every motion of B ending at its task, so they must take turns.
pub fn turns(p: f64) -> CellSpec {
    let ends = |r: usize, at: LocalLoc| (0..2).map(move |from| Motion { robot: r, from, to: at });
    let robots = vec![
        robot("A", vec![0], &[&[0, 3], &[3, 0]], vec![5], p, 4),
        robot("B", vec![1], &[&[0, 2], &[2, 0]], vec![7], p, 4),
    ];
    let conflicts =
        Conflicts::from_pairs(&robots, ends(0, 1).flat_map(|a| ends(1, 1).map(move |b| (a, b))))
            .unwrap();
    CellSpec { name: "turns".into(), tick_s: 0.1, robots, tasks: tasks(2), conflicts }
}

/// A cell shaped like the seed's (Table 2): 4 robots, 12 tasks, task 1 after 2 and 7,
/// declared conflicts like `R00.t11 <-> R02.t0`; move times from positions on a line.
pub fn seed_like(p: f64) -> CellSpec {
    let reach: [&[usize]; 4] = [
        &[0, 1, 2, 3, 4, 9, 10, 11],
        &[2, 3, 4, 5, 6, 7, 8],
        &[0, 1, 2, 8, 9, 10, 11],
        &[3, 4, 5, 6, 7, 8, 9, 10],
    ];
    let pos = |t: usize| (t as i64 * 7) % 12 * 3 + 4;
    let homes = [0i64, 40, 10, 30];
    let robots: Vec<RobotSpec> = (0..4)
        .map(|r| {
            let at = |l: usize| {
                if l == 0 { homes[r] } else { pos(reach[r][l - 1]) }
            };
            let l = reach[r].len() + 1;
            let mut move_ticks = vec![0; l * l];
            for a in 0..l {
                for b in 0..l {
                    if a != b {
                        move_ticks[a * l + b] = ((at(a) - at(b)).unsigned_abs() as u32).max(1) + 2;
                    }
                }
            }
            let work_ticks = reach[r].iter().map(|&t| 5 + (t as u32 * 3) % 7).collect();
            RobotSpec {
                name: format!("R0{r}"),
                reach: reach[r].to_vec(),
                move_ticks,
                work_ticks,
                interrupt: p,
                repair_ticks: 30,
            }
        })
        .collect();
    let mut tasks = tasks(12);
    tasks[1].after = vec![2, 7];
    tasks[5].after = vec![4];
    let local =
        |r: usize, t: usize| (reach[r].iter().position(|&x| x == t).unwrap() + 1) as LocalLoc;
    let mut conflicts = Vec::new();
    for (ra, ta, rb, tb) in [(0, 11, 2, 0), (0, 2, 1, 3), (1, 8, 3, 7), (2, 9, 3, 10), (0, 4, 3, 5)]
    {
        let la = reach[ra].len() + 1;
        let lb = reach[rb].len() + 1;
        for fa in 0..la {
            for fb in 0..lb {
                conflicts.push((
                    Motion { robot: ra, from: fa as LocalLoc, to: local(ra, ta) },
                    Motion { robot: rb, from: fb as LocalLoc, to: local(rb, tb) },
                ));
            }
        }
    }
    let conflicts = Conflicts::from_pairs(&robots, conflicts).unwrap();
    CellSpec { name: "seed-like".into(), tick_s: 0.05, robots, tasks, conflicts }
}

/// Two robots, eight tasks, with interruptions: the exploration benchmark.
pub fn two_by_eight(p: f64) -> CellSpec {
    let reach: [&[usize]; 2] = [&[0, 1, 2, 3, 4, 5, 6, 7], &[0, 1, 2, 3, 4, 5, 6, 7]];
    let pos = [3i64, 9, 14, 20, 25, 31, 36, 42];
    let homes = [0i64, 45];
    let robots: Vec<RobotSpec> = (0..2)
        .map(|r| {
            let at = |l: usize| {
                if l == 0 { homes[r] } else { pos[reach[r][l - 1]] }
            };
            let l = reach[r].len() + 1;
            let mut move_ticks = vec![0; l * l];
            for a in 0..l {
                for b in 0..l {
                    if a != b {
                        move_ticks[a * l + b] = ((at(a) - at(b)).unsigned_abs() as u32) / 2 + 1;
                    }
                }
            }
            RobotSpec {
                name: format!("R{r}"),
                reach: reach[r].to_vec(),
                move_ticks,
                work_ticks: reach[r].iter().map(|&t| 4 + t as u32 % 3).collect(),
                interrupt: p,
                repair_ticks: 12,
            }
        })
        .collect();
    let mut tasks = tasks(8);
    tasks[3].after = vec![0];
    tasks[6].after = vec![4];
    let mut conflicts = Vec::new();
    for (ta, tb) in [(2usize, 3usize), (4, 5), (3, 4)] {
        let la = reach[0].iter().position(|&x| x == ta).unwrap() + 1;
        let lb = reach[1].iter().position(|&x| x == tb).unwrap() + 1;
        for f in 0..9 {
            for g in 0..9 {
                conflicts.push((
                    Motion { robot: 0, from: f, to: la as LocalLoc },
                    Motion { robot: 1, from: g, to: lb as LocalLoc },
                ));
            }
        }
    }
    let conflicts = Conflicts::from_pairs(&robots, conflicts).unwrap();
    CellSpec { name: "two-by-eight".into(), tick_s: 0.1, robots, tasks, conflicts }
}
