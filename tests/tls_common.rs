//! Certificates of the TLS tests (`tests/plant.rs`, `tests/bridge.rs`), made with rcgen.

use std::path::{Path, PathBuf};

/// A certificate authority, a certificate for 127.0.0.1 signed by it, its key, and
/// another authority that signed nothing here.
pub fn certificates(dir: &Path) -> (PathBuf, PathBuf, PathBuf, PathBuf) {
    let ca_key = rcgen::KeyPair::generate().unwrap();
    let mut ca = rcgen::CertificateParams::new(Vec::<String>::new()).unwrap();
    ca.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Unconstrained);
    ca.distinguished_name
        .push(rcgen::DnType::CommonName, "cellc test CA");
    let ca_cert = ca.self_signed(&ca_key).unwrap();
    let key = rcgen::KeyPair::generate().unwrap();
    let leaf = rcgen::CertificateParams::new(vec!["127.0.0.1".into(), "localhost".into()])
        .unwrap()
        .signed_by(&key, &rcgen::Issuer::from_params(&ca, &ca_key))
        .unwrap();
    let other_key = rcgen::KeyPair::generate().unwrap();
    let mut other = rcgen::CertificateParams::new(Vec::<String>::new()).unwrap();
    other.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Unconstrained);
    let other_cert = other.self_signed(&other_key).unwrap();
    let p = |n: &str, text: String| {
        let p = dir.join(n);
        std::fs::write(&p, text).unwrap();
        p
    };
    (
        p("ca.pem", ca_cert.pem()),
        p("cert.pem", leaf.pem()),
        p("key.pem", key.serialize_pem()),
        p("other-ca.pem", other_cert.pem()),
    )
}
