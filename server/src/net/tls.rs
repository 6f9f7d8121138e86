//! The server's TLS identity: a self-signed certificate created once and kept in the state
//! directory (so restarts keep the same fingerprint), or a certificate chain and key from PEM
//! files; the rustls / quinn server configuration built from it; and the local rendezvous file
//! a client on the same machine reads the fingerprint from.
//!
//! File I/O only; no sockets. There is no way to turn certificate verification off: clients pin
//! the SHA-256 fingerprint printed here.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use engine_protocol::messages::{
    ALPN, Fingerprint, LOCAL_RENDEZVOUS_DIR, local_fingerprint_file_name,
};
use rustls::pki_types::pem::PemObject;
use rustls::pki_types::{CertificateDer, PrivateKeyDer, PrivatePkcs8KeyDer};
use thiserror::Error;

/// Certificate file name inside the state directory (DER).
pub const CERT_FILE: &str = "cert.der";
/// Private key file name inside the state directory (PKCS#8 DER, mode 0600).
pub const KEY_FILE: &str = "key.der";

#[derive(Debug, Error)]
pub enum TlsError {
    #[error("{what} {path}: {source}")]
    Io {
        what: &'static str,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a PEM {what}: {detail}")]
    Pem {
        what: &'static str,
        path: PathBuf,
        detail: String,
    },
    #[error("{path}: contains no certificate")]
    NoCertificate { path: PathBuf },
    #[error("cannot generate the self-signed certificate: {0}")]
    Generate(#[from] rcgen::Error),
    #[error("certificate and key do not form a valid TLS 1.3 configuration: {0}")]
    Rustls(#[from] rustls::Error),
    #[error("TLS configuration not usable for QUIC: {0}")]
    Quic(String),
}

/// Where the certificate comes from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CertSource {
    /// Self-signed, created on first start in `state_dir` and reused afterwards.
    SelfSigned { state_dir: PathBuf },
    /// A PEM certificate chain and PEM private key (PKCS#8, PKCS#1 or SEC1).
    Files { cert: PathBuf, key: PathBuf },
}

/// A loaded identity.
#[derive(Debug)]
pub struct Identity {
    pub chain: Vec<CertificateDer<'static>>,
    pub key: PrivateKeyDer<'static>,
    /// SHA-256 of the end-entity certificate.
    pub fingerprint: Fingerprint,
    /// Whether this start created the certificate.
    pub created: bool,
}

/// The default state directory: `$XDG_STATE_HOME/deferred-engine/server`, else
/// `$HOME/.local/state/deferred-engine/server`, else `./server-state`.
pub fn default_state_dir() -> PathBuf {
    if let Some(x) = std::env::var_os("XDG_STATE_HOME").filter(|v| !v.is_empty()) {
        return PathBuf::from(x).join("deferred-engine").join("server");
    }
    if let Some(h) = std::env::var_os("HOME").filter(|v| !v.is_empty()) {
        return PathBuf::from(h)
            .join(".local")
            .join("state")
            .join("deferred-engine")
            .join("server");
    }
    PathBuf::from("server-state")
}

/// The local rendezvous directory clients on this machine look in (see
/// `engine_protocol::messages::local_fingerprint_file_name`).
pub fn rendezvous_dir() -> PathBuf {
    if let Some(x) = std::env::var_os("XDG_RUNTIME_DIR").filter(|v| !v.is_empty()) {
        return PathBuf::from(x).join(LOCAL_RENDEZVOUS_DIR);
    }
    let user = std::env::var("USER").unwrap_or_else(|_| "user".into());
    std::env::temp_dir().join(format!("{LOCAL_RENDEZVOUS_DIR}-{user}"))
}

fn io<'a>(what: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> TlsError + 'a {
    move |source| TlsError::Io {
        what,
        path: path.to_path_buf(),
        source,
    }
}

/// Loads (or on first use creates) the identity.
pub fn load_identity(source: &CertSource) -> Result<Identity, TlsError> {
    match source {
        CertSource::SelfSigned { state_dir } => load_or_create(state_dir),
        CertSource::Files { cert, key } => {
            let chain = CertificateDer::pem_file_iter(cert)
                .map_err(|e| TlsError::Pem {
                    what: "certificate",
                    path: cert.clone(),
                    detail: e.to_string(),
                })?
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| TlsError::Pem {
                    what: "certificate",
                    path: cert.clone(),
                    detail: e.to_string(),
                })?;
            let first = chain
                .first()
                .ok_or_else(|| TlsError::NoCertificate { path: cert.clone() })?;
            let fingerprint = Fingerprint::of_certificate(first);
            let key = PrivateKeyDer::from_pem_file(key).map_err(|e| TlsError::Pem {
                what: "private key",
                path: key.clone(),
                detail: e.to_string(),
            })?;
            Ok(Identity {
                chain,
                key,
                fingerprint,
                created: false,
            })
        }
    }
}

fn load_or_create(dir: &Path) -> Result<Identity, TlsError> {
    let cert_path = dir.join(CERT_FILE);
    let key_path = dir.join(KEY_FILE);
    let mut created = false;
    if !(cert_path.exists() && key_path.exists()) {
        std::fs::create_dir_all(dir).map_err(io("creating state directory", dir))?;
        let names = vec!["localhost".to_string(), "deferred-engine".to_string()];
        let ck = rcgen::generate_simple_self_signed(names)?;
        write_private(&key_path, &ck.key_pair.serialize_der())?;
        std::fs::write(&cert_path, ck.cert.der().as_ref())
            .map_err(io("writing certificate", &cert_path))?;
        created = true;
    }
    let cert = std::fs::read(&cert_path).map_err(io("reading certificate", &cert_path))?;
    let key = std::fs::read(&key_path).map_err(io("reading private key", &key_path))?;
    let fingerprint = Fingerprint::of_certificate(&cert);
    Ok(Identity {
        chain: vec![CertificateDer::from(cert)],
        key: PrivateKeyDer::Pkcs8(PrivatePkcs8KeyDer::from(key)),
        fingerprint,
        created,
    })
}

fn write_private(path: &Path, bytes: &[u8]) -> Result<(), TlsError> {
    #[cfg(unix)]
    {
        use std::io::Write as _;
        use std::os::unix::fs::OpenOptionsExt as _;
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(0o600)
            .open(path)
            .map_err(io("writing private key", path))?;
        f.write_all(bytes).map_err(io("writing private key", path))
    }
    #[cfg(not(unix))]
    {
        std::fs::write(path, bytes).map_err(io("writing private key", path))
    }
}

/// The quinn server configuration: TLS 1.3 only, our ALPN, the identity's certificate.
pub fn server_config(
    identity: &Identity,
    transport: quinn::TransportConfig,
) -> Result<quinn::ServerConfig, TlsError> {
    #[allow(
        deprecated,
        reason = "ring is the provider quinn is built with here; post-quantum key exchange needs \
                  aws-lc-rs"
    )]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let mut tls = rustls::ServerConfig::builder_with_provider(provider)
        .with_protocol_versions(&[&rustls::version::TLS13])?
        .with_no_client_auth()
        .with_single_cert(identity.chain.clone(), identity.key.clone_key())?;
    tls.alpn_protocols = vec![ALPN.to_vec()];
    tls.max_early_data_size = 0;
    let crypto = quinn::crypto::rustls::QuicServerConfig::try_from(tls)
        .map_err(|e| TlsError::Quic(e.to_string()))?;
    let mut config = quinn::ServerConfig::with_crypto(Arc::new(crypto));
    config.transport_config(Arc::new(transport));
    Ok(config)
}

/// Writes `fingerprint` to the rendezvous file for `port` in `dir`; returns its path.
pub fn advertise(dir: &Path, port: u16, fingerprint: &Fingerprint) -> Result<PathBuf, TlsError> {
    std::fs::create_dir_all(dir).map_err(io("creating rendezvous directory", dir))?;
    let path = dir.join(local_fingerprint_file_name(port));
    std::fs::write(&path, format!("{fingerprint}\n")).map_err(io("writing fingerprint", &path))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("engine-tls-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn self_signed_identity_survives_restarts() {
        let dir = temp("persist");
        let src = CertSource::SelfSigned {
            state_dir: dir.clone(),
        };
        let a = load_identity(&src).unwrap();
        assert!(a.created);
        let b = load_identity(&src).unwrap();
        assert!(!b.created);
        assert_eq!(a.fingerprint, b.fingerprint);
        server_config(&b, quinn::TransportConfig::default()).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn pem_files_are_accepted_and_bad_ones_are_clear_errors() {
        let dir = temp("pem");
        std::fs::create_dir_all(&dir).unwrap();
        let ck = rcgen::generate_simple_self_signed(vec!["example.org".to_string()]).unwrap();
        let (cert, key) = (dir.join("c.pem"), dir.join("k.pem"));
        std::fs::write(&cert, ck.cert.pem()).unwrap();
        std::fs::write(&key, ck.key_pair.serialize_pem()).unwrap();
        let id = load_identity(&CertSource::Files {
            cert: cert.clone(),
            key: key.clone(),
        })
        .unwrap();
        assert_eq!(id.fingerprint, Fingerprint::of_certificate(ck.cert.der()));
        std::fs::write(&cert, "garbage").unwrap();
        let err = load_identity(&CertSource::Files { cert, key }).unwrap_err();
        assert!(err.to_string().contains("no certificate"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
