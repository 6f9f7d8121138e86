//! The offline advisory audit (`cargo xtask audit [--db DIR]`): every package of every committed
//! `Cargo.lock` against a snapshot of the RustSec advisory database (by default
//! `../shared/advisory-db`, next to the checkout), with no network. An advisory's front block
//! names the package and the `patched` and `unaffected` version ranges; a locked version in
//! neither is affected. Withdrawn advisories are skipped. Vulnerabilities and `unsound`
//! advisories fail the audit; `unmaintained` and `notice` advisories are listed as warnings (as
//! `cargo audit` does), since no version fixes them.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use semver::{Version, VersionReq};

use crate::lock_policy::Locked;

/// One advisory, as far as the audit reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct Advisory {
    pub id: String,
    pub package: String,
    /// `None` for a vulnerability; else `unmaintained`, `unsound` or `notice`.
    pub informational: Option<String>,
    pub withdrawn: bool,
    pub patched: Vec<VersionReq>,
    pub unaffected: Vec<VersionReq>,
    /// The first Markdown heading after the front block.
    pub title: String,
}

impl Advisory {
    /// Whether `version` is in neither the patched nor the unaffected ranges.
    pub fn affects(&self, version: &Version) -> bool {
        !self.withdrawn
            && !self
                .patched
                .iter()
                .chain(&self.unaffected)
                .any(|r| r.matches(version))
    }

    /// Fails the audit when it affects a locked version (a vulnerability or unsound code).
    pub fn fails(&self) -> bool {
        self.informational
            .as_deref()
            .is_none_or(|kind| kind == "unsound")
    }
}

/// Parses one advisory file: a ```toml front block, then Markdown.
pub fn parse(text: &str) -> Result<Advisory> {
    let body = text
        .trim_start()
        .strip_prefix("```toml")
        .ok_or_else(|| anyhow!("no ```toml front block"))?;
    let end = body
        .find("\n```")
        .ok_or_else(|| anyhow!("unterminated front block"))?;
    let front: toml::Table = toml::from_str(&body[..end]).context("front block")?;
    let advisory = front
        .get("advisory")
        .and_then(toml::Value::as_table)
        .ok_or_else(|| anyhow!("no [advisory] table"))?;
    let text_of = |key: &str| advisory.get(key).and_then(toml::Value::as_str);
    let ranges = |key: &str| -> Result<Vec<VersionReq>> {
        let Some(list) = front
            .get("versions")
            .and_then(toml::Value::as_table)
            .and_then(|v| v.get(key))
        else {
            return Ok(Vec::new());
        };
        list.as_array()
            .ok_or_else(|| anyhow!("versions.{key} is not a list"))?
            .iter()
            .map(|r| {
                let r = r
                    .as_str()
                    .ok_or_else(|| anyhow!("versions.{key}: not a string"))?;
                VersionReq::parse(r).with_context(|| format!("versions.{key}: {r:?}"))
            })
            .collect()
    };
    let title = body[end + 4..]
        .lines()
        .find_map(|l| l.strip_prefix("# "))
        .unwrap_or("")
        .trim()
        .to_string();
    Ok(Advisory {
        id: text_of("id").ok_or_else(|| anyhow!("no id"))?.to_string(),
        package: text_of("package")
            .ok_or_else(|| anyhow!("no package"))?
            .to_string(),
        informational: text_of("informational").map(str::to_string),
        withdrawn: advisory.contains_key("withdrawn"),
        patched: ranges("patched")?,
        unaffected: ranges("unaffected")?,
        title,
    })
}

/// The database: advisories by package, and the snapshot's date as `SNAPSHOT.md` gives it.
#[derive(Debug, Clone, Default)]
pub struct Database {
    pub by_package: BTreeMap<String, Vec<Advisory>>,
    pub count: usize,
    pub snapshot: Option<String>,
}

/// Loads every `crates/<package>/*.md` under `dir`. A file that does not parse is an error
/// (a database the audit cannot read must not pass as "nothing found").
pub fn load(dir: &Path) -> Result<Database> {
    let crates = dir.join("crates");
    let mut db = Database {
        snapshot: std::fs::read_to_string(dir.join("SNAPSHOT.md"))
            .ok()
            .and_then(|s| snapshot_date(&s)),
        ..Database::default()
    };
    let packages = std::fs::read_dir(&crates)
        .with_context(|| format!("advisory database {}", crates.display()))?;
    for package in packages {
        let package = package?.path();
        if !package.is_dir() {
            continue;
        }
        for file in std::fs::read_dir(&package)? {
            let file = file?.path();
            if file.extension().is_none_or(|e| e != "md") {
                continue;
            }
            let text = std::fs::read_to_string(&file)?;
            let a = parse(&text).with_context(|| format!("{}", file.display()))?;
            db.count += 1;
            db.by_package.entry(a.package.clone()).or_default().push(a);
        }
    }
    if db.count == 0 {
        bail!("advisory database {} holds no advisories", dir.display());
    }
    for list in db.by_package.values_mut() {
        list.sort_by(|a, b| a.id.cmp(&b.id));
    }
    Ok(db)
}

/// The first `YYYY-MM-DD` in `SNAPSHOT.md`.
fn snapshot_date(text: &str) -> Option<String> {
    let b = text.as_bytes();
    (0..b.len().saturating_sub(9)).find_map(|i| {
        let w = &b[i..i + 10];
        let digits = |r: std::ops::Range<usize>| w[r].iter().all(u8::is_ascii_digit);
        (digits(0..4) && w[4] == b'-' && digits(5..7) && w[7] == b'-' && digits(8..10))
            .then(|| String::from_utf8_lossy(w).into_owned())
    })
}

/// A locked package an advisory affects.
#[derive(Debug, Clone, PartialEq)]
pub struct Finding {
    pub lock: String,
    pub package: String,
    pub version: String,
    pub advisory: Advisory,
}

/// Every advisory affecting a package of `packages` (from the lock file `lock`). A locked
/// version that is not semver is an error: it could hide an affected one.
pub fn audit(db: &Database, lock: &str, packages: &[Locked]) -> Result<Vec<Finding>> {
    let mut out = Vec::new();
    for p in packages {
        let Some(advisories) = db.by_package.get(&p.name) else {
            continue;
        };
        let version = Version::parse(&p.version)
            .with_context(|| format!("{lock}: {} {}", p.name, p.version))?;
        out.extend(
            advisories
                .iter()
                .filter(|a| a.affects(&version))
                .map(|a| Finding {
                    lock: lock.to_string(),
                    package: p.name.clone(),
                    version: p.version.clone(),
                    advisory: a.clone(),
                }),
        );
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const QUINN: &str = r#"```toml
[advisory]
id = "RUSTSEC-2024-0373"
package = "quinn-proto"
date = "2024-09-02"

[versions]
patched = [">= 0.11.7"]
unaffected = ["< 0.11.0"]
```

# `Endpoint::retry()` calls can lead to panicking
"#;

    fn locked(name: &str, version: &str) -> Locked {
        Locked {
            name: name.into(),
            version: version.into(),
        }
    }

    fn db_of(texts: &[&str]) -> Database {
        let mut db = Database::default();
        for t in texts {
            let a = parse(t).unwrap();
            db.count += 1;
            db.by_package.entry(a.package.clone()).or_default().push(a);
        }
        db
    }

    #[test]
    fn a_version_outside_the_patched_and_unaffected_ranges_is_affected() {
        let a = parse(QUINN).unwrap();
        assert_eq!(a.title, "`Endpoint::retry()` calls can lead to panicking");
        let v = |s: &str| Version::parse(s).unwrap();
        assert!(a.affects(&v("0.11.6")));
        assert!(!a.affects(&v("0.11.7")) && !a.affects(&v("0.11.18")));
        assert!(!a.affects(&v("0.10.9")), "unaffected");
        assert!(a.fails());
        let withdrawn = QUINN.replace("date = ", "withdrawn = \"2024-10-01\"\ndate = ");
        assert!(!parse(&withdrawn).unwrap().affects(&v("0.11.6")));
        let unmaintained = QUINN.replace("date = ", "informational = \"unmaintained\"\ndate = ");
        assert!(!parse(&unmaintained).unwrap().fails(), "a warning");
    }

    #[test]
    fn a_lock_with_a_vulnerable_version_is_found_and_build_metadata_is_read() {
        let db = db_of(&[QUINN]);
        let lock = [locked("quinn-proto", "0.11.6"), locked("serde", "1.0.200")];
        let found = audit(&db, "Cargo.lock", &lock).unwrap();
        assert_eq!(found.len(), 1);
        assert_eq!(found[0].advisory.id, "RUSTSEC-2024-0373");
        let ok = [locked("quinn-proto", "0.11.18+build.1")];
        assert!(audit(&db, "Cargo.lock", &ok).unwrap().is_empty());
        assert!(audit(&db, "x", &[locked("quinn-proto", "junk")]).is_err());
        assert!(parse("# no front block").is_err());
    }

    /// Against the real snapshot, when the checkout sits next to it: quinn-proto 0.11.8 (the
    /// version the issue names) must be caught, and the snapshot's date read.
    #[test]
    fn the_snapshot_catches_quinn_proto_0_11_8() {
        let dir = crate::repo_root().join("../shared/advisory-db");
        if !dir.join("crates").is_dir() {
            eprintln!("no advisory snapshot at {}: skipped", dir.display());
            return;
        }
        let db = load(&dir).unwrap();
        assert!(db.count > 500, "{} advisories", db.count);
        assert!(db.snapshot.is_some(), "the snapshot's date");
        let found = audit(&db, "Cargo.lock", &[locked("quinn-proto", "0.11.8")]).unwrap();
        assert!(
            found.iter().any(|f| f.advisory.fails()),
            "quinn-proto 0.11.8 passed the audit"
        );
    }
}
