//! Sharded verification: `cellc verify --paths A..B --json` writes the partial
//! statistics of paths `A..B` of every property, and `cellc merge PARTS... --json`
//! combines parts into exactly the report of the unsharded `cellc verify --json`
//! (everything but the measured `seconds`, which become the sum of the parts').
//!
//! Path `i` always uses stream `i` of the seed, so a path is the same path in whichever
//! process it was simulated. What a part keeps depends on the method:
//! - an estimate (`ci`, `apmc`, `R=?`) uses a fixed number of paths, `0..needed`; a part
//!   keeps the exact integer sufficient statistics of its paths ([`Moments`]: count,
//!   sum, sum of squares), which add up to those of the whole range, and the estimate is
//!   computed from them by the same function as the unsharded run;
//! - the SPRT decides after a number of paths nobody knows in advance, and its decision
//!   depends on the order of the outcomes; a part keeps each path's outcome and length
//!   (a character and a number per path), and the merge feeds them to the test
//!   ([`Sprt`]) in path order, stopping where the unsharded run stops. The parts must
//!   then cover `0..N` for an `N` past the stopping sample; if they do not, the merge
//!   says from which path on more is needed.
//!
//! The same functions serve the Python package's `cellc.distributed.verify`, which
//! runs the parts as Ray tasks (the SPRT in rounds until it decides).

use std::ops::Range;

use cell_runtime::model::automaton::Automaton;
use cell_runtime::sim::Scheduler;
use cell_runtime::sim::smc::{self, Comparison, Moments, SmcError, SmcOptions, Sprt};
use serde::{Deserialize, Serialize};

use super::verify::{
    Check, Method, PathRec, PropertyReport, Stats, VerifyOptions, number, simulate,
};
use crate::lower::props::RtQuery;
use crate::model::Cell;

/// The format tag of a part's JSON.
pub const FORMAT: &str = "cellc-verify-part/1";

/// The partial statistics of one run of `cellc verify --paths A..B`.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct Part {
    pub format: String,
    pub cell: String,
    /// The cell's structure digest: parts of different cells are refused.
    pub digest: String,
    /// Seconds per tick (rewards are kept in ticks).
    pub tick_s: f64,
    pub options: VerifyOptions,
    /// The path range asked for.
    pub paths: [u64; 2],
    pub properties: Vec<PartProperty>,
}

/// One property's part.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
pub struct PartProperty {
    pub name: String,
    pub query: String,
    /// `sprt`, `ci` or `apmc`.
    pub method: String,
    /// `bound` (`P ⋈ p`), `prob` (`P=?`) or `reward` (`R=?`).
    pub kind: String,
    /// `P ⋈ p`: the comparison and the bound.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bound: Option<(String, f64)>,
    /// An estimate: the paths it needs in all (`0..needed`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub needed: Option<u64>,
    /// The paths this part simulated.
    pub paths: [u64; 2],
    /// An estimate: the moments of the decided paths (0/1, or ticks for `R=?`).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        with = "moments_serde"
    )]
    pub moments: Option<Moments>,
    /// An estimate: paths cut off before the property was decided.
    #[serde(default)]
    pub undecided: u64,
    /// An estimate: the statistics of the part's paths.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stats: Option<Stats>,
    /// The SPRT: one character per path: `1` success, `0` failure, `c` undecided and
    /// cut off, `u` undecided otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcomes: Option<String>,
    /// The SPRT: each path's length in actions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps: Option<Vec<u64>>,
    /// The SPRT: `(path, count, first)` of each path the monitor saw violations on.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub violations: Vec<(u64, u64, String)>,
    /// Checking-pass time of this part.
    pub seconds: f64,
    /// A parameter error (nothing was simulated).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

#[derive(Default)]
struct EstimateAcc {
    moments: Moments,
    undecided: u64,
    stats: Stats,
}

#[derive(Default)]
struct SprtAcc {
    outcomes: String,
    steps: Vec<u64>,
    violations: Vec<(u64, u64, String)>,
}

fn cmp_name(c: Comparison) -> &'static str {
    match c {
        Comparison::Ge => ">=",
        Comparison::Gt => ">",
        Comparison::Le => "<=",
        Comparison::Lt => "<",
    }
}

fn comparison(c: &str) -> Comparison {
    match c {
        ">=" => Comparison::Ge,
        ">" => Comparison::Gt,
        "<=" => Comparison::Le,
        _ => Comparison::Lt,
    }
}

fn cmp_holds(c: &str, value: f64, bound: f64) -> bool {
    match c {
        ">=" => value >= bound,
        ">" => value > bound,
        "<=" => value <= bound,
        _ => value < bound,
    }
}

/// The partial statistics of paths `range` of one property, sampled under `sched`.
pub fn part_property<S: Scheduler + Clone + Send + Sync>(
    aut: &Automaton,
    sched: &S,
    name: &str,
    text: &str,
    q: &RtQuery,
    o: &VerifyOptions,
    range: Range<u64>,
) -> PartProperty {
    let mut p = PartProperty {
        name: name.to_string(),
        query: text.to_string(),
        method: "sprt".into(),
        kind: String::new(),
        bound: None,
        needed: None,
        paths: [range.start, range.start],
        moments: None,
        undecided: 0,
        stats: None,
        outcomes: None,
        steps: None,
        violations: Vec::new(),
        seconds: 0.0,
        error: None,
    };
    let check = Check::of(q);
    let method = match q {
        RtQuery::Bound(c, b, _) => {
            p.kind = "bound".into();
            p.bound = Some((cmp_name(*c).to_string(), *b));
            o.method.unwrap_or(Method::Sprt)
        }
        RtQuery::Prob(_) => {
            p.kind = "prob".into();
            if o.method == Some(Method::Ci) {
                Method::Ci
            } else {
                Method::Apmc
            }
        }
        RtQuery::Reward(_) => {
            p.kind = "reward".into();
            Method::Ci
        }
    };
    p.method = method.name().to_string();
    let t0 = std::time::Instant::now();
    if method == Method::Sprt {
        if let RtQuery::Bound(c, b, _) = q
            && let Err(e) = Sprt::new(*c, *b, &o.sprt_params())
        {
            p.error = Some(e.to_string());
            return p;
        }
        let range = range.start..range.end.min(SmcOptions::default().max_samples);
        p.paths = [range.start, range.end.max(range.start)];
        let chunks = simulate(aut, sched, &check, range, o, |acc: &mut SprtAcc, i, r| {
            acc.outcomes.push(match (r.value, r.cut_off) {
                (Some(1), _) => '1',
                (Some(_), _) => '0',
                (None, true) => 'c',
                (None, false) => 'u',
            });
            acc.steps.push(r.steps);
            if r.violations > 0 {
                acc.violations
                    .push((i, r.violations, r.first_violation.unwrap_or_default()));
            }
        });
        let (mut out, mut steps, mut viol) = (String::new(), Vec::new(), Vec::new());
        for c in chunks {
            out.push_str(&c.outcomes);
            steps.extend(c.steps);
            viol.extend(c.violations);
        }
        p.outcomes = Some(out);
        p.steps = Some(steps);
        p.violations = viol;
    } else {
        let needed = match smc::apmc_samples(o.width, o.confidence) {
            Ok(n) => n,
            Err(e) => {
                p.error = Some(e.to_string());
                return p;
            }
        };
        p.needed = Some(needed);
        let range = range.start.min(needed)..range.end.min(needed);
        p.paths = [range.start, range.end.max(range.start)];
        let chunks = simulate(
            aut,
            sched,
            &check,
            range,
            o,
            |acc: &mut EstimateAcc, _, r| {
                match r.value {
                    Some(v) => acc.moments.add(v),
                    None => acc.undecided += 1,
                }
                acc.stats.push(&r);
            },
        );
        let mut all = EstimateAcc::default();
        for c in chunks {
            all.moments.merge(&c.moments);
            all.undecided += c.undecided;
            all.stats.merge(&c.stats);
        }
        p.moments = Some(all.moments);
        p.undecided = all.undecided;
        p.stats = Some(all.stats);
    }
    p.seconds = t0.elapsed().as_secs_f64();
    p
}

/// The parts of one property, in path order, merged.
fn merge_property(parts: &[&PartProperty]) -> Result<PartProperty, String> {
    let mut m = parts[0].clone();
    for p in &parts[1..] {
        if p.name != m.name
            || p.query != m.query
            || p.kind != m.kind
            || p.method != m.method
            || p.bound != m.bound
        {
            return Err(format!("the parts disagree on property `{}`", m.name));
        }
        if p.paths[0] != m.paths[1] {
            if p.paths[0] > m.paths[1] {
                return Err(format!(
                    "property `{}`: paths {}..{} are in no part",
                    m.name, m.paths[1], p.paths[0]
                ));
            }
            return Err(format!(
                "property `{}`: paths {}..{} are in two parts",
                m.name,
                p.paths[0],
                m.paths[1].min(p.paths[1])
            ));
        }
        m.paths[1] = p.paths[1];
        m.seconds += p.seconds;
        if m.error.is_none() {
            m.error.clone_from(&p.error);
        }
        m.undecided += p.undecided;
        if let (Some(a), Some(b)) = (m.moments.as_mut(), p.moments.as_ref()) {
            a.merge(b);
        }
        if let (Some(a), Some(b)) = (m.stats.as_mut(), p.stats.as_ref()) {
            a.merge(b);
        }
        if let (Some(a), Some(b)) = (m.outcomes.as_mut(), p.outcomes.as_ref()) {
            a.push_str(b);
        }
        if let (Some(a), Some(b)) = (m.steps.as_mut(), p.steps.as_ref()) {
            a.extend_from_slice(b);
        }
        m.violations.extend(p.violations.iter().cloned());
    }
    Ok(m)
}

/// The outcome of a merge of one property.
#[derive(Clone, Debug)]
pub enum Merged {
    /// The report `cellc verify` gives.
    Done(Box<PropertyReport>),
    /// More paths are needed, from `from` on: an estimate lacks paths `from..needed`
    /// (`needed` is the count its width and confidence ask for, and `suggested` is
    /// exactly what it lacks); the SPRT (`needed` is `None`) has not decided on the
    /// paths so far, and `suggested` is a good next round.
    More {
        from: u64,
        suggested: u64,
        needed: Option<u64>,
    },
}

impl Merge {
    /// The paths to simulate next when some property needs more: from the first path
    /// any property lacks to the last any asks for; `None` when every property is done.
    pub fn next_paths(&self) -> Option<(u64, u64)> {
        self.properties
            .iter()
            .filter_map(|p| match p {
                Merged::More {
                    from, suggested, ..
                } => Some((*from, from + suggested.max(&1))),
                Merged::Done(_) => None,
            })
            .reduce(|(a, b), (c, d)| (a.min(c), b.max(d)))
    }
}

/// The report of one property from its merged part (which must start at path 0).
pub fn finish_property(p: &PartProperty, o: &VerifyOptions, tick_s: f64) -> Result<Merged, String> {
    if p.paths[0] != 0 {
        return Err(format!(
            "property `{}`: paths 0..{} are in no part",
            p.name, p.paths[0]
        ));
    }
    let mut rep = PropertyReport::new(
        &p.name,
        &p.query,
        Method::from_name(&p.method).map_or("sprt", Method::name),
    );
    rep.seconds = p.seconds;
    let stats = if let Some(e) = &p.error {
        rep.error = Some(e.clone());
        rep.failed = true;
        Stats::default()
    } else if let (Some(out), Some(steps)) = (&p.outcomes, &p.steps) {
        let (cmp, bound) = match &p.bound {
            Some((c, b)) => (comparison(c), *b),
            None => {
                return Err(format!(
                    "property `{}`: an SPRT part without a bound",
                    p.name
                ));
            }
        };
        let mut test = Sprt::new(cmp, bound, &o.sprt_params()).map_err(|e| e.to_string())?;
        let max = SmcOptions::default().max_samples;
        let mut n = None;
        for (i, c) in out.chars().enumerate() {
            let i = i as u64;
            match c {
                '1' | '0' => {
                    if let Some(r) = test.feed(c == '1') {
                        rep.result = serde_json::Value::Bool(r.holds);
                        rep.failed = !r.holds;
                        rep.confidence = if r.holds { 1.0 - o.beta } else { 1.0 - o.alpha };
                        n = Some(r.samples);
                        break;
                    }
                    if i + 1 == max {
                        rep.error = Some(SmcError::NoDecision { samples: max }.to_string());
                        rep.failed = true;
                        n = Some(max);
                        break;
                    }
                }
                _ => {
                    rep.error = Some(
                        SmcError::Undecided {
                            paths: 1,
                            of: i + 1,
                        }
                        .to_string(),
                    );
                    rep.failed = true;
                    n = Some(i + 1);
                    break;
                }
            }
        }
        let Some(n) = n else {
            return Ok(Merged::More {
                from: p.paths[1],
                suggested: test.next_batch(),
                needed: None,
            });
        };
        let mut st = Stats::default();
        let mut viol = p.violations.iter().peekable();
        for (i, (&s, c)) in steps.iter().zip(out.chars()).take(n as usize).enumerate() {
            let mut v = (0, None);
            while let Some((j, k, first)) = viol.peek() {
                if *j > i as u64 {
                    break;
                }
                if *j == i as u64 {
                    v = (*k, Some(first.clone()));
                }
                viol.next();
            }
            st.push(&PathRec {
                value: None,
                steps: s,
                cut_off: c == 'c',
                violations: v.0,
                first_violation: v.1,
            });
        }
        st
    } else {
        let needed = p.needed.unwrap_or(0);
        if p.paths[1] < needed {
            return Ok(Merged::More {
                from: p.paths[1],
                suggested: needed - p.paths[1],
                needed: Some(needed),
            });
        }
        let m = p.moments.unwrap_or_default();
        let e = if p.undecided > 0 {
            rep.error = Some(
                SmcError::Undecided {
                    paths: p.undecided,
                    of: needed,
                }
                .to_string(),
            );
            rep.failed = true;
            None
        } else if p.kind == "reward" {
            Some(m.estimate(tick_s, o.confidence))
        } else if p.method == "ci" {
            Some(smc::ci_estimate(m.sum as u64, m.n, o.confidence))
        } else {
            Some(smc::apmc_estimate(m.sum as u64, m.n, o.width, o.confidence))
        };
        if let Some(e) = e {
            rep.confidence = e.confidence;
            if let Some((c, b)) = &p.bound {
                let holds = cmp_holds(c, e.mean, *b);
                rep.result = serde_json::Value::Bool(holds);
                rep.failed = !holds;
                rep.interval = Some([e.lo, e.hi]);
            } else {
                rep.result = number(e.mean);
                rep.interval = e.mean.is_finite().then_some([e.lo, e.hi]);
            }
        }
        p.stats.clone().unwrap_or_default()
    };
    rep.set_paths(stats, o.check);
    Ok(Merged::Done(Box::new(rep)))
}

/// The part of paths `range` of the given properties of `cell` (all of them when
/// `only` is `None`), sampled under `sched`.
pub fn part<S: Scheduler + Clone + Send + Sync>(
    aut: &Automaton,
    sched: &S,
    cell: &Cell,
    o: &VerifyOptions,
    range: Range<u64>,
    only: Option<&[usize]>,
) -> Part {
    let spec = aut.spec();
    let properties = cell
        .properties
        .iter()
        .enumerate()
        .filter(|(i, _)| only.is_none_or(|o| o.contains(i)))
        .map(|(_, p)| {
            let q = crate::lower::props::query(spec, &p.query);
            part_property(aut, sched, &p.name, &p.text, &q, o, range.clone())
        })
        .collect();
    Part {
        format: FORMAT.to_string(),
        cell: cell.name.clone(),
        digest: spec.structure_digest(),
        tick_s: spec.tick_s,
        options: o.clone(),
        paths: [range.start, range.end],
        properties,
    }
}

/// The merge of several parts of one verification.
#[derive(Clone, Debug)]
pub struct Merge {
    pub cell: String,
    pub options: VerifyOptions,
    /// Per property, in the order of the parts.
    pub properties: Vec<Merged>,
}

/// Merge parts (in any order) of one verification: same cell, same options, path
/// ranges that tile `0..N` without overlap.
pub fn merge(parts: &[Part]) -> Result<Merge, String> {
    let Some(first) = parts.first() else {
        return Err("no parts to merge".into());
    };
    for p in parts {
        if p.format != FORMAT {
            return Err(format!("a part in format `{}`, not `{FORMAT}`", p.format));
        }
        if p.cell != first.cell || p.digest != first.digest || p.tick_s != first.tick_s {
            return Err(format!(
                "parts of different cells (`{}` and `{}`)",
                first.cell, p.cell
            ));
        }
        if p.options != first.options {
            return Err(format!(
                "parts of cell `{}` were simulated with different options (seed, method, widths, --max-path, --check, --interrupt, --scheduler or --episodes)",
                p.cell
            ));
        }
        if p.properties.len() != first.properties.len() {
            return Err("the parts check different properties".into());
        }
    }
    let o = first.options.clone();
    let mut properties = Vec::new();
    for i in 0..first.properties.len() {
        let mut ps: Vec<&PartProperty> = parts.iter().map(|p| &p.properties[i]).collect();
        ps.sort_by_key(|p| (p.paths[0], p.paths[1]));
        // Empty ranges (an estimate's paths past those it needs) add nothing.
        let keep: Vec<&PartProperty> = ps
            .iter()
            .copied()
            .filter(|p| p.paths[0] < p.paths[1] || p.error.is_some())
            .collect();
        let ps = if keep.is_empty() { vec![ps[0]] } else { keep };
        let m = merge_property(&ps)?;
        properties.push(finish_property(&m, &o, first.tick_s)?);
    }
    Ok(Merge {
        cell: first.cell.clone(),
        options: o,
        properties,
    })
}

/// [`Moments`] as JSON (the runtime has no serde): the 128-bit sums as decimal strings,
/// which every JSON reader keeps exact.
mod moments_serde {
    use cell_runtime::sim::smc::Moments;
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    #[derive(Serialize, Deserialize)]
    struct M {
        n: u64,
        sum: String,
        sum_sq: String,
        infinite: u64,
    }

    pub fn serialize<S: Serializer>(m: &Option<Moments>, s: S) -> Result<S::Ok, S::Error> {
        m.map(|m| M {
            n: m.n,
            sum: m.sum.to_string(),
            sum_sq: m.sum_sq.to_string(),
            infinite: m.infinite,
        })
        .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Moments>, D::Error> {
        let m: Option<M> = Option::deserialize(d)?;
        m.map(|m| {
            let num = |x: &str| x.parse::<u128>().map_err(serde::de::Error::custom);
            Ok(Moments {
                n: m.n,
                sum: num(&m.sum)?,
                sum_sq: num(&m.sum_sq)?,
                infinite: m.infinite,
            })
        })
        .transpose()
    }
}
