//! The bridge's certificates for OPC UA security: `cellc bridge opcua --make-cert DIR`
//! (a self-signed RSA 2048 application instance certificate naming the application
//! URI the bridge presents, as Basic256Sha256 needs: RSA, which `rcgen`'s `ring`
//! backend cannot generate, so it is the OPC UA library's own certificate code), the
//! check that a map's certificate and key can be read, and the server certificate the
//! map trusts, put where the client looks for trusted certificates.

use std::path::Path;

use opcua::crypto::{CertificateStore, X509, X509Data};

/// Standard base64 with padding (for PEM).
fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::with_capacity(data.len().div_ceil(3) * 4);
    for chunk in data.chunks(3) {
        let b = [
            chunk[0],
            chunk.get(1).copied().unwrap_or(0),
            chunk.get(2).copied().unwrap_or(0),
        ];
        let n = (u32::from(b[0]) << 16) | (u32::from(b[1]) << 8) | u32::from(b[2]);
        for i in 0..4 {
            if i <= chunk.len() {
                out.push(A[((n >> (18 - 6 * i)) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// DER bytes as a PEM block with `label`.
fn pem(label: &str, der: &[u8]) -> String {
    let b = base64(der);
    let mut s = format!("-----BEGIN {label}-----\n");
    for line in b.as_bytes().chunks(64) {
        s.push_str(std::str::from_utf8(line).unwrap_or_default());
        s.push('\n');
    }
    s.push_str(&format!("-----END {label}-----\n"));
    s
}

/// Write `DIR/cert.pem` and `DIR/key.pem` for `application_uri`. Returns the paths.
pub fn make(dir: &Path, application_uri: &str) -> Result<(String, String), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot make `{}`: {e}", dir.display()))?;
    let cert_path = dir.join("cert.pem");
    let key_path = dir.join("key.pem");
    for p in [&cert_path, &key_path] {
        if p.exists() {
            return Err(format!(
                "`{}` exists already; remove it first (a bridge's certificate is kept, not replaced by accident)",
                p.display()
            ));
        }
    }
    // The application URI first, then localhost, 127.0.0.1 and this machine's names.
    let app = opcua::types::ApplicationDescription {
        application_uri: application_uri.into(),
        application_name: "cellc bridge".into(),
        ..Default::default()
    };
    let mut data = X509Data::from((app, None));
    data.key_size = 2048;
    data.certificate_duration_days = 3650;
    let (cert, key) = X509::cert_and_pkey(&data)?;
    let der = cert.to_der().map_err(|e| format!("the certificate: {e}"))?;
    let key_der = key.to_der().map_err(|e| format!("the private key: {e}"))?;
    std::fs::write(&cert_path, pem("CERTIFICATE", &der))
        .map_err(|e| format!("cannot write `{}`: {e}", cert_path.display()))?;
    std::fs::write(&key_path, pem("PRIVATE KEY", key_der.as_bytes()))
        .map_err(|e| format!("cannot write `{}`: {e}", key_path.display()))?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        let _ = std::fs::set_permissions(&key_path, std::fs::Permissions::from_mode(0o600));
    }
    Ok((
        cert_path.display().to_string(),
        key_path.display().to_string(),
    ))
}

/// The map's certificate and key can be read (`.pem` or `.der`; the key PEM).
pub fn check_pair(cert: &Path, key: &Path) -> Result<(), String> {
    CertificateStore::read_cert(cert).map_err(|e| format!("`certificate`: {e}"))?;
    CertificateStore::read_pkey(key).map_err(|e| format!("`private_key`: {e}"))?;
    Ok(())
}

/// Trust the server certificate at `cert`: a copy in the client's trusted folder.
pub fn trust(cert: &Path, pki: &Path) -> Result<(), String> {
    let c = CertificateStore::read_cert(cert).map_err(|e| format!("`server_certificate`: {e}"))?;
    let dir = pki.join("trusted");
    std::fs::create_dir_all(&dir).map_err(|e| format!("cannot make `{}`: {e}", dir.display()))?;
    let der = c
        .to_der()
        .map_err(|e| format!("`server_certificate`: {e}"))?;
    let to = dir.join(CertificateStore::cert_file_name(&c));
    std::fs::write(&to, der).map_err(|e| format!("cannot write `{}`: {e}", to.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_pads() {
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }
}
