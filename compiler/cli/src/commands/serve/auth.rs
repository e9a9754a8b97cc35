//! Tokens and roles (`cellc serve --auth FILE`): the token file, a fresh token
//! (`--new-token ROLE`), and the admission of a `hello`: with tokens, the role is the
//! token's, and a hello without a valid one (or claiming another role) is refused.
//! The token is taken out of the hello before the executor's core sees the line, so it
//! is never logged nor journaled.
//!
//! The file holds SHA-256 digests, not tokens: who reads it cannot connect. A token
//! presented is hashed and compared with every entry in constant time (`subtle`), so
//! the time an answer takes does not tell how much of a digest matched.

use std::path::Path;

use cell_runtime::control::executor::protocol::Role;
use rand::TryRngCore;
use serde::Deserialize;
use sha2::{Digest, Sha256};
use subtle::ConstantTimeEq;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    #[serde(default)]
    token: Vec<Entry>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    role: String,
    sha256: String,
    /// Who holds the token (for the operator's eyes; not used).
    #[serde(default)]
    #[allow(dead_code)]
    name: Option<String>,
}

/// The tokens of `--auth`: per entry its role and the digest of the token.
#[derive(Clone, Debug)]
pub(crate) struct Tokens {
    entries: Vec<(Role, [u8; 32])>,
}

fn hex32(s: &str) -> Option<[u8; 32]> {
    let s = s.trim();
    if s.len() != 64 || !s.is_ascii() {
        return None;
    }
    let mut out = [0u8; 32];
    for (i, b) in out.iter_mut().enumerate() {
        *b = u8::from_str_radix(&s[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(out)
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

impl Tokens {
    /// Read a token file; the error names the entry and what is wrong.
    pub(crate) fn load(path: &Path) -> Result<Tokens, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read the token file `{}`: {e}", path.display()))?;
        let file: File = toml::from_str(&text)
            .map_err(|e| format!("`{}` is not a token file: {e}", path.display()))?;
        let mut entries = Vec::new();
        for (i, e) in file.token.iter().enumerate() {
            let n = i + 1;
            let role = Role::parse(&e.role).ok_or_else(|| {
                format!(
                    "`{}`, token {n}: role `{}` is not \"cell\", \"operator\" or \"observer\"",
                    path.display(),
                    e.role
                )
            })?;
            let digest = hex32(&e.sha256).ok_or_else(|| {
                format!(
                    "`{}`, token {n}: `sha256` must be 64 hexadecimal digits (the SHA-256 \
                     of the token's UTF-8 bytes)",
                    path.display()
                )
            })?;
            entries.push((role, digest));
        }
        if entries.is_empty() {
            return Err(format!(
                "`{}` holds no [[token]] entry: nobody could connect (`cellc serve \
                 --new-token ROLE` makes one)",
                path.display()
            ));
        }
        Ok(Tokens { entries })
    }

    /// The role of `token`, if it is one of the file's. Every entry is compared, in
    /// constant time.
    pub(crate) fn role_of(&self, token: &str) -> Option<Role> {
        let d: [u8; 32] = Sha256::digest(token.as_bytes()).into();
        let mut found = None;
        for (role, digest) in &self.entries {
            if bool::from(digest.ct_eq(&d)) && found.is_none() {
                found = Some(*role);
            }
        }
        found
    }
}

/// A fresh token for `role` from the operating system's random source (a secret is
/// the one random thing that must not follow `--seed`), and its entry for the file.
pub(crate) fn new_token(role: Role) -> Result<(String, String), String> {
    let mut bytes = [0u8; 32];
    rand::rngs::OsRng
        .try_fill_bytes(&mut bytes)
        .map_err(|e| format!("no random source: {e}"))?;
    let token = hex(&bytes);
    let digest = hex(&Sha256::digest(token.as_bytes()));
    let entry = format!(
        "[[token]]\nrole = \"{}\"\nsha256 = \"{digest}\"\n",
        role.name()
    );
    Ok((token, entry))
}

/// A hello as admitted: the line for the executor's core, without its token and
/// with the role it is granted.
#[derive(Debug, PartialEq)]
pub(crate) enum Admit {
    /// Not a hello (or not JSON): the core answers it as usual.
    NotHello(String),
    /// A hello, rewritten.
    Hello(String),
    /// Refused: why (the connection is closed after the error).
    Refused(String),
}

/// Admit the line `line` of a connection that has not said hello. Without tokens the
/// role claimed is granted (the listener is on loopback, or `--insecure`); with them
/// the role is the token's.
pub(crate) fn admit(line: &str, tokens: Option<&Tokens>) -> Admit {
    let Ok(serde_json::Value::Object(mut obj)) = serde_json::from_str(line) else {
        return Admit::NotHello(line.to_string());
    };
    if obj.get("type").and_then(|t| t.as_str()) != Some("hello") {
        return Admit::NotHello(line.to_string());
    }
    let token = obj.remove("token");
    let Some(tokens) = tokens else {
        return Admit::Hello(serde_json::Value::Object(obj).to_string());
    };
    let granted = match &token {
        Some(serde_json::Value::String(t)) => match tokens.role_of(t) {
            Some(r) => r,
            None => return Admit::Refused("the token is not valid here".into()),
        },
        Some(_) => return Admit::Refused("`token` must be a string".into()),
        None => {
            return Admit::Refused(
                "this executor asks for a token: give it in the hello (\"token\":\"…\")".into(),
            );
        }
    };
    match obj.get("role").and_then(|r| r.as_str()) {
        Some(claimed) if claimed != granted.name() => {
            return Admit::Refused(format!(
                "the token is for the role `{}`, not `{claimed}`",
                granted.name()
            ));
        }
        _ => {}
    }
    obj.insert("role".into(), granted.name().into());
    Admit::Hello(serde_json::Value::Object(obj).to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_grant_their_role_and_nothing_else() {
        let (op, op_entry) = new_token(Role::Operator).unwrap();
        let (obs, obs_entry) = new_token(Role::Observer).unwrap();
        assert_ne!(op, obs);
        let dir = std::env::temp_dir().join(format!("cellc-auth-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("auth.toml");
        std::fs::write(&p, format!("{op_entry}\n{obs_entry}")).unwrap();
        let t = Tokens::load(&p).unwrap();
        assert_eq!(t.role_of(&op), Some(Role::Operator));
        assert_eq!(t.role_of(&obs), Some(Role::Observer));
        assert_eq!(t.role_of("guess"), None);
        let hello = |extra: &str| format!(r#"{{"type":"hello","protocol":1{extra}}}"#);
        let ok = admit(&hello(&format!(r#","token":"{op}""#)), Some(&t));
        let Admit::Hello(line) = ok else {
            panic!("{ok:?}")
        };
        assert!(
            line.contains(r#""role":"operator""#) && !line.contains(&op),
            "{line}"
        );
        for (extra, why) in [
            (String::new(), "asks for a token"),
            (r#","token":"nope""#.to_string(), "not valid"),
            (
                format!(r#","token":"{obs}","role":"operator""#),
                "not `operator`",
            ),
            (r#","token":7"#.to_string(), "must be a string"),
        ] {
            match admit(&hello(&extra), Some(&t)) {
                Admit::Refused(m) => assert!(m.contains(why), "{extra}: {m}"),
                other => panic!("{extra}: {other:?}"),
            }
        }
        // Without tokens: the claim stands, and a token given anyway is dropped.
        let Admit::Hello(line) = admit(&hello(r#","role":"observer","token":"x""#), None) else {
            panic!()
        };
        assert!(
            line.contains("observer") && !line.contains("token"),
            "{line}"
        );
        assert!(matches!(
            admit(r#"{"type":"query","what":"state"}"#, Some(&t)),
            Admit::NotHello(_)
        ));
        std::fs::write(&p, "[[token]]\nrole = \"admin\"\nsha256 = \"00\"\n").unwrap();
        assert!(Tokens::load(&p).unwrap_err().contains("role `admin`"));
        std::fs::write(&p, "").unwrap();
        assert!(Tokens::load(&p).unwrap_err().contains("no [[token]]"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
