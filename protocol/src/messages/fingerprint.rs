//! Certificate pinning: the SHA-256 `Fingerprint` of a server's certificate, its two written
//! forms, and the names of the local rendezvous file a local server writes it to.

use thiserror::Error;

/// SHA-256 of a server's DER certificate: what a client pins.
#[derive(Clone, Copy, PartialEq, Eq, Hash)]
pub struct Fingerprint(pub [u8; 32]);

impl Fingerprint {
    pub fn of_certificate(der: &[u8]) -> Self {
        use sha2::Digest;
        Self(sha2::Sha256::digest(der).into())
    }
}

impl std::fmt::Display for Fingerprint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for b in self.0 {
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

impl std::fmt::Debug for Fingerprint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Fingerprint({self})")
    }
}

/// A fingerprint string that is not 64 hex digits.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error(
    "fingerprint must be 64 hex digits (colons and spaces allowed), got {len} digits in {text:?}"
)]
pub struct FingerprintError {
    pub text: String,
    pub len: usize,
}

impl std::str::FromStr for Fingerprint {
    type Err = FingerprintError;

    /// Accepts `ab12...` and `AB:12:...` forms.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let digits: Vec<u8> = s
            .trim()
            .bytes()
            .filter(|b| !matches!(b, b':' | b' '))
            .collect();
        let err = || FingerprintError {
            text: s.chars().take(100).collect(),
            len: digits.len(),
        };
        if digits.len() != 64 {
            return Err(err());
        }
        let mut out = [0u8; 32];
        for (i, pair) in digits.chunks(2).enumerate() {
            let hex = std::str::from_utf8(pair).map_err(|_| err())?;
            out[i] = u8::from_str_radix(hex, 16).map_err(|_| err())?;
        }
        Ok(Self(out))
    }
}

/// Name of the file a server on this machine writes its fingerprint to, in the local
/// rendezvous directory (`$XDG_RUNTIME_DIR/deferred-engine/`, else
/// `<temp dir>/deferred-engine-<user>/`), so a client connecting to a local server finds it.
pub fn local_fingerprint_file_name(port: u16) -> String {
    format!("server-{port}.sha256")
}

/// Name of the rendezvous directory (see `local_fingerprint_file_name`).
pub const LOCAL_RENDEZVOUS_DIR: &str = "deferred-engine";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fingerprints_parse_in_both_spellings() {
        let f = Fingerprint::of_certificate(b"cert");
        let hex = f.to_string();
        assert_eq!(hex.len(), 64);
        assert_eq!(hex.parse::<Fingerprint>().unwrap(), f);
        let colons: Vec<String> = f.0.iter().map(|b| format!("{b:02X}")).collect();
        assert_eq!(colons.join(":").parse::<Fingerprint>().unwrap(), f);
        assert!("abc".parse::<Fingerprint>().is_err());
        assert!("zz".repeat(32).parse::<Fingerprint>().is_err());
    }
}
