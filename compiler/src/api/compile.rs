//! From a cell file to what the runtime runs, as values: the compiled program with its
//! warnings, or why there is none. Nothing here prints; the command line renders the
//! diagnostics and chooses the exit codes, Python raises them.

use std::path::Path;
use std::sync::Arc;

use cell_runtime::model::automaton::Automaton;
use cell_runtime::model::spec::CellSpec;
use cell_runtime::sched::Evaluator;

use crate::diagnostics::Diagnostic;
use crate::model::Cell;
use crate::pipeline;
use crate::source::Sources;

/// A cell compiled down to the runtime's spec.
pub struct Program {
    pub sources: Sources,
    pub cell: Cell,
    pub spec: CellSpec,
    /// The compile's warnings (a program with errors is a [`CompileError::Invalid`]).
    pub diagnostics: Vec<Diagnostic>,
}

/// Why a file gave no program.
pub enum CompileError {
    /// The file cannot be read, or an option is out of range: a usage problem.
    Usage(String),
    /// The cell has errors: every diagnostic of the compile, with the sources that
    /// render them.
    Invalid {
        sources: Sources,
        diagnostics: Vec<Diagnostic>,
    },
    /// The file is valid but declares no cell to run (a library, or nothing): the
    /// message, and the compile's warnings.
    NoCell {
        sources: Sources,
        diagnostics: Vec<Diagnostic>,
        message: String,
    },
}

/// Check an `--interrupt` override: a probability.
pub fn check_interrupt(interrupt: Option<f64>) -> Result<(), String> {
    match interrupt {
        Some(p) if !(0.0..=1.0).contains(&p) => Err(format!(
            "--interrupt must be a probability in [0, 1], not {p}"
        )),
        _ => Ok(()),
    }
}

/// Compile the cell file `path` through check and geometry to the runtime's spec, every
/// robot's interruption probability set to `interrupt` when given.
pub fn compile_file(path: &Path, interrupt: Option<f64>) -> Result<Program, CompileError> {
    check_interrupt(interrupt).map_err(CompileError::Usage)?;
    let mut sources = Sources::new();
    let id = pipeline::load(&mut sources, path).map_err(CompileError::Usage)?;
    let compiled = pipeline::compile(&mut sources, id);
    finish(sources, compiled, interrupt, &path.display().to_string())
}

/// [`compile_file`] for text that is not on disk, named `name` in diagnostics.
pub fn compile_text(
    name: &str,
    text: &str,
    interrupt: Option<f64>,
) -> Result<Program, CompileError> {
    check_interrupt(interrupt).map_err(CompileError::Usage)?;
    let mut sources = Sources::new();
    let compiled = pipeline::compile_text(&mut sources, name, text);
    finish(sources, compiled, interrupt, name)
}

fn finish(
    sources: Sources,
    compiled: pipeline::Compiled,
    interrupt: Option<f64>,
    name: &str,
) -> Result<Program, CompileError> {
    if compiled.diagnostics.iter().any(Diagnostic::is_error) {
        return Err(CompileError::Invalid {
            sources,
            diagnostics: compiled.diagnostics,
        });
    }
    let (Some(cell), Some(layout)) = (compiled.cell, compiled.layout) else {
        return Err(CompileError::NoCell {
            sources,
            diagnostics: compiled.diagnostics,
            message: format!(
                "`{name}` holds no cell to run (it is a library, or declares nothing)"
            ),
        });
    };
    let mut spec = crate::lower::automaton::spec(&cell, &layout);
    if let Some(p) = interrupt {
        spec.set_interrupt(p);
    }
    Ok(Program {
        sources,
        cell,
        spec,
        diagnostics: compiled.diagnostics,
    })
}

/// Why a compiled cell cannot run: the message, and what to do about it.
#[derive(Clone, Debug)]
pub struct NotRunnable {
    pub message: String,
    pub help: Option<String>,
}

/// The runtime automaton of a compiled cell (the checker accepts a cell without
/// robots, with a warning, but its tasks can never be done).
pub fn automaton(spec: &CellSpec) -> Result<Automaton, NotRunnable> {
    Automaton::new(spec).map_err(|e| NotRunnable {
        message: format!("cell `{}` cannot run: {}", spec.name, e.0),
        help: None,
    })
}

/// [`automaton`] for the work that runs cycles (run, compare, optimal, verify): first
/// refused, with the reason, when a cheap structural analysis proves that no cycle can
/// complete ([`CellSpec::never_done`]), instead of simulating or searching for
/// nothing. `interrupt_given`: the probabilities came from an `--interrupt` override.
pub fn runnable(spec: &CellSpec, interrupt_given: bool) -> Result<Automaton, NotRunnable> {
    let never = spec.never_done();
    if let Some(&t) = never.first() {
        let robots: Vec<&str> = spec
            .robots
            .iter()
            .filter(|r| r.reach.contains(&t))
            .map(|r| r.name.as_str())
            .collect();
        let who = match robots.as_slice() {
            [one] => format!("{one}, which is"),
            many => format!("{}, each", many.join(" and ")),
        };
        let more = match never.len() {
            1 => String::new(),
            n => format!(
                "; neither can {} of the cell's {}",
                crate::text::count(n as u64 - 1, "other task"),
                spec.tasks.len()
            ),
        };
        let help = if interrupt_given {
            "`--interrupt` sets every robot's probability: use one below 1"
        } else {
            "give one of those robots an `interrupt` below 1"
        };
        return Err(NotRunnable {
            message: format!(
                "no cycle of cell `{}` can complete: task `{}` is reached only by {who} interrupted on every arrival (interrupt 1), so it is never done{more}",
                spec.name, spec.tasks[t].name,
            ),
            help: Some(help.into()),
        });
    }
    automaton(spec)
}

impl CompileError {
    /// The error as plain text: the message, or every diagnostic rendered.
    pub fn render(&self) -> String {
        match self {
            CompileError::Usage(msg) => msg.clone(),
            CompileError::Invalid {
                sources,
                diagnostics,
            } => crate::diagnostics::render_plain(sources, diagnostics),
            CompileError::NoCell { message, .. } => message.clone(),
        }
    }
}

/// Compile the cell file `path` and make its runnable automaton and the controllers'
/// evaluator, as every command that runs cycles starts; errors as plain text.
pub fn prepare(
    path: &Path,
    interrupt: Option<f64>,
) -> Result<(Arc<Automaton>, Arc<Evaluator>), String> {
    let program = compile_file(path, interrupt).map_err(|e| e.render())?;
    let aut = runnable(&program.spec, interrupt.is_some()).map_err(|e| e.message)?;
    let ev = Arc::new(Evaluator::new(&aut));
    Ok((Arc::new(aut), ev))
}
