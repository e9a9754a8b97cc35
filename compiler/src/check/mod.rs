//! Name resolution and checking: from syntax trees to the checked [`Cell`].
//!
//! The checker reports everything it can in one run and never stops at the first
//! problem; where a value is invalid it is left out quietly so that no follow-up
//! diagnostic claims it is missing. When any file has syntax errors, only those are
//! reported (a tree rebuilt after error recovery would give misleading follow-ups).
//!
//! The checker runs in phases, a file each, in this order: `declarations.rs` (library
//! kinds, the cell's items, its own fields), `tasks.rs` (the tasks' fields), `robots.rs`
//! (kinds merged, reach sets, times in ticks), `durations.rs` (every task reached, its
//! durations), `dependencies.rs`, `moves.rs` (moves, move times, conflicts), the
//! obstacles (in `declarations.rs`) and `properties.rs`; `checker.rs` holds what they
//! share. No phase uses this module, and nothing here uses a later stage (geometry,
//! lowering, the pipeline).

mod checker;
mod declarations;
mod dependencies;
mod durations;
pub mod fields;
pub mod load;
mod models;
mod moves;
mod properties;
mod robots;
mod tasks;
pub mod units;

use crate::diagnostics::{Code, Diagnostic, has_errors, sort};
use crate::model::{Cell, TaskId};
use crate::source::{FileId, Origin, Sources, Span};
use crate::syntax::ast;
use checker::{Checker, Names};
use declarations::collect_kinds;

/// The result of checking one file: the cell (when the file holds one and no error was
/// found) and every diagnostic, sorted by position.
pub struct Checked {
    pub cell: Option<Cell>,
    pub diagnostics: Vec<Diagnostic>,
}

/// Check the file `main`, already added to `sources`, with all its imports.
pub fn check(sources: &mut Sources, main: FileId) -> Checked {
    check_keeping_trees(sources, main).0
}

/// [`check`], also returning the syntax trees of every file loaded (the IDE queries
/// walk them; a file with syntax errors has its tree as rebuilt by error recovery).
pub fn check_keeping_trees(sources: &mut Sources, main: FileId) -> (Checked, load::Loaded) {
    let mut diags = Vec::new();
    let loaded = load::load(sources, main, &mut diags);
    let mut cell = None;
    if !loaded.syntax_errors {
        let kinds = collect_kinds(&loaded, &mut diags);
        if let Some(ast::File {
            body: ast::Body::Kinds(ks),
            ..
        }) = loaded.get(main)
        {
            if ks.is_empty() {
                let span = Span::new(main, 0, 0);
                diags.push(
                    Diagnostic::new(Code::W0603, "the file declares nothing")
                        .primary(span, "no cell and no kind in this file")
                        .help("declare `cell NAME { … }`, or kinds for a library"),
                );
            }
        }
        if let Some(ast::File {
            body: ast::Body::Cell(c),
            ..
        }) = loaded.get(main)
        {
            cell = Checker::new(sources, &mut diags, kinds).cell(c);
        }
    }
    sort(&mut diags);
    if has_errors(&diags) {
        cell = None;
    }
    (
        Checked {
            cell,
            diagnostics: diags,
        },
        loaded,
    )
}

/// Check source text that is not on disk (tests, generated cells); imports resolve
/// against the current directory.
pub fn check_text(sources: &mut Sources, name: &str, text: &str) -> Checked {
    let id = sources.add(name, text, Origin::Memory);
    check(sources, id)
}

impl<'a> Checker<'a, '_> {
    /// The checked model of one cell, phase by phase (the phases report in this order,
    /// which is the order of diagnostics at one place after sorting).
    fn cell(mut self, c: &'a ast::CellDecl) -> Option<Cell> {
        let items = self.items(c);
        let clearance_m = self.cell_fields(c, &items.cell_fields);
        let names = Names::new(&items.tasks, &items.robots);
        let tinfo = self.task_fields(&items.tasks, &names);
        // Obstacles before robots: a URDF robot's reach set is derived against them.
        let model_obstacles = self.obstacles(&items.obstacles);
        self.world = crate::kinematics::world::World::new(
            model_obstacles
                .iter()
                .map(|o| (o.center, o.size, o.mesh.as_ref().map(|m| &m.mesh))),
        );
        self.clearance_m = clearance_m;
        let robots = self.robots(&items.robots, &items.tasks, &tinfo, &names);
        let model_tasks = self.tasks(&items.tasks, &tinfo, &robots, &items.robots, &names);
        self.nothing_to_schedule(c, robots.model.is_empty(), model_tasks.is_empty());
        let edges: Vec<Vec<(TaskId, Span)>> = tinfo.iter().map(|t| t.after.clone()).collect();
        let topo_order = self.dependencies(&items.tasks, &edges);
        let model_moves = self.moves(&items.moves, &robots.model, &names);
        self.move_times(
            &robots.model,
            &model_moves,
            &items.robots,
            &names.tasks,
            &robots.kind_unknown,
        );
        let model_conflicts = self.conflicts(&items.conflicts, &robots.model, &names);
        let model_props = self.properties(&items.props, &robots.model, &names);
        Some(Cell {
            name: c.name.name.clone(),
            file: c.span.file,
            span: c.name.span,
            tick_s: self.tick_s,
            clearance_m,
            robots: robots.model,
            tasks: model_tasks,
            obstacles: model_obstacles,
            conflicts: model_conflicts,
            moves: model_moves,
            properties: model_props,
            topo_order,
        })
    }
}
