//! `cellc gen`: realistic generated cells for benchmarks and experiments.
//!
//! The layout follows a body-in-white welding line: the workpiece lies along the x axis
//! on a positioner; robots stand in two rows, one on each side, 1.8 m apart; welding
//! points are spread over the workpiece's top. Each task is reachable by the (at most
//! three) nearest robots within their reach radius, so neighbours' reach sets overlap.
//! Some tasks depend on an earlier task nearby (only on earlier ones: no cycles).
//! Everything random comes from one seeded PCG stream: the same options give the same
//! text on every machine.
//!
//! [`generate_urdf`] makes the same kind of line with real robot models: ABB IRB 6640
//! spot welders from the URDF files shipped in `examples/robots`, laid out as the
//! underbody cell lays out its four (bases 3.8 m apart across the line, 2 m apart
//! along it, each turned to face the line), with the welding points on a strip the
//! arms reach with the gun straight down, and each point in the reach of the (at most
//! three) robots along the line whose base is within 1.15 m of it.

use std::fmt::Write;

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::model::dist;

#[derive(Clone, Debug)]
pub struct GenOptions {
    pub robots: usize,
    pub tasks: usize,
    pub seed: u64,
    pub interrupt: f64,
}

const SPACING: f64 = 1.8;
const ROW_Y: f64 = 1.6;
const HALF_WIDTH: f64 = 0.55;
const REACH: f64 = 2.65;

fn validate(o: &GenOptions) -> Result<(), String> {
    if !(1..=64).contains(&o.robots) {
        return Err(format!(
            "--robots must be between 1 and 64, not {}",
            o.robots
        ));
    }
    if !(1..=2000).contains(&o.tasks) {
        return Err(format!(
            "--tasks must be between 1 and 2000, not {}",
            o.tasks
        ));
    }
    if !(0.0..=1.0).contains(&o.interrupt) {
        return Err(format!(
            "--interrupt must be a probability in [0, 1], not {}",
            o.interrupt
        ));
    }
    Ok(())
}

/// Task positions spread over a box (at least 0.3 m apart where possible), rounded
/// to centimetres.
fn spread(rng: &mut Pcg64, n: usize, x: (f64, f64), y: (f64, f64), z: (f64, f64)) -> Vec<[f64; 3]> {
    let mut pos: Vec<[f64; 3]> = Vec::with_capacity(n);
    for _ in 0..n {
        let mut best = [0.0; 3];
        let mut best_gap = -1.0;
        for _ in 0..12 {
            let p = [
                round2(rng.random_range(x.0..=x.1)),
                round2(rng.random_range(y.0..=y.1)),
                round2(rng.random_range(z.0..=z.1)),
            ];
            let gap = pos
                .iter()
                .map(|q| dist(p, *q))
                .fold(f64::INFINITY, f64::min);
            if gap > best_gap {
                best = p;
                best_gap = gap;
            }
            if gap >= 0.3 {
                break;
            }
        }
        pos.push(best);
    }
    pos
}

/// About one task in six waits for an earlier task within 1.5 m.
fn dependencies(rng: &mut Pcg64, pos: &[[f64; 3]]) -> Vec<Vec<usize>> {
    let mut after: Vec<Vec<usize>> = vec![Vec::new(); pos.len()];
    for t in 1..pos.len() {
        if rng.random_bool(1.0 / 6.0) {
            let near: Vec<usize> = (0..t).filter(|&u| dist(pos[t], pos[u]) <= 1.5).collect();
            if !near.is_empty() {
                after[t].push(near[rng.random_range(0..near.len())]);
            }
        }
    }
    after
}

/// The tasks' lines of a generated cell (durations drawn from `rng`).
fn task_lines(s: &mut String, rng: &mut Pcg64, pos: &[[f64; 3]], after: &[Vec<usize>]) {
    for (t, p) in pos.iter().enumerate() {
        let d = rng.random_range(8..=20) as f64 / 10.0;
        let _ = write!(
            s,
            "  task t{t} at ({}, {}, {}) m {{ duration = {} s;",
            f(p[0]),
            f(p[1]),
            f(p[2]),
            f(d)
        );
        if !after[t].is_empty() {
            let deps: Vec<String> = after[t].iter().map(|u| format!("t{u}")).collect();
            let _ = write!(s, " after = {{{}}};", deps.join(", "));
        }
        let _ = writeln!(s, " }}");
    }
}

const URDF_SPACING: f64 = 2.0;
const URDF_ROW_Y: f64 = 1.9;
const URDF_REACH_X: f64 = 1.15;
/// The model, inside the models folder.
pub const URDF_MODEL: &str = "abb_irb6640_185_280/irb6640_185_280.urdf";

/// A welding line of URDF robots (see the module documentation). `models` is the
/// folder of the shipped robot models as the generated file names it: relative to the
/// folder the file is written to (`robots` for a file in `examples/`), or absolute.
/// Robot bases in two rows along the line: robot `i` in column `i / 2`, `spacing`
/// apart, on the side `-row_y` for even `i` and `+row_y` for odd.
fn line_bases(n: usize, spacing: f64, row_y: f64) -> Vec<[f64; 3]> {
    (0..n)
        .map(|i| {
            let side = if i % 2 == 0 { -1.0 } else { 1.0 };
            [(i / 2) as f64 * spacing, side * row_y, 0.0]
        })
        .collect()
}

/// Reach sets: each task goes to its nearest robot by `distance`, and to the next two
/// when within `radius` (ties by robot index).
fn nearest_reach(
    pos: &[[f64; 3]],
    bases: &[[f64; 3]],
    radius: f64,
    distance: impl Fn([f64; 3], [f64; 3]) -> f64,
) -> Vec<Vec<usize>> {
    let mut reach: Vec<Vec<usize>> = vec![Vec::new(); bases.len()];
    for (t, p) in pos.iter().enumerate() {
        let mut by_dist: Vec<(f64, usize)> = bases
            .iter()
            .enumerate()
            .map(|(r, b)| (distance(*p, *b), r))
            .collect();
        by_dist.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for (k, (d, r)) in by_dist.iter().enumerate() {
            if k == 0 || (k < 3 && *d <= radius) {
                reach[*r].push(t);
            }
        }
    }
    reach
}

pub fn generate_urdf(o: &GenOptions, models: &str) -> Result<String, String> {
    validate(o)?;
    if models.contains('"') || models.contains('\\') || models.contains('\n') {
        return Err(format!(
            "--models `{models}` cannot be written in a cell file (no quotes, backslashes or line breaks)"
        ));
    }
    let mut rng = Pcg64::seed_from_u64(o.seed);
    let cols = o.robots.div_ceil(2);
    let length = (cols - 1) as f64 * URDF_SPACING;
    let bases = line_bases(o.robots, URDF_SPACING, URDF_ROW_Y);
    // The strip ends short of the line's ends, so that every point has a robot along.
    let pos = spread(
        &mut rng,
        o.tasks,
        (-0.9, length + 0.9),
        (-0.45, 0.45),
        (0.9, 0.95),
    );
    let reach = nearest_reach(&pos, &bases, URDF_REACH_X, |p, b| (p[0] - b[0]).abs());
    let after = dependencies(&mut rng, &pos);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// Generated by `cellc gen --urdf --models {models} --robots {} --tasks {} --seed {} --interrupt {}`.",
        o.robots, o.tasks, o.seed, o.interrupt
    );
    let _ = writeln!(
        s,
        "// A welding line of ABB IRB 6640 spot welders (URDF) along a workpiece on a positioner."
    );
    let _ = writeln!(s, "cell gen_urdf_{}x{}_s{} {{", o.robots, o.tasks, o.seed);
    let _ = writeln!(s, "  tick = 100 ms;\n  clearance = 50 mm;\n");
    let _ = writeln!(s, "  kind irb6640_gun {{");
    let _ = writeln!(s, "    urdf = \"{models}/{URDF_MODEL}\";");
    let _ = writeln!(
        s,
        "    flange = tool0;\n    tool = (0, 0, 0.45) m;\n    joint_speed = 80 %;\n    duration = 1.5 s;"
    );
    let _ = writeln!(s, "  }}\n");
    for (r, b) in bases.iter().enumerate() {
        let side = if b[1] < 0.0 { 1.0 } else { -1.0 };
        let names: Vec<String> = reach[r].iter().map(|t| format!("t{t}")).collect();
        let _ = writeln!(s, "  robot R{r:02} : irb6640_gun {{");
        let _ = writeln!(s, "    base = ({}, {}, 0) m;", f(b[0]), f(b[1]));
        let _ = writeln!(
            s,
            "    base_yaw = {} deg;",
            if side > 0.0 { 90 } else { -90 }
        );
        let _ = writeln!(s, "    home = ({}, {}, 1.6) m;", f(b[0]), f(-side * 1.2));
        let _ = writeln!(s, "    reach = {{{}}};", names.join(", "));
        if o.interrupt > 0.0 {
            let _ = writeln!(s, "    interrupt = {};\n    repair = 5 s;", o.interrupt);
        }
        let _ = writeln!(s, "  }}");
    }
    let _ = writeln!(s);
    task_lines(&mut s, &mut rng, &pos, &after);
    finish(&mut s, length / 2.0, length + 2.4, "1.0");
    Ok(s)
}

pub fn generate(o: &GenOptions) -> Result<String, String> {
    validate(o)?;
    let mut rng = Pcg64::seed_from_u64(o.seed);
    let cols = o.robots.div_ceil(2);
    let length = (cols - 1) as f64 * SPACING;
    // Bases: even robots on the near side (y < 0), odd ones on the far side.
    let bases = line_bases(o.robots, SPACING, ROW_Y);
    let homes: Vec<[f64; 3]> = bases.iter().map(|b| [b[0], b[1] * 0.72, 1.4]).collect();

    // Tasks: on the workpiece's top, at least 0.3 m apart where possible.
    let pos = spread(
        &mut rng,
        o.tasks,
        (-0.6, length + 0.6),
        (-HALF_WIDTH, HALF_WIDTH),
        (0.9, 1.0),
    );

    // Reach sets: the nearest three robots within the reach radius (at least one).
    let reach = nearest_reach(&pos, &bases, REACH, dist);

    let after = dependencies(&mut rng, &pos);

    let mut s = String::new();
    let _ = writeln!(
        s,
        "// Generated by `cellc gen --robots {} --tasks {} --seed {} --interrupt {}`.",
        o.robots, o.tasks, o.seed, o.interrupt
    );
    let _ = writeln!(
        s,
        "// A welding line: robots in two rows along a workpiece on a positioner."
    );
    let _ = writeln!(s, "import std.robots;\n");
    let _ = writeln!(s, "cell gen_{}x{}_s{} {{", o.robots, o.tasks, o.seed);
    let _ = writeln!(s, "  tick = 100 ms;\n  clearance = 50 mm;\n");
    for r in 0..o.robots {
        let b = bases[r];
        let h = homes[r];
        let names: Vec<String> = reach[r].iter().map(|t| format!("t{t}")).collect();
        let _ = writeln!(s, "  robot R{r:02} : spot_welder {{");
        let _ = writeln!(s, "    base = ({}, {}, {}) m;", f(b[0]), f(b[1]), f(b[2]));
        let _ = writeln!(s, "    home = ({}, {}, {}) m;", f(h[0]), f(h[1]), f(h[2]));
        let _ = writeln!(s, "    reach = {{{}}};", names.join(", "));
        if o.interrupt > 0.0 {
            let _ = writeln!(s, "    interrupt = {};\n    repair = 5 s;", o.interrupt);
        }
        let _ = writeln!(s, "  }}");
    }
    let _ = writeln!(s);
    task_lines(&mut s, &mut rng, &pos, &after);
    finish(&mut s, length / 2.0, length + 2.0, "1.4");
    Ok(s)
}

/// The end of a generated cell: the positioner under the line (centred at `x`, `long`
/// metres long and `wide` wide, as written) and the three properties.
fn finish(s: &mut String, x: f64, long: f64, wide: &str) {
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "  obstacle positioner {{ center = ({}, 0, 0.3) m; size = ({}, {wide}, 0.6) m; }}\n",
        f(x),
        f(long)
    );
    let _ = writeln!(s, "  property completes = P >= 0.98 [ F cycle_completed ];");
    let _ = writeln!(s, "  property safe = P >= 1 [ G !collision ];");
    let _ = writeln!(s, "  property cycle = R =? [ F cycle_completed ];");
    let _ = writeln!(s, "}}");
}

fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

fn f(x: f64) -> String {
    crate::text::fmt_num(x)
}

/// A generated cell compiled to the runtime's spec (check, geometry and lowering),
/// for benchmarks and tests that need the automaton rather than the text.
pub fn generated_spec(o: &GenOptions) -> Result<cell_runtime::model::spec::CellSpec, String> {
    let text = generate(o)?;
    let mut sources = crate::source::Sources::new();
    let compiled = crate::pipeline::compile_text(&mut sources, "gen.cell", &text);
    match (compiled.cell, compiled.layout) {
        (Some(cell), Some(layout)) => Ok(crate::lower::automaton::spec(&cell, &layout)),
        _ => Err(format!(
            "the generated {}x{} cell does not compile",
            o.robots, o.tasks
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_generated_urdf_line_compiles_with_every_task_reached() {
        let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/robots");
        let models = models.to_str().expect("a UTF-8 path");
        for seed in 1..=2 {
            let o = GenOptions {
                robots: 3,
                tasks: 8,
                seed,
                interrupt: 0.01,
            };
            let text = generate_urdf(&o, models).unwrap();
            assert_eq!(text, generate_urdf(&o, models).unwrap(), "deterministic");
            assert!(text.contains(&format!("urdf = \"{models}/{URDF_MODEL}\"")));
            let mut sources = crate::source::Sources::new();
            let id = sources.add("gen.cell", text, crate::source::Origin::Memory);
            let c = crate::pipeline::compile_with(&mut sources, id, &crate::geometry::Cache::off());
            let codes: Vec<_> = c.diagnostics.iter().map(|d| d.code).collect();
            let (Some(cell), Some(layout)) = (c.cell, c.layout) else {
                panic!("seed {seed}: {codes:?}");
            };
            for r in &cell.robots {
                assert!(r.urdf.is_some() && !r.reach.is_empty(), "{}", r.name);
            }
            for t in 0..cell.tasks.len() {
                assert!(cell.robots.iter().any(|r| r.reaches(t)), "t{t}");
            }
            // Every location has its inverse kinematics solution.
            for rl in &layout.robots {
                assert_eq!(rl.joints.as_ref().unwrap().configs.len(), rl.len());
            }
        }
        assert!(
            generate_urdf(
                &GenOptions {
                    robots: 2,
                    tasks: 2,
                    seed: 1,
                    interrupt: 0.0
                },
                "a\"b"
            )
            .is_err()
        );
    }
}
