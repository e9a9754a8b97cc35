//! The checker's phase over the tasks' own fields: the position (by `at` or `pos`,
//! E0109), the duration, and the dependencies (`after`, names resolved).

use std::collections::BTreeSet;

use super::checker::{Checker, Names};
use super::fields::{self, FieldVal};
use crate::diagnostics::{Code, Diagnostic};
use crate::model::TaskId;
use crate::source::Span;
use crate::syntax::ast;

/// A task's own fields, evaluated.
pub(super) struct TaskInfo {
    pub(super) pos: Option<[f64; 3]>,
    pub(super) pos_span: Option<Span>,
    pub(super) normal: [f64; 3],
    pub(super) duration: Option<(f64, Span)>,
    pub(super) duration_set: bool,
    pub(super) after: Vec<(TaskId, Span)>,
}

impl<'a> Checker<'a, '_> {
    /// The fields of every task (dependencies resolved, each once).
    pub(super) fn task_fields(
        &mut self,
        tasks: &[&'a ast::TaskDecl],
        names: &Names<'a>,
    ) -> Vec<TaskInfo> {
        let mut tinfo = Vec::new();
        for t in tasks {
            let what = format!("task `{}`", t.name.name);
            let f = fields::eval(&t.fields, &what, fields::TASK, self.diags);
            let mut pos = None;
            let mut pos_span = None;
            if let Some(at) = &t.at {
                pos =
                    fields::eval_value(at, "at", fields::Ty::Position, self.diags).and_then(|v| {
                        match v {
                            fields::Val::Vec3(p) => Some(p),
                            _ => None,
                        }
                    });
                pos_span = Some(at.span);
                if let Some(p) = f.get("pos") {
                    self.diags.push(
                        Diagnostic::new(
                            Code::E0109,
                            format!("the position of {what} is given twice"),
                        )
                        .primary(p.span, "`pos` set here")
                        .secondary(at.span, "already given by `at` here")
                        .help("keep one of them"),
                    );
                }
            } else if let Some(p) = f.get("pos") {
                pos = p.vec3();
                pos_span = Some(p.span);
            }
            let duration = f.get("duration").and_then(|d| d.num().map(|x| (x, d.span)));
            let duration_set = f.contains_key("duration");
            let mut after = Vec::new();
            if let Some(set) = f.get("after").and_then(FieldVal::set) {
                let mut seen = BTreeSet::new();
                for dep in set {
                    if let Some(d) = names.resolve_task(dep, self.diags) {
                        if seen.insert(d) {
                            after.push((d, dep.span));
                        }
                    }
                }
            }
            let normal = f
                .get("normal")
                .and_then(FieldVal::vec3)
                .unwrap_or([0.0, 0.0, -1.0]);
            tinfo.push(TaskInfo {
                pos,
                pos_span,
                normal,
                duration,
                duration_set,
                after,
            });
        }
        tinfo
    }
}
