//! The map files of `cellc bridge` (TOML, `docs/BRIDGES.md`): what the bridge connects
//! to on the controllers' side and with which credentials. Loading one checks every
//! key (an unknown key is refused, so a misspelt option is never silently ignored),
//! resolves file names against the map's folder and reads the secrets they name; every
//! error names the map file and what is wrong.

use std::path::{Path, PathBuf};

use serde::Deserialize;

/// The map of `cellc bridge mqtt`.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MqttMap {
    /// `mqtt://HOST:PORT` or `mqtts://HOST:PORT`.
    pub broker: String,
    /// The topics' prefix: `PREFIX/ROBOT/command`, `PREFIX/ROBOT/event`,
    /// `PREFIX/bridge/status`.
    pub prefix: String,
    #[serde(default = "default_client_id")]
    pub client_id: String,
    /// The certificate authorities to trust (PEM), with `mqtts`.
    pub ca_file: Option<PathBuf>,
    pub user: Option<String>,
    /// The password (its first line), with `user`.
    pub password_file: Option<PathBuf>,
    /// The executor's cell token (its first line), when `cellc serve` asks for one.
    pub serve_token_file: Option<PathBuf>,
    /// How long (milliseconds) events are held to be put in order of their times
    /// before they go to the executor.
    #[serde(default = "default_order_window")]
    pub order_window_ms: u64,
}

fn default_client_id() -> String {
    "cellc-bridge".into()
}

fn default_order_window() -> u64 {
    2
}

/// Read and check a map file of type `T`; relative file names in it are resolved
/// against the map's folder by [`resolve`].
pub fn load<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read the map `{}`: {e}", path.display()))?;
    toml::from_str(&text).map_err(|e| {
        format!(
            "the map `{}` is not valid: {}",
            path.display(),
            e.to_string().trim_end()
        )
    })
}

/// `file` relative to the folder of the map at `map`.
pub fn resolve(map: &Path, file: &Path) -> PathBuf {
    if file.is_absolute() {
        file.to_path_buf()
    } else {
        map.parent().unwrap_or(Path::new(".")).join(file)
    }
}

/// The first line of a secret's file (a password, a token), without its newline.
pub fn secret(map: &Path, key: &str, file: &Path) -> Result<String, String> {
    let p = resolve(map, file);
    let text = std::fs::read_to_string(&p).map_err(|e| {
        format!(
            "the map `{}`: cannot read `{key}` `{}`: {e}",
            map.display(),
            p.display()
        )
    })?;
    let line = text
        .lines()
        .next()
        .unwrap_or("")
        .trim_end_matches('\r')
        .to_string();
    if line.is_empty() {
        return Err(format!(
            "the map `{}`: `{key}` `{}` is empty (the secret is its first line)",
            map.display(),
            p.display()
        ));
    }
    Ok(line)
}

/// A broker's address from `mqtt://HOST:PORT` / `mqtts://HOST:PORT` (the port defaults
/// to 1883 and 8883): host, port, and whether TLS is on.
pub fn broker_address(url: &str) -> Result<(String, u16, bool), String> {
    let (tls, rest) = if let Some(r) = url.strip_prefix("mqtts://") {
        (true, r)
    } else if let Some(r) = url.strip_prefix("mqtt://") {
        (false, r)
    } else {
        return Err(format!(
            "broker `{url}` must start with mqtt:// or mqtts:// (for example mqtt://127.0.0.1:1883)"
        ));
    };
    let rest = rest.trim_end_matches('/');
    let (host, port) = match rest.rsplit_once(':') {
        Some((h, p)) => {
            let port = p
                .parse::<u16>()
                .map_err(|_| format!("broker `{url}`: `{p}` is not a port number"))?;
            (h.to_string(), port)
        }
        None => (rest.to_string(), if tls { 8883 } else { 1883 }),
    };
    if host.is_empty() {
        return Err(format!("broker `{url}` names no host"));
    }
    Ok((host, port, tls))
}

impl MqttMap {
    /// Check what the keys' values must be beyond their types.
    pub fn validate(&self, path: &Path) -> Result<(), String> {
        let (_, _, tls) = broker_address(&self.broker)
            .map_err(|e| format!("the map `{}`: {e}", path.display()))?;
        if self.prefix.is_empty() || self.prefix.contains(['+', '#']) || self.prefix.ends_with('/')
        {
            return Err(format!(
                "the map `{}`: `prefix` `{}` must be a topic without wildcards and without a trailing /",
                path.display(),
                self.prefix
            ));
        }
        if self.client_id.is_empty() {
            return Err(format!(
                "the map `{}`: `client_id` is empty",
                path.display()
            ));
        }
        if self.ca_file.is_some() && !tls {
            return Err(format!(
                "the map `{}`: `ca_file` is for an mqtts:// broker, and `{}` is not one",
                path.display(),
                self.broker
            ));
        }
        if self.password_file.is_some() != self.user.is_some() {
            return Err(format!(
                "the map `{}`: `user` and `password_file` go together",
                path.display()
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brokers() {
        assert_eq!(
            broker_address("mqtt://127.0.0.1:1884").unwrap(),
            ("127.0.0.1".into(), 1884, false)
        );
        assert_eq!(
            broker_address("mqtts://h").unwrap(),
            ("h".into(), 8883, true)
        );
        assert!(broker_address("tcp://h:1").unwrap_err().contains("mqtt://"));
        assert!(broker_address("mqtt://h:x").unwrap_err().contains("port"));
    }

    #[test]
    fn unknown_keys_are_refused() {
        let e = toml::from_str::<MqttMap>("broker = \"mqtt://h\"\nprefix = \"p\"\nbrokr = 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("brokr"), "{e}");
    }
}
