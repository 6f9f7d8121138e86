//! The lock-file policy (`cargo xtask lock-policy`), checked offline on every committed
//! `Cargo.lock`: crates that must stay at or above a fixed version (security fixes, e.g.
//! quinn-proto 0.11.18) and crates that must not appear at all (bincode: unmaintained, and a
//! second serialisation format next to postcard), and every locked crate coming from crates.io
//! (no git or other registries: what CI builds is what crates.io serves).

/// A crate that must be locked at `min` or newer wherever it appears; `required` crates must
/// appear (so the rule cannot pass by the crate being renamed away unnoticed).
#[derive(Debug, Clone, Copy)]
pub struct MinVersion {
    pub name: &'static str,
    pub min: (u64, u64, u64),
    pub required: bool,
    pub why: &'static str,
}

pub const MIN_VERSIONS: &[MinVersion] = &[MinVersion {
    name: "quinn-proto",
    min: (0, 11, 18),
    required: true,
    why: "the security fix issue 8 requires",
}];

/// Crates that must not be in the lock file at all, with the reason.
pub const BANNED: &[(&str, &str)] = &[(
    "bincode",
    "unmaintained; the wire and state formats are postcard",
)];

/// The `source` of a crate from crates.io in a lock file (git index and sparse protocol).
pub const CRATES_IO: &[&str] = &[
    "registry+https://github.com/rust-lang/crates.io-index",
    "sparse+https://index.crates.io/",
];

/// One `[[package]]` entry: name and version as written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Locked {
    pub name: String,
    pub version: String,
}

/// The packages of a `Cargo.lock` (its `name = ` / `version = ` lines per `[[package]]`).
pub fn packages(lock: &str) -> Vec<Locked> {
    let mut out = Vec::new();
    let mut current: Option<(Option<String>, Option<String>)> = None;
    let quoted = |line: &str, key: &str| {
        let rest = line
            .strip_prefix(key)?
            .trim_start()
            .strip_prefix('=')?
            .trim();
        Some(rest.strip_prefix('"')?.strip_suffix('"')?.to_string())
    };
    let flush = |entry: Option<(Option<String>, Option<String>)>, out: &mut Vec<Locked>| {
        if let Some((Some(name), Some(version))) = entry {
            out.push(Locked { name, version });
        }
    };
    for line in lock.lines().map(str::trim) {
        if line.starts_with('[') {
            flush(current.take(), &mut out);
            if line == "[[package]]" {
                current = Some((None, None));
            }
        } else if let Some((name, version)) = current.as_mut() {
            if let Some(v) = quoted(line, "name") {
                *name = Some(v);
            } else if let Some(v) = quoted(line, "version") {
                *version = Some(v);
            }
        }
    }
    flush(current, &mut out);
    out
}

/// `major.minor.patch` of a version (pre-release and build suffixes ignored).
fn triple(version: &str) -> Option<(u64, u64, u64)> {
    let core = version.split(['-', '+']).next()?;
    let mut parts = core.split('.').map(|p| p.parse::<u64>().ok());
    let t = (parts.next()??, parts.next()??, parts.next()??);
    parts.next().is_none().then_some(t)
}

/// Every policy violation in one lock file (`file` names it in the messages).
pub fn check(file: &str, lock: &str) -> Vec<String> {
    let packages = packages(lock);
    let mut problems = Vec::new();
    if packages.is_empty() {
        problems.push(format!("{file}: no [[package]] entries: not a Cargo.lock?"));
    }
    for rule in MIN_VERSIONS {
        let found: Vec<&Locked> = packages.iter().filter(|p| p.name == rule.name).collect();
        if found.is_empty() && rule.required {
            problems.push(format!("{file}: {} is not locked at all", rule.name));
        }
        for p in found {
            match triple(&p.version) {
                Some(v) if v >= rule.min => {}
                _ => problems.push(format!(
                    "{file}: {} {} is below {}.{}.{} ({})",
                    p.name, p.version, rule.min.0, rule.min.1, rule.min.2, rule.why
                )),
            }
        }
    }
    for line in lock.lines().map(str::trim) {
        if let Some(source) = line.strip_prefix("source = ") {
            let source = source.trim_matches('"');
            if !CRATES_IO.contains(&source) {
                problems.push(format!(
                    "{file}: a crate comes from {source}, not crates.io"
                ));
            }
        }
    }
    for (name, why) in BANNED {
        for p in packages.iter().filter(|p| p.name == *name) {
            problems.push(format!(
                "{file}: {} {} is banned ({why})",
                p.name, p.version
            ));
        }
    }
    problems
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lock(entries: &[(&str, &str)]) -> String {
        let mut s = String::from("# generated\nversion = 4\n\n");
        for (n, v) in entries {
            s += &format!(
                "[[package]]\nname = \"{n}\"\nversion = \"{v}\"\nsource = \"registry+https://github.com/rust-lang/crates.io-index\"\n\
                 dependencies = [\n \"other\",\n]\n\n"
            );
        }
        s
    }

    #[test]
    fn reads_every_package_entry() {
        let l = lock(&[("quinn-proto", "0.11.19"), ("serde", "1.0.219")]);
        let got = packages(&l);
        assert_eq!(got.len(), 2);
        assert_eq!(
            got[0],
            Locked {
                name: "quinn-proto".into(),
                version: "0.11.19".into()
            }
        );
        assert_eq!(got[1].version, "1.0.219");
    }

    #[test]
    fn passes_a_lock_that_keeps_the_policy() {
        let l = lock(&[("quinn-proto", "0.11.18"), ("postcard", "1.1.1")]);
        assert_eq!(check("Cargo.lock", &l), Vec::<String>::new());
    }

    #[test]
    fn flags_old_missing_and_banned_crates() {
        let old = check("a", &lock(&[("quinn-proto", "0.11.17")]));
        assert_eq!(old.len(), 1);
        assert!(
            old[0].contains("quinn-proto 0.11.17 is below 0.11.18"),
            "{old:?}"
        );
        // Two copies, one too old: the old one is reported.
        let two = check(
            "a",
            &lock(&[("quinn-proto", "0.11.19"), ("quinn-proto", "0.10.6")]),
        );
        assert_eq!(two.len(), 1, "{two:?}");
        let missing = check("a", &lock(&[("serde", "1.0.0")]));
        assert_eq!(
            missing,
            vec!["a: quinn-proto is not locked at all".to_string()]
        );
        let banned = check(
            "a",
            &lock(&[("quinn-proto", "0.12.0"), ("bincode", "1.3.3")]),
        );
        assert_eq!(banned.len(), 1);
        assert!(banned[0].contains("bincode 1.3.3 is banned"), "{banned:?}");
        assert_eq!(check("a", "").len(), 2, "an empty file is no lock");
        let git = lock(&[("quinn-proto", "0.11.19")])
            + "[[package]]\nname = \"x\"\nversion = \"1.0.0\"\nsource = \"git+https://example.org/x#abc\"\n";
        let from_git = check("a", &git);
        assert_eq!(from_git.len(), 1, "{from_git:?}");
        assert!(
            from_git[0].contains("git+https://example.org/x"),
            "{from_git:?}"
        );
    }

    #[test]
    fn the_committed_locks_keep_the_policy() {
        let root = crate::repo_root();
        for file in ["Cargo.lock", "fuzz/Cargo.lock"] {
            if file != "Cargo.lock" && !root.join(file).exists() {
                continue;
            }
            let text = std::fs::read_to_string(root.join(file)).expect("committed lock file");
            assert_eq!(check(file, &text), Vec::<String>::new());
        }
    }
}
