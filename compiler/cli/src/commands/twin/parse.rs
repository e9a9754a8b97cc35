//! The arguments of `cellc twin` that need parsing: `--faults` and
//! `--interrupt-change`.

use cell_runtime::twin::truth::{Faults, InterruptChange};

/// Parse `--faults`: comma-separated `drop=N`, `dup=P`, `delay=P`, `reject=P`,
/// `malformed=P`, or `all` (drop=25, each probability 0.05).
pub(crate) fn parse_faults(s: &str) -> Result<Faults, String> {
    let mut f = Faults::default();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        if part == "all" {
            f = Faults {
                drop_every: Some(25),
                dup: 0.05,
                delay: 0.05,
                reject: 0.05,
                malformed: 0.05,
            };
            continue;
        }
        let Some((k, v)) = part.split_once('=') else {
            return Err(format!("fault `{part}` is not NAME=VALUE (or `all`)"));
        };
        let p = || -> Result<f64, String> {
            match v.parse::<f64>() {
                Ok(p) if (0.0..=1.0).contains(&p) => Ok(p),
                _ => Err(format!(
                    "fault `{k}` needs a probability in [0, 1], not `{v}`"
                )),
            }
        };
        match k {
            "drop" => match v.parse::<u64>() {
                Ok(n) if n > 0 => f.drop_every = Some(n),
                _ => {
                    return Err(format!(
                        "fault `drop` needs a positive number of events, not `{v}`"
                    ));
                }
            },
            "dup" => f.dup = p()?,
            "delay" => f.delay = p()?,
            "reject" => f.reject = p()?,
            "malformed" => f.malformed = p()?,
            other => {
                return Err(format!(
                    "unknown fault `{other}` (drop, dup, delay, reject, malformed, all)"
                ));
            }
        }
    }
    Ok(f)
}

/// Parse `--interrupt-change N:P[:ROBOT]`.
pub(crate) fn parse_interrupt_change(s: &str) -> Result<InterruptChange, String> {
    let parts: Vec<&str> = s.split(':').map(str::trim).collect();
    let (n, p, robot) = match parts.as_slice() {
        [n, p] => (n, p, None),
        [n, p, r] if !r.is_empty() => (n, p, Some(r.to_string())),
        _ => return Err(format!("`{s}` is not ARRIVALS:PROBABILITY[:ROBOT]")),
    };
    let after = n
        .parse::<u64>()
        .map_err(|_| format!("`{n}` is not a whole number of arrivals"))?;
    let p = match p.parse::<f64>() {
        Ok(p) if (0.0..1.0).contains(&p) => p,
        _ => return Err(format!("`{p}` is not a probability in [0, 1)")),
    };
    Ok(InterruptChange { after, p, robot })
}
