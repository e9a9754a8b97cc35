//! What a reload of the running cell needs (the file read again, its scheduler built),
//! done off the executor's thread over TCP, and the `reload` line that asks for it.

use std::sync::Arc;

/// What a reload needs: the cell file, read again, and how its scheduler is built.
#[derive(Clone)]
pub(crate) struct ReloadCtx {
    pub(crate) path: std::path::PathBuf,
    pub(crate) scheduler: String,
    pub(crate) episodes: Option<u64>,
    pub(crate) seed: u64,
    pub(crate) interrupt: Option<f64>,
    pub(crate) learn: Option<crate::commands::learning::LearnOptions>,
}

/// A reload's file compiled and checked, and its scheduler built.
pub(crate) struct Compiled {
    pub(crate) aut: Arc<cell_runtime::model::automaton::Automaton>,
    pub(crate) ev: Arc<cell_runtime::sched::Evaluator>,
    pub(crate) sched: Box<dyn cellc::api::schedulers::Deployable>,
    /// The digest of the file's text ([`cellc::pipeline::source_digest`]).
    pub(crate) digest: String,
}

/// Read and compile the cell file of `c` and build its scheduler: the part of a reload
/// that may take seconds (geometry, training), done off the executor's thread over
/// TCP. `Err`: why the file cannot replace the running cell.
pub(crate) fn compile_reload(c: &ReloadCtx) -> Result<Compiled, String> {
    let mut diag = codespan_reporting::term::termcolor::NoColor::new(Vec::new());
    let mut digest = String::new();
    let compiled = crate::common::compile_spec(&c.path, c.interrupt, &mut diag)
        .map_err(|_| ())
        .and_then(|(sources, _, spec)| {
            digest = cellc::pipeline::source_digest(&sources);
            crate::common::runnable_automaton(&spec, c.interrupt, &mut diag).map_err(|_| ())
        });
    let text = String::from_utf8_lossy(diag.get_ref()).trim().to_string();
    let aut = match compiled {
        Ok(a) => Arc::new(a),
        Err(()) => {
            return Err(format!(
                "`{}` does not check clean:\n{text}",
                c.path.display()
            ));
        }
    };
    let ev = Arc::new(cell_runtime::sched::Evaluator::new(&aut));
    let built = cellc::api::schedulers::build(
        &c.scheduler,
        &aut,
        &ev,
        c.episodes,
        c.seed,
        &crate::progress::Terminal,
    )?;
    Ok(Compiled {
        aut,
        ev,
        sched: built.sched,
        digest,
    })
}

/// A `{"type":"reload"}` line (the cell file is read again).
pub(crate) fn is_reload(line: &str) -> bool {
    serde_json::from_str::<serde_json::Value>(line)
        .ok()
        .is_some_and(|v| v.get("type").and_then(serde_json::Value::as_str) == Some("reload"))
}
