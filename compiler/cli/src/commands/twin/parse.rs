//! The arguments of `cellc twin` that need parsing: `--faults`,
//! `--interrupt-change` and `--outage`.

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

/// An outage of the twin's OPC UA server (`--outage CYCLES:SECONDS`): once the plant
/// has completed `after` cycles, the server goes away for `seconds` of wall time while
/// the robots go on, then comes back on the same address.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outage {
    pub after: u64,
    pub seconds: f64,
}

/// Parse `--outage CYCLES:SECONDS`.
pub(crate) fn parse_outage(s: &str) -> Result<Outage, String> {
    let Some((n, secs)) = s.split_once(':') else {
        return Err(format!("`{s}` is not CYCLES:SECONDS"));
    };
    let after = n
        .trim()
        .parse::<u64>()
        .map_err(|_| format!("`{n}` is not a whole number of cycles"))?;
    let seconds = match secs.trim().parse::<f64>() {
        Ok(x) if x > 0.0 && x <= 3600.0 => x,
        _ => {
            return Err(format!("`{secs}` is not a number of seconds in (0, 3600]"));
        }
    };
    Ok(Outage { after, seconds })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outages_parse_and_bad_ones_say_why() {
        assert_eq!(
            parse_outage("10:2").unwrap(),
            Outage {
                after: 10,
                seconds: 2.0
            }
        );
        assert!(parse_outage("10").unwrap_err().contains("CYCLES:SECONDS"));
        assert!(parse_outage("x:2").unwrap_err().contains("whole number"));
        assert!(parse_outage("3:0").unwrap_err().contains("seconds"));
        assert!(parse_outage("3:-1").unwrap_err().contains("seconds"));
    }
}
