//! The `cellc` command line. `run` takes its arguments and output streams as
//! parameters so that the tests drive it in-process exactly as a user would.
//!
//! Exit codes: 0 success (warnings allowed), 1 when the input has errors, 2 on a usage
//! or I/O problem.

use std::ffi::OsString;
use std::io::Write;
use std::path::{Path, PathBuf};

use clap::{Parser, Subcommand};
use codespan_reporting::term::termcolor::WriteColor;
use serde::Serialize;

use crate::check;
use crate::diagnostics::{self, Code, Diagnostic, Severity};
use crate::generate::{self, GenOptions};
use crate::source::{Origin, Sources};

#[derive(Parser, Debug)]
#[command(name = "cellc", version, about = "Compiler and runtime for multi-robot production cells", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train a scheduler where needed and run cycles under it: overall, average, min
    /// and max cycle time (the seed's Table 4) and the best cycle's schedule
    Run {
        /// The cell file
        file: PathBuf,
        /// random, greedy, mcts, ql-paper, ql or optimal
        #[arg(long, default_value = "ql")]
        scheduler: String,
        /// Number of cycles
        #[arg(long, default_value_t = 2000)]
        cycles: u64,
        /// Override every robot's interruption probability, in [0, 1]
        #[arg(long)]
        interrupt: Option<f64>,
        /// Training episodes of the learned schedulers
        #[arg(long)]
        train_episodes: Option<u64>,
        /// Seed of every random choice
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Write a Gantt chart of the best cycle here (SVG)
        #[arg(long)]
        gantt: Option<PathBuf>,
        /// Write the learning curve here (SVG)
        #[arg(long)]
        curve: Option<PathBuf>,
        /// Run the invariant monitor on every cycle and fail on any violation
        #[arg(long)]
        check: bool,
        /// Print the results as JSON on stdout
        #[arg(long)]
        json: bool,
    },
    /// Every scheduler side by side (the seed's Table 4), with the improvement over
    /// random and the gap to the optimum
    Compare {
        /// The cell file
        file: PathBuf,
        /// Number of cycles per scheduler
        #[arg(long, default_value_t = 2000)]
        cycles: u64,
        /// Override every robot's interruption probability, in [0, 1]
        #[arg(long)]
        interrupt: Option<f64>,
        /// Seed of every random choice
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Write a Gantt chart of the best learned cycle here (SVG)
        #[arg(long)]
        gantt: Option<PathBuf>,
        /// Print the results as JSON on stdout
        #[arg(long)]
        json: bool,
    },
    /// The controller's evaluation of each allowed action: lower bound and greedy
    /// rollout estimate of the remaining cycle time
    Evaluate {
        /// The cell file
        file: PathBuf,
        /// Evaluate the state after these actions, e.g. `assign(R00, t3),advance`
        #[arg(long)]
        after: Vec<String>,
        /// Override every robot's interruption probability, in [0, 1]
        #[arg(long)]
        interrupt: Option<f64>,
        /// Print the results as JSON on stdout
        #[arg(long)]
        json: bool,
    },
    /// Type-check .cell files and report every problem found
    Check {
        /// The files to check
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Print the diagnostics as JSON on stdout instead of text on stderr
        #[arg(long)]
        json: bool,
    },
    /// Explain a diagnostic code, e.g. `cellc explain E0303`
    Explain {
        /// The code (E0001 … or W0302 …); `all` lists every code
        code: String,
    },
    /// Print a generated, valid cell with geometry (for benchmarks and experiments)
    Gen {
        /// Number of robots (1 to 64)
        #[arg(long, default_value_t = 4)]
        robots: usize,
        /// Number of tasks (1 to 2000)
        #[arg(long, default_value_t = 12)]
        tasks: usize,
        /// Seed of the generator: the same seed gives the same cell
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Interruption probability of every robot, in [0, 1]
        #[arg(long, default_value_t = 0.0)]
        interrupt: f64,
    },
    /// Show the checked and derived model: reach sets, move times, durations, conflicts
    Show {
        /// The cell file
        file: PathBuf,
        /// Print the model as JSON on stdout
        #[arg(long)]
        json: bool,
    },
    /// Draw the cell from above and from the side as SVG: robots, tasks, obstacles,
    /// tool paths and conflicting motions
    Plot {
        /// The cell file
        file: PathBuf,
        /// Where to write the SVG
        #[arg(short, long, default_value = "cell.svg")]
        output: PathBuf,
    },
    /// Lower the cell to PRISM source (model and properties) for PRISM or Storm
    Prism {
        /// The cell file
        file: PathBuf,
        /// Write the model here instead of stdout
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Write the properties file here
        #[arg(long)]
        props: Option<PathBuf>,
        /// mdp: the scheduler's choices stay open; dtmc: resolved uniformly (the random policy)
        #[arg(long, value_enum, default_value_t = PrismModel::Mdp)]
        model: PrismModel,
        /// Override every robot's interruption probability, in [0, 1]
        #[arg(long)]
        interrupt: Option<f64>,
    },
    /// Exact analysis by explicit state-space exploration (for small cells): states,
    /// transitions, deadlocks, optimal and random expected cycle time, collision probability
    Explore {
        /// The cell file
        file: PathBuf,
        /// Stop with a clear message beyond this many states (bounds the memory used:
        /// roughly 100 bytes a state)
        #[arg(long, default_value_t = 20_000_000)]
        max_states: usize,
        /// Override every robot's interruption probability, in [0, 1]
        #[arg(long)]
        interrupt: Option<f64>,
        /// Print the results as JSON on stdout
        #[arg(long)]
        json: bool,
    },
    /// The optimal (or best found) schedule, with its cycle time, a proven lower bound
    /// and whether it is optimal; for stochastic cells the expected cycle time of the
    /// optimal (small cells) or re-planning policy
    Optimal {
        /// The cell file
        file: PathBuf,
        /// Override every robot's interruption probability, in [0, 1]
        #[arg(long)]
        interrupt: Option<f64>,
        /// Time budget of the search, e.g. 10s or 500ms (the search also stops at 4 GiB of
        /// states and says so)
        #[arg(long, default_value = "10s", value_parser = crate::commands::optimal::parse_budget)]
        budget: std::time::Duration,
        /// Seed of the simulation of the re-planning policy
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Write a Gantt chart of the schedule as SVG here
        #[arg(long)]
        gantt: Option<PathBuf>,
        /// Print the results as JSON on stdout
        #[arg(long)]
        json: bool,
    },
    /// Check every property of the cell by statistical model checking (simulation of
    /// the runtime automaton): SPRT for `P >= p`, estimates with confidence intervals
    /// for `P =?` and `R =?`. Exit 1 when a bound is false or undecided, or `--check`
    /// saw an invariant violation
    Verify {
        /// The cell file
        file: PathBuf,
        /// The scheduler whose paths are sampled
        #[arg(long, value_enum, default_value_t = VerifyScheduler::Random)]
        scheduler: VerifyScheduler,
        /// For `P >= p`: sprt (default), or an estimate compared to the bound (ci:
        /// Student-t, apmc: Chernoff-Hoeffding); for `P =?`: apmc (default) or ci
        #[arg(long, value_enum)]
        method: Option<VerifyMethod>,
        /// SPRT: probability of rejecting a bound that holds
        #[arg(long, default_value_t = 0.01)]
        alpha: f64,
        /// SPRT: probability of accepting a bound that does not hold
        #[arg(long, default_value_t = 0.01)]
        beta: f64,
        /// SPRT: half-width of the indifference region around the bound
        #[arg(long, default_value_t = 0.01)]
        delta: f64,
        /// Confidence of the estimates' intervals
        #[arg(long, default_value_t = 0.99)]
        confidence: f64,
        /// Half-width of a probability estimate's interval (sets the number of paths,
        /// also for `R =?`)
        #[arg(long, default_value_t = 0.01)]
        width: f64,
        /// Cut a path off after this many actions (reported, never counted)
        #[arg(long, default_value_t = 10_000)]
        max_path: u64,
        /// Seed of every random choice
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Override every robot's interruption probability, in [0, 1]
        #[arg(long)]
        interrupt: Option<f64>,
        /// Run the independent invariant monitor on every sampled path
        #[arg(long)]
        check: bool,
        /// Print the results as JSON on stdout
        #[arg(long)]
        json: bool,
    },
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum VerifyScheduler {
    Random,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum VerifyMethod {
    Sprt,
    Ci,
    Apmc,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum PrismModel {
    Mdp,
    Dtmc,
}

/// Run the command line on `args` (including the program name).
pub fn run<I, T>(args: I, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let text = e.render().to_string();
            if e.use_stderr() {
                let _ = write!(stderr, "{text}");
            } else {
                let _ = write!(stdout, "{text}");
            }
            return code;
        }
    };
    let result = match cli.command {
        Command::Run {
            file,
            scheduler,
            cycles,
            interrupt,
            train_episodes,
            seed,
            gantt,
            curve,
            check,
            json,
        } => crate::commands::run::run(
            &file,
            &crate::commands::run::RunOptions {
                scheduler: &scheduler,
                cycles,
                interrupt,
                train_episodes,
                seed,
                gantt: gantt.as_deref(),
                curve: curve.as_deref(),
                check,
                json,
            },
            stdout,
            stderr,
        ),
        Command::Compare {
            file,
            cycles,
            interrupt,
            seed,
            gantt,
            json,
        } => crate::commands::compare::run(
            &file,
            &crate::commands::compare::CompareOptions {
                cycles,
                interrupt,
                seed,
                gantt: gantt.as_deref(),
                json,
            },
            stdout,
            stderr,
        ),
        Command::Evaluate {
            file,
            after,
            interrupt,
            json,
        } => crate::commands::evaluate::run(&file, &after, interrupt, json, stdout, stderr),
        Command::Check { files, json } => cmd_check(&files, json, stdout, stderr),
        Command::Explain { code } => cmd_explain(&code, stdout, stderr),
        Command::Gen {
            robots,
            tasks,
            seed,
            interrupt,
        } => cmd_gen(
            GenOptions {
                robots,
                tasks,
                seed,
                interrupt,
            },
            stdout,
            stderr,
        ),
        Command::Show { file, json } => cmd_show(&file, json, stdout, stderr),
        Command::Plot { file, output } => cmd_plot(&file, &output, stdout, stderr),
        Command::Explore {
            file,
            max_states,
            interrupt,
            json,
        } => cmd_explore(&file, max_states, interrupt, json, stdout, stderr),
        Command::Optimal {
            file,
            interrupt,
            budget,
            seed,
            gantt,
            json,
        } => crate::commands::optimal::run(
            &file,
            &crate::commands::optimal::OptimalOptions {
                interrupt,
                budget,
                seed,
                gantt: gantt.as_deref(),
                json,
            },
            stdout,
            stderr,
        ),
        Command::Verify {
            file,
            scheduler: VerifyScheduler::Random,
            method,
            alpha,
            beta,
            delta,
            confidence,
            width,
            max_path,
            seed,
            interrupt,
            check,
            json,
        } => {
            use crate::commands::verify::{self, Method, VerifyOptions};
            let opts = VerifyOptions {
                method: method.map(|m| match m {
                    VerifyMethod::Sprt => Method::Sprt,
                    VerifyMethod::Ci => Method::Ci,
                    VerifyMethod::Apmc => Method::Apmc,
                }),
                alpha,
                beta,
                delta,
                confidence,
                width,
                max_path,
                seed,
                interrupt,
                check,
                json,
            };
            verify::run(&file, &opts, stdout, stderr)
        }
        Command::Prism {
            file,
            output,
            props,
            model,
            interrupt,
        } => cmd_prism(
            &file,
            output.as_deref(),
            props.as_deref(),
            model,
            interrupt,
            stdout,
            stderr,
        ),
    };
    let _ = stdout.flush();
    let _ = stderr.flush();
    result
}

fn usage_error(stderr: &mut dyn WriteColor, msg: &str) -> i32 {
    let _ = writeln!(stderr, "error: {msg}");
    2
}

#[derive(Serialize)]
struct CheckJson {
    diagnostics: Vec<diagnostics::JsonDiagnostic>,
}

/// Read one file and run the language checks only (no geometry); I/O problems are
/// returned as a message. `cellc check` runs the whole pipeline.
pub fn load_and_check(sources: &mut Sources, path: &Path) -> Result<check::Checked, String> {
    let id = load(sources, path)?;
    Ok(check::check(sources, id))
}

fn cmd_check(
    files: &[PathBuf],
    json: bool,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    let mut any_error = false;
    let mut all_json = Vec::new();
    for path in files {
        let mut sources = Sources::new();
        // The whole front of the compiler: the language checks, then geometry.
        let checked = match load(&mut sources, path) {
            Ok(id) => crate::pipeline::compile(&mut sources, id),
            Err(msg) => return usage_error(stderr, &msg),
        };
        let errors = checked.diagnostics.iter().filter(|d| d.is_error()).count();
        let warnings = checked.diagnostics.len() - errors;
        any_error |= errors > 0;
        if json {
            all_json.extend(
                checked
                    .diagnostics
                    .iter()
                    .map(|d| diagnostics::to_json(&sources, d)),
            );
            continue;
        }
        let _ = diagnostics::emit(stderr, &sources, &checked.diagnostics);
        let summary = match (&checked.cell, errors) {
            (Some(c), 0) => format!(
                "ok: {} (cell `{}`: {} robots, {} tasks, {} properties{})",
                path.display(),
                c.name,
                c.robots.len(),
                c.tasks.len(),
                c.properties.len(),
                plural_warnings(warnings)
            ),
            (None, 0) => format!(
                "ok: {} (a library{})",
                path.display(),
                plural_warnings(warnings)
            ),
            _ => format!(
                "{}: {} error{}{}",
                path.display(),
                errors,
                if errors == 1 { "" } else { "s" },
                plural_warnings(warnings)
            ),
        };
        let _ = writeln!(stderr, "{summary}");
    }
    if json {
        let out = CheckJson {
            diagnostics: all_json,
        };
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
    }
    i32::from(any_error)
}

fn plural_warnings(n: usize) -> String {
    match n {
        0 => String::new(),
        1 => ", 1 warning".into(),
        n => format!(", {n} warnings"),
    }
}

fn cmd_explain(code: &str, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    if code.eq_ignore_ascii_case("all") {
        for c in Code::ALL {
            let (title, _) = c.explain();
            let sev = match c.severity() {
                Severity::Error => "error",
                Severity::Warning => "warning",
            };
            let reserved = if c.is_reserved() { " (reserved)" } else { "" };
            let _ = writeln!(stdout, "{}  {sev:7}  {title}{reserved}", c.as_str());
        }
        return 0;
    }
    let Some(c) = Code::parse(code) else {
        let all: Vec<String> = Code::ALL.iter().map(|c| c.as_str()).collect();
        let mut msg = format!("no diagnostic code `{code}`");
        if let Some(s) =
            diagnostics::did_you_mean(&code.to_ascii_uppercase(), all.iter().map(String::as_str))
        {
            msg.push_str(&format!("; did you mean `{s}`?"));
        }
        msg.push_str(" (`cellc explain all` lists them)");
        return usage_error(stderr, &msg);
    };
    let (title, text) = c.explain();
    let _ = writeln!(stdout, "{}: {title}\n", c.as_str());
    let _ = writeln!(stdout, "{}", wrap(text, 80));
    0
}

fn wrap(text: &str, width: usize) -> String {
    let mut out = String::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && line.len() + 1 + word.len() > width {
            out.push_str(&line);
            out.push('\n');
            line.clear();
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    out.push_str(&line);
    out
}

fn cmd_gen(opts: GenOptions, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    match generate::generate(&opts) {
        Ok(text) => {
            let _ = write!(stdout, "{text}");
            0
        }
        Err(msg) => usage_error(stderr, &msg),
    }
}

/// Read a file into `sources`; I/O problems are returned as a message.
fn load(sources: &mut Sources, path: &Path) -> Result<crate::source::FileId, String> {
    let text = std::fs::read(path).map_err(|e| format!("cannot read `{}`: {e}", path.display()))?;
    let text =
        String::from_utf8(text).map_err(|_| format!("`{}` is not UTF-8 text", path.display()))?;
    let canonical = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    Ok(sources.add(path.display().to_string(), text, Origin::Disk(canonical)))
}

/// Report the diagnostics of a compile like `check` does; the number of errors.
fn report_compiled(
    stderr: &mut dyn WriteColor,
    sources: &Sources,
    path: &Path,
    compiled: &crate::pipeline::Compiled,
) -> usize {
    let errors = compiled.diagnostics.iter().filter(|d| d.is_error()).count();
    let warnings = compiled.diagnostics.len() - errors;
    let _ = diagnostics::emit(stderr, sources, &compiled.diagnostics);
    if errors > 0 {
        let _ = writeln!(
            stderr,
            "{}: {} error{}{}",
            path.display(),
            errors,
            if errors == 1 { "" } else { "s" },
            plural_warnings(warnings)
        );
    } else if warnings > 0 {
        let _ = writeln!(
            stderr,
            "{}: ok{}",
            path.display(),
            plural_warnings(warnings)
        );
    }
    errors
}

fn cmd_show(path: &Path, json: bool, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    let mut sources = Sources::new();
    let id = match load(&mut sources, path) {
        Ok(id) => id,
        Err(msg) => return usage_error(stderr, &msg),
    };
    let compiled = crate::pipeline::compile(&mut sources, id);
    if report_compiled(stderr, &sources, path, &compiled) > 0 {
        return 1;
    }
    let (Some(cell), Some(layout)) = (&compiled.cell, &compiled.layout) else {
        return usage_error(
            stderr,
            &format!("`{}` holds no cell (a library?)", path.display()),
        );
    };
    if json {
        let _ = serde_json::to_writer_pretty(
            &mut *stdout,
            &crate::geometry::show::to_json(cell, layout),
        );
        let _ = writeln!(stdout);
    } else {
        let _ = write!(stdout, "{}", crate::geometry::show::report(cell, layout));
    }
    0
}

fn cmd_plot(
    path: &Path,
    output: &Path,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    let mut sources = Sources::new();
    let id = match load(&mut sources, path) {
        Ok(id) => id,
        Err(msg) => return usage_error(stderr, &msg),
    };
    let compiled = crate::pipeline::compile_for_plot(&mut sources, id);
    let errors = report_compiled(stderr, &sources, path, &compiled);
    let (Some(cell), Some(layout)) = (&compiled.cell, &compiled.layout) else {
        return if errors > 0 {
            1
        } else {
            usage_error(
                stderr,
                &format!("`{}` holds no cell (a library?)", path.display()),
            )
        };
    };
    let svg = crate::geometry::plot::svg(cell, layout);
    if let Err(e) = std::fs::write(output, svg) {
        return usage_error(stderr, &format!("cannot write `{}`: {e}", output.display()));
    }
    let _ = writeln!(stdout, "wrote {}", output.display());
    i32::from(errors > 0)
}

/// Render a list of diagnostics of a check that is expected to be clean (used by the
/// later subcommands before they go on).
pub fn report(stderr: &mut dyn WriteColor, sources: &Sources, diags: &[Diagnostic]) {
    let _ = diagnostics::emit(stderr, sources, diags);
}

/// Compile a cell file through check and geometry to the runtime's spec, reporting
/// diagnostics; `Err(exit code)` when it cannot go on.
pub fn compile_spec(
    path: &Path,
    interrupt: Option<f64>,
    stderr: &mut dyn WriteColor,
) -> Result<(Sources, crate::model::Cell, cell_runtime::spec::CellSpec), i32> {
    if let Some(p) = interrupt {
        if !(0.0..=1.0).contains(&p) {
            return Err(usage_error(
                stderr,
                &format!("--interrupt must be a probability in [0, 1], not {p}"),
            ));
        }
    }
    let mut sources = Sources::new();
    let id = load(&mut sources, path).map_err(|msg| usage_error(stderr, &msg))?;
    let compiled = crate::pipeline::compile(&mut sources, id);
    if report_compiled(stderr, &sources, path, &compiled) > 0 {
        return Err(1);
    }
    let (Some(cell), Some(layout)) = (compiled.cell, compiled.layout) else {
        return Err(usage_error(
            stderr,
            &format!("`{}` holds no cell (a library?)", path.display()),
        ));
    };
    let mut spec = crate::lower::automaton::spec(&cell, &layout);
    if let Some(p) = interrupt {
        spec.set_interrupt(p);
    }
    Ok((sources, cell, spec))
}

/// The runtime automaton of a compiled cell, or exit code 1 with a clear error when
/// the cell cannot run (the checker accepts a cell without robots with a warning, but
/// its tasks can never be done).
pub fn automaton_of(
    spec: &cell_runtime::spec::CellSpec,
    stderr: &mut dyn WriteColor,
) -> Result<cell_runtime::automaton::Automaton, i32> {
    cell_runtime::automaton::Automaton::new(spec).map_err(|e| {
        let _ = writeln!(stderr, "error: cell `{}` cannot run: {}", spec.name, e.0);
        1
    })
}

fn cmd_prism(
    path: &Path,
    output: Option<&Path>,
    props: Option<&Path>,
    model: PrismModel,
    interrupt: Option<f64>,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    use crate::lower::prism::{self, ModelType, PrismOptions};
    let (sources, cell, spec) = match compile_spec(path, interrupt, stderr) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let opts = PrismOptions {
        model: match model {
            PrismModel::Mdp => ModelType::Mdp,
            PrismModel::Dtmc => ModelType::Dtmc,
        },
        shield: true,
        source_name: path.display().to_string(),
    };
    let out = match prism::emit(&spec, &cell, &sources, &opts) {
        Ok(out) => out,
        Err(diags) => {
            let _ = diagnostics::emit(stderr, &sources, &diags);
            return 1;
        }
    };
    let write_file = |p: &Path, text: &str, stderr: &mut dyn WriteColor| -> bool {
        match std::fs::write(p, text) {
            Ok(()) => true,
            Err(e) => {
                usage_error(stderr, &format!("cannot write `{}`: {e}", p.display()));
                false
            }
        }
    };
    match output {
        Some(p) => {
            if !write_file(p, &out.model, stderr) {
                return 2;
            }
        }
        None => {
            let _ = write!(stdout, "{}", out.model);
        }
    }
    if let Some(p) = props {
        if !write_file(p, &out.props, stderr) {
            return 2;
        }
    }
    0
}

#[derive(Serialize)]
struct ExploreJson {
    states: u64,
    transitions: u64,
    choices: u64,
    deadlocks: u64,
    optimal_cycle_s: Option<f64>,
    random_cycle_s: Option<f64>,
    max_collision_probability: f64,
    explore_seconds: f64,
    solve_seconds: f64,
    model_bytes: u64,
}

/// A finite number, or `None` for an infinite expectation (JSON has no infinity).
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn cmd_explore(
    path: &Path,
    max_states: usize,
    interrupt: Option<f64>,
    json: bool,
    stdout: &mut dyn Write,
    stderr: &mut dyn WriteColor,
) -> i32 {
    use cell_runtime::explore::{ExploreOptions, explore};
    let (_sources, _cell, spec) = match compile_spec(path, interrupt, stderr) {
        Ok(x) => x,
        Err(code) => return code,
    };
    let aut = match automaton_of(&spec, stderr) {
        Ok(a) => a,
        Err(code) => return code,
    };
    let space = match explore(&aut, &ExploreOptions { max_states }) {
        Ok(s) => s,
        Err(e) => {
            let _ = writeln!(
                stderr,
                "error: exact analysis stopped: {e} (raise --max-states if memory allows, or use `cellc verify`, which samples)"
            );
            return 1;
        }
    };
    let t0 = std::time::Instant::now();
    let optimal = space.min_expected_time();
    let random = space.random_expected_time();
    let collision = space.max_collision_probability();
    let solve_seconds = t0.elapsed().as_secs_f64();
    let st = *space.stats();
    let out = ExploreJson {
        states: st.states,
        transitions: st.transitions,
        choices: st.choices,
        deadlocks: st.deadlocks,
        optimal_cycle_s: finite(optimal.initial_seconds()),
        random_cycle_s: finite(random.initial_seconds()),
        max_collision_probability: collision.initial(),
        explore_seconds: st.seconds,
        solve_seconds,
        model_bytes: st.bytes,
    };
    if json {
        let _ = serde_json::to_writer_pretty(&mut *stdout, &out);
        let _ = writeln!(stdout);
    } else {
        let show = |x: Option<f64>| x.map_or("infinite".to_string(), |v| format!("{v:.6} s"));
        let _ = writeln!(stdout, "cell `{}`: exact analysis", spec.name);
        let _ = writeln!(stdout, "  reachable states       {}", out.states);
        let _ = writeln!(
            stdout,
            "  transitions            {} ({} choices)",
            out.transitions, out.choices
        );
        let _ = writeln!(stdout, "  deadlocks              {}", out.deadlocks);
        let _ = writeln!(
            stdout,
            "  optimal cycle time     {} (Rmin, best scheduler)",
            show(out.optimal_cycle_s)
        );
        let _ = writeln!(
            stdout,
            "  random cycle time      {} (uniform scheduler, the PRISM dtmc)",
            show(out.random_cycle_s)
        );
        let _ = writeln!(
            stdout,
            "  max P(collision)       {}",
            out.max_collision_probability
        );
        let _ = writeln!(
            stdout,
            "  time                   {:.3} s exploring, {:.3} s solving; {:.1} MB of model",
            out.explore_seconds,
            out.solve_seconds,
            out.model_bytes as f64 / 1e6
        );
        if !(optimal.converged && random.converged) {
            let _ = writeln!(
                stdout,
                "  warning: value iteration did not converge everywhere"
            );
        }
    }
    i32::from(out.deadlocks > 0)
}
