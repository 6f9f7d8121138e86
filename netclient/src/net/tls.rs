//! Server authentication by certificate pinning: the client accepts exactly the certificate
//! whose SHA-256 fingerprint it was given (and checks the handshake signatures with that
//! certificate's key), so a self-signed development server is as safe as a CA-signed one and
//! there is no "skip verification" switch. Also finds the fingerprint of a server on this
//! machine from the rendezvous file the server writes.

use std::path::PathBuf;
use std::sync::Arc;

use engine_protocol::messages::{
    ALPN, Fingerprint, LOCAL_RENDEZVOUS_DIR, local_fingerprint_file_name,
};
use rustls::client::danger::{HandshakeSignatureValid, ServerCertVerified, ServerCertVerifier};
use rustls::crypto::{CryptoProvider, WebPkiSupportedAlgorithms};
use rustls::pki_types::{CertificateDer, ServerName, UnixTime};
use rustls::{DigitallySignedStruct, SignatureScheme};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum PinError {
    #[error(
        "no fingerprint given and no local server advertises port {port} (looked for {path}); \
         pass the fingerprint the server printed"
    )]
    NotAdvertised { port: u16, path: PathBuf },
    #[error("{path}: {source}")]
    BadFile {
        path: PathBuf,
        source: engine_protocol::messages::FingerprintError,
    },
    #[error("TLS configuration: {0}")]
    Tls(String),
}

/// The local rendezvous directory a server on this machine writes its fingerprint to
/// (`$XDG_RUNTIME_DIR/deferred-engine`, else `<temp>/deferred-engine-<user>`).
pub fn rendezvous_dir() -> PathBuf {
    if let Some(x) = std::env::var_os("XDG_RUNTIME_DIR").filter(|v| !v.is_empty()) {
        return PathBuf::from(x).join(LOCAL_RENDEZVOUS_DIR);
    }
    let user = std::env::var("USER").unwrap_or_else(|_| "user".into());
    std::env::temp_dir().join(format!("{LOCAL_RENDEZVOUS_DIR}-{user}"))
}

/// The fingerprint a local server on `port` advertises in `dir`.
pub fn local_fingerprint(dir: &std::path::Path, port: u16) -> Result<Fingerprint, PinError> {
    let path = dir.join(local_fingerprint_file_name(port));
    let text = std::fs::read_to_string(&path).map_err(|_| PinError::NotAdvertised {
        port,
        path: path.clone(),
    })?;
    text.parse()
        .map_err(|source| PinError::BadFile { path, source })
}

/// Accepts only the pinned certificate.
#[derive(Debug)]
pub struct PinnedVerifier {
    pin: Fingerprint,
    algorithms: WebPkiSupportedAlgorithms,
}

#[derive(Debug)]
struct Mismatch {
    expected: Fingerprint,
    got: Fingerprint,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "server certificate fingerprint {} does not match the pinned {}",
            self.got, self.expected
        )
    }
}

impl std::error::Error for Mismatch {}

impl ServerCertVerifier for PinnedVerifier {
    fn verify_server_cert(
        &self,
        end_entity: &CertificateDer<'_>,
        _intermediates: &[CertificateDer<'_>],
        _server_name: &ServerName<'_>,
        _ocsp_response: &[u8],
        _now: UnixTime,
    ) -> Result<ServerCertVerified, rustls::Error> {
        let got = Fingerprint::of_certificate(end_entity);
        if got == self.pin {
            Ok(ServerCertVerified::assertion())
        } else {
            Err(rustls::Error::InvalidCertificate(
                rustls::CertificateError::Other(rustls::OtherError(Arc::new(Mismatch {
                    expected: self.pin,
                    got,
                }))),
            ))
        }
    }

    fn verify_tls12_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls12_signature(message, cert, dss, &self.algorithms)
    }

    fn verify_tls13_signature(
        &self,
        message: &[u8],
        cert: &CertificateDer<'_>,
        dss: &DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls13_signature(message, cert, dss, &self.algorithms)
    }

    fn supported_verify_schemes(&self) -> Vec<SignatureScheme> {
        self.algorithms.supported_schemes()
    }
}

fn provider() -> Arc<CryptoProvider> {
    #[allow(
        deprecated,
        reason = "ring is the provider quinn is built with here; post-quantum key exchange needs \
                  aws-lc-rs"
    )]
    Arc::new(rustls::crypto::ring::default_provider())
}

/// The quinn client configuration pinned to `pin`: TLS 1.3, our ALPN.
pub fn client_config(
    pin: Fingerprint,
    transport: quinn::TransportConfig,
) -> Result<quinn::ClientConfig, PinError> {
    let provider = provider();
    let verifier = Arc::new(PinnedVerifier {
        pin,
        algorithms: provider.signature_verification_algorithms,
    });
    let mut tls = rustls::ClientConfig::builder_with_provider(provider)
        .with_protocol_versions(&[&rustls::version::TLS13])
        .map_err(|e| PinError::Tls(e.to_string()))?
        .dangerous()
        .with_custom_certificate_verifier(verifier)
        .with_no_client_auth();
    tls.alpn_protocols = vec![ALPN.to_vec()];
    let crypto = quinn::crypto::rustls::QuicClientConfig::try_from(tls)
        .map_err(|e| PinError::Tls(e.to_string()))?;
    let mut config = quinn::ClientConfig::new(Arc::new(crypto));
    config.transport_config(Arc::new(transport));
    Ok(config)
}
