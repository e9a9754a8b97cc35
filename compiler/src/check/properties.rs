//! The checker's phase over the properties: queries, path and state formulas with their
//! names resolved (E0101, E0102, E0107, E0307), probabilities (E0202) and time bounds
//! in ticks (E0201, W0604).

use super::checker::{Checker, Names};
use super::units;
use crate::diagnostics::{Code, Diagnostic, did_you_mean};
use crate::model::{Cmp, Path, Property, Query, Robot, StateExpr, TimeBound};
use crate::syntax::ast;
use crate::text::fmt_num;

impl<'a> Checker<'a, '_> {
    /// The properties whose queries check.
    pub(super) fn properties(
        &mut self,
        props: &[&'a ast::PropertyDecl],
        model_robots: &[Robot],
        names: &Names<'a>,
    ) -> Vec<Property> {
        let mut model_props = Vec::new();
        for p in props {
            let ctx = PropCtx {
                robots: model_robots,
                names,
            };
            if let Some(query) = self.query(&p.query, &ctx) {
                model_props.push(Property {
                    name: p.name.name.clone(),
                    span: p.name.span,
                    text: self.sources.snippet(p.query.span).to_string(),
                    query,
                });
            }
        }
        model_props
    }

    fn query(&mut self, q: &ast::Query, ctx: &PropCtx<'_>) -> Option<Query> {
        Some(match &q.kind {
            ast::QueryKind::ProbBound(cmp, n, path) => {
                let ok = units::require_probability(n.value, n.span, self.diags);
                let path = self.path(path, ctx);
                let cmp = match cmp {
                    ast::Cmp::Ge => Cmp::Ge,
                    ast::Cmp::Gt => Cmp::Gt,
                    ast::Cmp::Le => Cmp::Le,
                    ast::Cmp::Lt => Cmp::Lt,
                };
                if !ok {
                    return None;
                }
                Query::ProbBound(cmp, n.value, path?)
            }
            ast::QueryKind::Prob(path) => Query::Prob(self.path(path, ctx)?),
            ast::QueryKind::Reward(s) => Query::Reward(self.state(s, ctx)?),
        })
    }

    fn path(&mut self, p: &ast::Path, ctx: &PropCtx<'_>) -> Option<Path> {
        Some(match p {
            ast::Path::Eventually(bound, s) => {
                let b = bound.as_ref().map(|(n, u)| {
                    let dim = units::unit(u, self.diags);
                    match dim {
                        Some((units::Dim::Duration, f)) => {
                            let ticks = (n.value * f / self.tick_s + 1e-9)
                                .floor()
                                .clamp(0.0, u32::MAX as f64)
                                as u32;
                            if ticks == 0 && n.value > 0.0 {
                                self.diags.push(
                                    Diagnostic::new(
                                        Code::W0604,
                                        format!(
                                            "the time bound {} s is less than one {} s tick",
                                            fmt_num(n.value * f),
                                            fmt_num(self.tick_s)
                                        ),
                                    )
                                    .primary(n.span.to(u.span), "rounds down to 0 ticks")
                                    .note("the property then looks at the initial state only")
                                    .help("use a bound of at least one tick, or a finer `tick`"),
                                );
                            }
                            Some(TimeBound {
                                seconds: n.value * f,
                                ticks,
                            })
                        }
                        Some((d, _)) => {
                            self.diags.push(
                                Diagnostic::new(
                                    Code::E0201,
                                    format!("a time bound must be a duration, found {}", d.noun()),
                                )
                                .primary(u.span, "not a unit of time")
                                .help("write e.g. `F <= 30 s cycle_completed`"),
                            );
                            None
                        }
                        None => None,
                    }
                });
                let s = self.state(s, ctx);
                let b = match b {
                    Some(None) => return None,
                    Some(Some(b)) => Some(b),
                    None => None,
                };
                Path::Eventually(b, s?)
            }
            ast::Path::Globally(s) => Path::Globally(self.state(s, ctx)?),
            ast::Path::GloballyEventually(s) => Path::GloballyEventually(self.state(s, ctx)?),
            ast::Path::EventuallyGlobally(s) => Path::EventuallyGlobally(self.state(s, ctx)?),
            ast::Path::Until(a, b) => {
                let a = self.state(a, ctx);
                let b = self.state(b, ctx);
                Path::Until(a?, b?)
            }
            ast::Path::Next(s) => Path::Next(self.state(s, ctx)?),
        })
    }

    fn state(&mut self, s: &ast::State, ctx: &PropCtx<'_>) -> Option<StateExpr> {
        const ATOMS: &[&str] = &["cycle_completed", "collision"];
        const ROBOT_PREDICATES: &[&str] = &["interrupted", "idle", "busy"];
        const ALL: &[&str] = &[
            "cycle_completed",
            "collision",
            "done",
            "interrupted",
            "idle",
            "busy",
            "at",
        ];
        Some(match &s.kind {
            ast::StateKind::True => StateExpr::True,
            ast::StateKind::False => StateExpr::False,
            ast::StateKind::Atom(id) => match id.name.as_str() {
                "cycle_completed" => StateExpr::CycleCompleted,
                "collision" => StateExpr::Collision,
                name if ALL.contains(&name) => {
                    let arg = if name == "done" { "TASK" } else { "ROBOT" };
                    self.diags.push(
                        Diagnostic::new(Code::E0107, format!("`{name}` needs an argument"))
                            .primary(id.span, format!("write `{name}({arg})`")),
                    );
                    return None;
                }
                _ => {
                    let mut d =
                        Diagnostic::new(Code::E0107, format!("unknown predicate `{}`", id.name))
                            .primary(id.span, "not an atom of the property language");
                    d = match did_you_mean(&id.name, ATOMS.iter().copied()) {
                        Some(x) => d.help(format!("did you mean `{x}`?")),
                        None => d.help("the atoms are cycle_completed, collision, done(t), interrupted(R), idle(R), busy(R), at(R, loc)"),
                    };
                    if ctx.names.task_index.contains_key(id.name.as_str()) {
                        d = d.help(format!(
                            "to say the task is done, write `done({})`",
                            id.name
                        ));
                    }
                    self.diags.push(d);
                    return None;
                }
            },
            ast::StateKind::Call(f, a) => match f.name.as_str() {
                "done" => {
                    let t = ctx.names.resolve_task(a, self.diags);
                    StateExpr::Done(t?)
                }
                name if ROBOT_PREDICATES.contains(&name) => {
                    let r = self.resolve_robot(a, ctx.names)?;
                    match name {
                        "interrupted" => StateExpr::Interrupted(r),
                        "idle" => StateExpr::Idle(r),
                        _ => StateExpr::Busy(r),
                    }
                }
                _ => {
                    let mut d =
                        Diagnostic::new(Code::E0107, format!("unknown predicate `{}`", f.name))
                            .primary(f.span, "not a predicate of the property language");
                    d = match did_you_mean(&f.name, ["done", "interrupted", "idle", "busy"]) {
                        Some(x) => d.help(format!("did you mean `{x}`?")),
                        None => d.help("the predicates are done(TASK), interrupted(ROBOT), idle(ROBOT), busy(ROBOT), at(ROBOT, LOCATION)"),
                    };
                    self.diags.push(d);
                    return None;
                }
            },
            ast::StateKind::At(r, l) => {
                let r = self.resolve_robot(r, ctx.names)?;
                let loc = self.resolve_loc(l, r, ctx.robots, ctx.names, "`at` atom")?;
                StateExpr::At(r, loc)
            }
            ast::StateKind::Not(x) => StateExpr::Not(Box::new(self.state(x, ctx)?)),
            ast::StateKind::And(a, b) => {
                let a = self.state(a, ctx);
                let b = self.state(b, ctx);
                StateExpr::And(Box::new(a?), Box::new(b?))
            }
            ast::StateKind::Or(a, b) => {
                let a = self.state(a, ctx);
                let b = self.state(b, ctx);
                StateExpr::Or(Box::new(a?), Box::new(b?))
            }
        })
    }
}

/// What a property's names resolve against.
struct PropCtx<'c> {
    robots: &'c [Robot],
    names: &'c Names<'c>,
}
