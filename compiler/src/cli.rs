//! The `cellc` command line: the arguments of every subcommand, and the dispatch to
//! its implementation in `commands/`. `run` takes its arguments and output streams as
//! parameters so that the tests drive it in-process exactly as a user would.
//!
//! Exit codes: 0 success (warnings allowed), 1 when the input has errors, 2 on a usage
//! or I/O problem.

use std::ffi::OsString;
use std::io::Write;
use std::path::PathBuf;

use clap::{Parser, Subcommand};
use codespan_reporting::term::termcolor::WriteColor;

use crate::commands;
use crate::generate::GenOptions;
use crate::geometry::show::ConflictForm;
use crate::lower::prism::{Cycles, ModelType};

#[derive(Parser, Debug)]
#[command(name = "cellc", version, about = "Compiler and runtime for multi-robot production cells", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Print the cell's errors only, not its warnings (`cellc check` shows them all)
    #[arg(long, short, global = true)]
    quiet: bool,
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
        /// Number of cycles (at least 1)
        #[arg(long, default_value_t = 2000, value_parser = at_least_one)]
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
        /// Number of cycles per scheduler (at least 1)
        #[arg(long, default_value_t = 2000, value_parser = at_least_one)]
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
    /// Format .cell files in the canonical layout (in place; `-` reads standard input
    /// and writes standard output)
    Fmt {
        /// The files to format, or `-`
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Change nothing: list the files that would change and exit 1 if any would
        #[arg(long)]
        check: bool,
    },
    /// The language server, over standard input and output (for editors)
    Lsp {
        /// Accepted for clients that pass it; the server always speaks over stdio
        #[arg(long)]
        stdio: bool,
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
    /// Learn the cell's parameters from journals of `cellc serve`: per robot the
    /// interruption probability, repair time, work durations and move times, each with
    /// its 95 % interval and count, flagged where the interval excludes the cell's value
    Learn {
        /// The cell file
        file: PathBuf,
        /// Journals written by `cellc serve --journal`, read in order
        #[arg(required = true)]
        journals: Vec<PathBuf>,
        /// Print the parameters as JSON on stdout
        #[arg(long)]
        json: bool,
        /// Write the cell with the learned values in place of the flagged ones here
        #[arg(long, value_name = "OUT.cell")]
        write: Option<PathBuf>,
    },
    /// Show the checked and derived model: reach sets, move times, durations, conflicts
    Show {
        /// The cell file
        file: PathBuf,
        /// Print the model as JSON on stdout
        #[arg(long)]
        json: bool,
        /// In the JSON: `pairs` lists every conflicting pair, `grouped` the same grouped
        /// by motion (a tenth of the size), `counts` only the counts per robot pair
        #[arg(long, value_enum, default_value_t = ShowConflicts::Pairs)]
        conflicts: ShowConflicts,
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
        /// one: the model ends with the cycle (cycle_completed absorbing), as every
        /// property reads it; repeat: a reset starts the next cycle, and the properties
        /// are translated to speak of the first
        #[arg(long, value_enum, default_value_t = PrismCycles::One)]
        cycles: PrismCycles,
        /// Override every robot's interruption probability, in [0, 1]
        #[arg(long)]
        interrupt: Option<f64>,
    },
    /// Exact analysis by explicit state-space exploration (for small cells): states,
    /// transitions, deadlocks, optimal and random expected cycle time, collision probability
    Explore {
        /// The cell file
        file: PathBuf,
        /// Stop with a clear message beyond this many states (bounds the memory of the
        /// state space: roughly 100 bytes a state, on top of the compiled cell's fixed
        /// cost, which is printed when it exceeds 100 MB)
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
        /// Time limit of the search, e.g. 10s, 500ms or 10min (none by default; given
        /// alone, it replaces the default step budget). It cuts the anytime search off
        /// early, and the output then says that its numbers depend on the machine's load
        #[arg(long, value_parser = commands::optimal::parse_budget)]
        budget: Option<std::time::Duration>,
        /// Step budget of the search (every state generated or simulated counts one):
        /// a result within it is the same on every machine. Default: 4e8 over robots x
        /// tasks, within 2e4 and 4e6, unless `--budget` is given. The search also stops
        /// at 2 GiB of states and says so
        #[arg(long)]
        steps: Option<u64>,
        /// Seed of the search's local search and of the simulation of the re-planning
        /// policy
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Streams of the local search, one thread each. The result depends on it, on
        /// the seed and on the step budget, not on the machine
        #[arg(long, default_value_t = cell_runtime::plan::search::DEFAULT_THREADS,
              value_parser = commands::optimal::parse_threads)]
        threads: usize,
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
        /// The scheduler whose paths are sampled: random (the PRISM dtmc), or the one you
        /// deploy, built (and trained) as `cellc run` builds it
        #[arg(long, value_enum, default_value_t = VerifyScheduler::Random)]
        scheduler: VerifyScheduler,
        /// Training episodes of ql and ql-paper (default: as `cellc run`)
        #[arg(long)]
        episodes: Option<u64>,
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
        /// Simulate only paths A..B and print their partial statistics as JSON, for
        /// `cellc merge` (sharded runs: Slurm or Kubernetes array jobs)
        #[arg(long, value_name = "A..B", value_parser = commands::merge::parse_range, requires = "json")]
        paths: Option<(u64, u64)>,
    },
    /// Merge the parts written by `cellc verify --paths A..B --json` into the report of
    /// the unsharded `cellc verify` (the same numbers, path for path)
    Merge {
        /// The parts (JSON files), in any order
        #[arg(required = true)]
        parts: Vec<PathBuf>,
        /// Print the results as JSON on stdout
        #[arg(long)]
        json: bool,
    },
    /// The model at run time: run the cell under the shield, driven by events from a
    /// running cell (docs/PROTOCOL.md), on standard input and output or over TCP
    Serve {
        /// The cell file
        file: PathBuf,
        /// Accept TCP connections on HOST:PORT (one cell, any number of observers)
        #[arg(long)]
        listen: Option<String>,
        /// random, greedy, mcts, ql-paper, ql or optimal (learned ones are trained first)
        #[arg(long, default_value = "greedy")]
        scheduler: String,
        /// Training episodes of the learned schedulers
        #[arg(long)]
        episodes: Option<u64>,
        /// Seed of every random choice
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// control: the scheduler commands; advise: push the allowed actions and wait
        /// for `choose`
        #[arg(long, value_enum, default_value_t = ServeMode::Control)]
        mode: ServeMode,
        /// Journal every applied event and command here (synced before the next
        /// message is read), and resume from it if it holds one
        #[arg(long)]
        journal: Option<PathBuf>,
        /// Override every robot's interruption probability, in [0, 1]
        #[arg(long)]
        interrupt: Option<f64>,
        /// mcts only: stop each decision's search after this many milliseconds (or its
        /// usual iterations, if sooner); decisions then depend on the machine's speed
        #[arg(long)]
        decision_ms: Option<f64>,
        /// Learn durations, moves, repairs and interruption rates from the events, report
        /// changes of behaviour, and re-plan the scheduler on what was learned
        #[arg(long)]
        learn: bool,
        /// With --learn: re-plan every N applied events (default: at each cycle boundary)
        #[arg(long, value_name = "N", requires = "learn", value_parser = at_least_one)]
        learn_every: Option<u64>,
        /// With --learn: a re-plan that takes longer is dropped (the old scheduler stays)
        #[arg(long, value_name = "DURATION", default_value = "1s", value_parser = crate::pipeline::parse_duration)]
        replan_budget: std::time::Duration,
    },
    /// The digital twin: play the cell in (scaled) real time against `cellc serve`,
    /// check independently that no conflicting motions overlap, exit 1 on a violation
    Twin {
        /// The cell file
        file: PathBuf,
        /// Connect to the executor at HOST:PORT
        #[arg(long, conflicts_with = "stdio", required_unless_present = "stdio")]
        connect: Option<String>,
        /// Speak the protocol on standard input and output (the summary goes to stderr)
        #[arg(long)]
        stdio: bool,
        /// How many times faster than real time the cell runs
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Every duration is the model's times a random factor within 1 ± NOISE
        #[arg(long, default_value_t = 0.0)]
        noise: f64,
        /// Seed of every random choice
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Override every robot's interruption probability, in [0, 1]
        #[arg(long)]
        interrupt: Option<f64>,
        /// Faults to inject: drop=N,dup=P,delay=P,reject=P,malformed=P or all
        #[arg(long, value_parser = commands::twin::parse_faults)]
        faults: Option<commands::twin::Faults>,
        /// Stop after this many completed cycles
        #[arg(long, default_value_t = 10)]
        cycles: u64,
        /// Wall seconds without an answer or progress before giving up (a violation)
        #[arg(long, default_value_t = 10.0)]
        timeout: f64,
        /// The true work durations: the model's times this factor
        #[arg(long, default_value_t = 1.0)]
        work_factor: f64,
        /// The true move times: the model's times this factor
        #[arg(long, default_value_t = 1.0)]
        move_factor: f64,
        /// The true repair time in seconds, for every robot (default: the model's)
        #[arg(long, value_name = "SECONDS")]
        repair: Option<f64>,
        /// From each robot's N-th arrival on (or ROBOT's only), interrupt with
        /// probability P: a change of behaviour for `serve --learn` to detect
        #[arg(long, value_name = "N:P[:ROBOT]", value_parser = commands::twin::parse_interrupt_change)]
        interrupt_change: Option<commands::twin::InterruptChange>,
        /// Print the summary as JSON
        #[arg(long)]
        json: bool,
    },
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum ServeMode {
    Control,
    Advise,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum VerifyScheduler {
    Random,
    Greedy,
    Mcts,
    QlPaper,
    Ql,
    Optimal,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum VerifyMethod {
    Sprt,
    Ci,
    Apmc,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum ShowConflicts {
    Pairs,
    Grouped,
    Counts,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum PrismModel {
    Mdp,
    Dtmc,
}

/// A count that must be at least 1 (`--cycles`).
fn at_least_one(s: &str) -> Result<u64, String> {
    match s.trim().parse::<u64>() {
        Ok(0) => Err("at least 1 is needed: no cycles would be run".into()),
        Ok(n) => Ok(n),
        Err(_) => Err(format!("`{s}` is not a whole number of 1 or more")),
    }
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
enum PrismCycles {
    One,
    Repeat,
}

/// Run the command line on `args` (including the program name).
/// The whole program, as the `cellc` binary runs it: the process's arguments and
/// streams, colour on standard error when it is a terminal (and `NO_COLOR` is unset).
/// Returns the exit code. (The test suite builds a copy of the binary from this.)
pub fn main() -> i32 {
    use codespan_reporting::term::termcolor::{ColorChoice, StandardStream};
    use std::io::IsTerminal;
    let color = if std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty())
        || !std::io::stderr().is_terminal()
    {
        ColorChoice::Never
    } else {
        ColorChoice::Auto
    };
    let mut stderr = StandardStream::stderr(color);
    // Not locked for the whole run: `cellc lsp` writes standard output from the
    // protocol's own writer thread.
    let mut stdout = std::io::BufWriter::new(std::io::stdout());
    run(std::env::args_os(), &mut stdout, &mut stderr)
}

pub fn run<I, T>(args: I, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args: Vec<OsString> = args.into_iter().map(Into::into).collect();
    let cli = match Cli::try_parse_from(&args) {
        Ok(c) => c,
        Err(e) => {
            // clap takes `-5` for a flag and advises `-- -5`, which is wrong here: no
            // option takes a negative number.
            if e.kind() == clap::error::ErrorKind::UnknownArgument {
                if let Some(neg) = args.iter().skip(1).filter_map(|a| a.to_str()).find(|a| {
                    a.strip_prefix('-')
                        .is_some_and(|r| r.starts_with(|c: char| c.is_ascii_digit() || c == '.'))
                }) {
                    let _ = writeln!(
                        stderr,
                        "error: `{neg}` is negative, and no option of cellc takes a negative number (probabilities lie in [0, 1]; counts, seeds and budgets are 0 or more)\n\nFor more information, try '--help'."
                    );
                    return 2;
                }
            }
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
    let result = crate::pipeline::quiet_scope(cli.quiet, || dispatch(cli.command, stdout, stderr));
    let _ = stdout.flush();
    let _ = stderr.flush();
    result
}

fn dispatch(command: Command, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    match command {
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
        } => commands::run::run(
            &file,
            &commands::run::RunOptions {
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
        } => commands::compare::run(
            &file,
            &commands::compare::CompareOptions {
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
        } => commands::evaluate::run(&file, &after, interrupt, json, stdout, stderr),
        Command::Check { files, json } => commands::check::run(&files, json, stdout, stderr),
        Command::Fmt { files, check } => commands::fmt::run(&files, check, stdout, stderr),
        Command::Lsp { stdio: _ } => commands::lsp::run(stderr),
        Command::Explain { code } => commands::explain::run(&code, stdout, stderr),
        Command::Gen {
            robots,
            tasks,
            seed,
            interrupt,
        } => commands::generate::run(
            GenOptions {
                robots,
                tasks,
                seed,
                interrupt,
            },
            stdout,
            stderr,
        ),
        Command::Learn {
            file,
            journals,
            json,
            write,
        } => commands::learn::run(
            &commands::learn::LearnOptions {
                cell: &file,
                journals: &journals,
                json,
                write: write.as_deref(),
            },
            stdout,
            stderr,
        ),
        Command::Show {
            file,
            json,
            conflicts,
        } => commands::show::run(
            &file,
            json,
            match conflicts {
                ShowConflicts::Pairs => ConflictForm::Pairs,
                ShowConflicts::Grouped => ConflictForm::Grouped,
                ShowConflicts::Counts => ConflictForm::Counts,
            },
            stdout,
            stderr,
        ),
        Command::Plot { file, output } => commands::plot::run(&file, &output, stdout, stderr),
        Command::Explore {
            file,
            max_states,
            interrupt,
            json,
        } => commands::explore::run(&file, max_states, interrupt, json, stdout, stderr),
        Command::Optimal {
            file,
            interrupt,
            budget,
            steps,
            seed,
            threads,
            gantt,
            json,
        } => commands::optimal::run(
            &file,
            &commands::optimal::OptimalOptions {
                interrupt,
                budget,
                steps,
                seed,
                threads,
                gantt: gantt.as_deref(),
                json,
            },
            stdout,
            stderr,
        ),
        Command::Verify {
            file,
            scheduler,
            episodes,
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
            paths,
        } => {
            use commands::verify::{self, Method, VerifyOptions};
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
                paths,
                scheduler: clap::ValueEnum::to_possible_value(&scheduler)
                    .map_or("random".into(), |v| v.get_name().to_string()),
                episodes,
            };
            verify::run(&file, &opts, stdout, stderr)
        }
        Command::Serve {
            file,
            listen,
            scheduler,
            episodes,
            seed,
            mode,
            journal,
            interrupt,
            decision_ms,
            learn,
            learn_every,
            replan_budget,
        } => commands::serve::run(
            &file,
            &commands::serve::ServeOptions {
                listen: listen.as_deref(),
                scheduler: &scheduler,
                episodes,
                seed,
                mode: match mode {
                    ServeMode::Control => cell_runtime::control::executor::Mode::Control,
                    ServeMode::Advise => cell_runtime::control::executor::Mode::Advise,
                },
                journal: journal.as_deref(),
                interrupt,
                decision_ms,
                learn: learn.then_some(commands::learning::LearnOptions {
                    every: learn_every,
                    budget: replan_budget,
                }),
            },
            stdout,
            stderr,
        ),
        Command::Twin {
            file,
            connect,
            stdio: _,
            speed,
            noise,
            seed,
            interrupt,
            faults,
            cycles,
            timeout,
            json,
            work_factor,
            move_factor,
            repair,
            interrupt_change,
        } => commands::twin::run(
            &file,
            &commands::twin::TwinOptions {
                connect: connect.as_deref(),
                speed,
                noise,
                seed,
                interrupt,
                faults: faults.unwrap_or_default(),
                cycles,
                json,
                timeout_s: timeout,
                truth: commands::twin::Truth {
                    work_factor,
                    move_factor,
                    repair_s: repair,
                    interrupt_change,
                },
            },
            stdout,
            stderr,
        ),
        Command::Merge { parts, json } => commands::merge::run(&parts, json, stdout, stderr),
        Command::Prism {
            file,
            output,
            props,
            model,
            cycles,
            interrupt,
        } => commands::prism::run(
            &file,
            output.as_deref(),
            props.as_deref(),
            (
                match model {
                    PrismModel::Mdp => ModelType::Mdp,
                    PrismModel::Dtmc => ModelType::Dtmc,
                },
                match cycles {
                    PrismCycles::One => Cycles::One,
                    PrismCycles::Repeat => Cycles::Repeat,
                },
            ),
            interrupt,
            stdout,
            stderr,
        ),
    }
}
