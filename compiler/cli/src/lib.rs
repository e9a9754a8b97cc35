//! The `cellc` command line, the only code of cellc that prints, exits or owns
//! sockets: one module per subcommand in `commands/` (its clap arguments and its
//! `run`), the language server in `lsp/`, the terminal's progress, and what the
//! subcommands share in `common`. `run` takes its arguments and output streams as
//! parameters so that the tests drive it in-process exactly as a user would.
//!
//! Exit codes: 0 success (warnings allowed), 1 when the input has errors, 2 on a usage
//! or I/O problem.

use std::ffi::OsString;
use std::io::Write;

use clap::{Parser, Subcommand};
use codespan_reporting::term::termcolor::WriteColor;

pub mod commands;
pub mod common;
pub mod lsp;
pub mod net;
pub mod progress;

#[derive(Parser, Debug)]
#[command(name = "cellc", version, about = "Compiler and runtime for multi-robot production cells", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Print the cell's errors only, not its warnings (`cellc check` shows them all)
    #[arg(long, short, global = true)]
    quiet: bool,
    /// Derive the geometry afresh: neither read nor write the geometry cache (as
    /// `CELLC_NO_CACHE=1` does; the cache lives in `CELLC_CACHE_DIR`, else
    /// `$XDG_CACHE_HOME/cellc`, else `~/.cache/cellc`)
    #[arg(long, global = true)]
    no_cache: bool,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Train a scheduler where needed and run cycles under it: overall, average, min
    /// and max cycle time (the seed's Table 4) and the best cycle's schedule
    Run(commands::run::Args),
    /// Every scheduler side by side (the seed's Table 4), with the improvement over
    /// random and the gap to the optimum
    Compare(commands::compare::Args),
    /// The controller's evaluation of each allowed action: lower bound and greedy
    /// rollout estimate of the remaining cycle time
    Evaluate(commands::evaluate::Args),
    /// Type-check .cell files and report every problem found
    Check(commands::check::Args),
    /// Format .cell files in the canonical layout (in place; `-` reads standard input
    /// and writes standard output)
    Fmt(commands::fmt::Args),
    /// The language server, over standard input and output (for editors)
    Lsp(commands::lsp::Args),
    /// Explain a diagnostic code, e.g. `cellc explain E0303`
    Explain(commands::explain::Args),
    /// Print a generated, valid cell with geometry (for benchmarks and experiments)
    Gen(commands::generate::Args),
    /// Learn the cell's parameters from journals of `cellc serve`: per robot the
    /// interruption probability, repair time, work durations and move times, each with
    /// its 95 % interval and count, flagged where the interval excludes the cell's value
    Learn(commands::learn::Args),
    /// Show the checked and derived model: reach sets, move times, durations, conflicts
    Show(commands::show::Args),
    /// Draw the cell from above and from the side as SVG: robots, tasks, obstacles,
    /// tool paths and conflicting motions
    Plot(commands::plot::Args),
    /// Lower the cell to PRISM source (model and properties) for PRISM or Storm
    Prism(commands::prism::Args),
    /// Exact analysis by explicit state-space exploration (for small cells): states,
    /// transitions, deadlocks, optimal and random expected cycle time, collision probability
    Explore(commands::explore::Args),
    /// The optimal (or best found) schedule, with its cycle time, a proven lower bound
    /// and whether it is optimal; for stochastic cells the expected cycle time of the
    /// optimal (small cells) or re-planning policy
    Optimal(commands::optimal::Args),
    /// Check every property of the cell by statistical model checking (simulation of
    /// the runtime automaton): SPRT for `P >= p`, estimates with confidence intervals
    /// for `P =?` and `R =?`. Exit 1 when a bound is false or undecided, or `--check`
    /// saw an invariant violation
    Verify(commands::verify::Args),
    /// Merge the parts written by `cellc verify --paths A..B --json` into the report of
    /// the unsharded `cellc verify` (the same numbers, path for path); exit 3 when more
    /// paths are needed, with the `--paths` range to run next
    Merge(commands::merge::Args),
    /// The model at run time: run the cell under the shield, driven by events from a
    /// running cell (docs/PROTOCOL.md), on standard input and output or over TCP
    Serve(commands::serve::Args),
    /// The digital twin: play the cell in (scaled) real time against `cellc serve`,
    /// check independently that no conflicting motions overlap. Exit codes: 0 all
    /// cycles played; 1 a safety violation (or the executor disagrees with the plant);
    /// 2 a usage error, or the executor cannot be reached; 3 a stall (no progress
    /// within --timeout, or the executor gone) before the cycles were played
    Twin(commands::twin::Args),
    /// Connect `cellc serve` to real controllers (MQTT; docs/BRIDGES.md): the cell's
    /// connection to the executor on one side, the controllers' interface on the other,
    /// with reconnection, re-issued commands and no event lost
    Bridge(commands::bridge::Args),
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
    if cli.no_cache {
        // For the whole process: the language server and `serve` compile on threads
        // of their own.
        cellc::geometry::cache::disable();
    }
    let result = common::quiet_scope(cli.quiet, || dispatch(cli.command, stdout, stderr));
    let _ = stdout.flush();
    let _ = stderr.flush();
    result
}

fn dispatch(command: Command, stdout: &mut dyn Write, stderr: &mut dyn WriteColor) -> i32 {
    match command {
        Command::Run(a) => commands::run::run(&a, stdout, stderr),
        Command::Compare(a) => commands::compare::run(&a, stdout, stderr),
        Command::Evaluate(a) => commands::evaluate::run(&a, stdout, stderr),
        Command::Check(a) => commands::check::run(&a, stdout, stderr),
        Command::Fmt(a) => commands::fmt::run(&a, stdout, stderr),
        Command::Lsp(a) => commands::lsp::run(&a, stdout, stderr),
        Command::Explain(a) => commands::explain::run(&a, stdout, stderr),
        Command::Gen(a) => commands::generate::run(&a, stdout, stderr),
        Command::Learn(a) => commands::learn::run(&a, stdout, stderr),
        Command::Show(a) => commands::show::run(&a, stdout, stderr),
        Command::Plot(a) => commands::plot::run(&a, stdout, stderr),
        Command::Prism(a) => commands::prism::run(&a, stdout, stderr),
        Command::Explore(a) => commands::explore::run(&a, stdout, stderr),
        Command::Optimal(a) => commands::optimal::run(&a, stdout, stderr),
        Command::Verify(a) => commands::verify::run(&a, stdout, stderr),
        Command::Merge(a) => commands::merge::run(&a, stdout, stderr),
        Command::Serve(a) => commands::serve::run(&a, stdout, stderr),
        Command::Twin(a) => commands::twin::run(&a, stdout, stderr),
        Command::Bridge(a) => commands::bridge::run(&a, stdout, stderr),
    }
}
