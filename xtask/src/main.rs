//! `cargo xtask <subcommand>`: dispatches on the first argument.

use std::io::Write as _;
use std::process::ExitCode;

use anyhow::{Result, bail};

const USAGE: &str = "usage: cargo xtask <subcommand>

subcommands:
  gen-assets            regenerate assets/ (maps, models, textures, README.md)
  gen-assets --check    fail if the committed assets differ from the generator
  lock-policy           fail if a committed Cargo.lock breaks the dependency policy
  audit [--db DIR]      check every committed Cargo.lock against the RustSec advisory
                        database, offline (default DIR: ../shared/advisory-db)
  bench-goals DIR       judge the bench outputs DIR/<bench>.txt against their goals
                        (scripts/bench-check.sh runs the benches)
  deploy-check [--agones DIR]
                        validate deploy/*.yaml offline against the Agones CRDs and swagger
                        (default DIR: ../shared/agones) and the Kubernetes schemas, after the
                        validator's own tests (xtask/deploy/; Python from $ENGINE_VENV)
  help                  show this message";

fn gen_assets(args: &[String]) -> Result<()> {
    let root = xtask::repo_root();
    match args {
        [] => {
            let r = xtask::assets::write(&root)?;
            let mut out = std::io::stdout().lock();
            for p in &r.written {
                writeln!(out, "wrote   {}", p.display())?;
            }
            for p in &r.removed {
                writeln!(out, "removed {}", p.display())?;
            }
            writeln!(
                out,
                "gen-assets: {} written, {} unchanged, {} removed",
                r.written.len(),
                r.unchanged.len(),
                r.removed.len()
            )?;
            Ok(())
        }
        [flag] if flag == "--check" => {
            let problems = xtask::assets::check(&root)?;
            if problems.is_empty() {
                writeln!(
                    std::io::stdout().lock(),
                    "gen-assets --check: assets are up to date"
                )?;
                Ok(())
            } else {
                bail!(
                    "generated assets are out of date (run `cargo xtask gen-assets`):\n  {}",
                    problems.join("\n  ")
                )
            }
        }
        other => bail!("gen-assets: unexpected arguments {other:?}\n\n{USAGE}"),
    }
}

/// The committed lock files and their text: the workspace's, and the fuzz workspace's when
/// the checkout has one.
fn committed_locks() -> Result<Vec<(&'static str, String)>> {
    let root = xtask::repo_root();
    let mut out = Vec::new();
    for file in ["Cargo.lock", "fuzz/Cargo.lock"] {
        let path = root.join(file);
        if file != "Cargo.lock" && !path.exists() {
            continue;
        }
        let text = std::fs::read_to_string(&path)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        out.push((file, text));
    }
    Ok(out)
}

fn lock_policy() -> Result<()> {
    let mut problems = Vec::new();
    let mut checked = Vec::new();
    for (file, text) in committed_locks()? {
        problems.extend(xtask::lock_policy::check(file, &text));
        checked.push(file);
    }
    if !problems.is_empty() {
        bail!("lock-file policy violated:\n  {}", problems.join("\n  "));
    }
    writeln!(
        std::io::stdout().lock(),
        "lock-policy: {} keep the policy",
        checked.join(" and ")
    )?;
    Ok(())
}

fn audit(args: &[String]) -> Result<()> {
    use xtask::advisories;
    let root = xtask::repo_root();
    let dir = match args {
        [] => root.join("../shared/advisory-db"),
        [flag, dir] if flag == "--db" => std::path::PathBuf::from(dir),
        other => bail!("audit: unexpected arguments {other:?}\n\n{USAGE}"),
    };
    let db = advisories::load(&dir)?;
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "audit: {} advisories for {} crates, snapshot of {} ({})",
        db.count,
        db.by_package.len(),
        db.snapshot.as_deref().unwrap_or("an unknown date"),
        dir.display()
    )?;
    let (mut failing, mut warnings) = (Vec::new(), Vec::new());
    for (file, text) in committed_locks()? {
        let packages = xtask::lock_policy::packages(&text);
        let found = advisories::audit(&db, file, &packages)?;
        writeln!(out, "audit: {file}: {} packages checked", packages.len())?;
        for f in found {
            let line = format!(
                "{} {} {}: {} ({}{})",
                f.lock,
                f.package,
                f.version,
                f.advisory.id,
                f.advisory.title,
                f.advisory
                    .informational
                    .as_deref()
                    .map_or(String::new(), |k| format!("; {k}"))
            );
            if f.advisory.fails() {
                failing.push(line);
            } else {
                warnings.push(line);
            }
        }
    }
    for w in &warnings {
        writeln!(out, "audit: warning: {w}")?;
    }
    if !failing.is_empty() {
        bail!(
            "audit: {} advisories affect locked versions:\n  {}",
            failing.len(),
            failing.join("\n  ")
        );
    }
    writeln!(
        out,
        "audit: no vulnerability or unsound advisory affects a locked version ({} warnings)",
        warnings.len()
    )?;
    Ok(())
}

fn bench_goals(dir: &str) -> Result<()> {
    use xtask::bench_goals;
    let mut outputs = std::collections::BTreeMap::new();
    for entry in std::fs::read_dir(dir).map_err(|e| anyhow::anyhow!("{dir}: {e}"))? {
        let path = entry?.path();
        if path.extension().is_some_and(|e| e == "txt")
            && let Some(bench) = path.file_stem().and_then(|s| s.to_str())
        {
            let text = std::fs::read_to_string(&path)
                .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
            outputs.insert(bench.to_string(), bench_goals::parse(&text));
        }
    }
    if outputs.is_empty() {
        bail!("bench-goals: no bench output (<bench>.txt) in {dir}");
    }
    let verdicts = bench_goals::judge(&outputs);
    write!(
        std::io::stdout().lock(),
        "{}",
        bench_goals::report(&verdicts)
    )?;
    let judged = verdicts
        .iter()
        .filter(|v| v.outcome != bench_goals::Outcome::Reported)
        .count();
    if !bench_goals::passed(&verdicts) {
        bail!("bench-goals: a goal was missed beyond its noise, or its result is missing");
    }
    writeln!(
        std::io::stdout().lock(),
        "bench-goals: {judged} goals of {} benches held",
        outputs.len()
    )?;
    Ok(())
}

/// `deploy-check`: the validator's own tests (broken manifests must fail), then deploy/*.yaml.
/// The validator is Python (`xtask/deploy/deploy_check.py`): PyYAML, jsonschema and
/// kubernetes-validate, which ships the Kubernetes JSON schemas, in the virtual environment
/// `scripts/test.sh` sets up (`$ENGINE_VENV`, default /var/tmp/engine-venv).
fn deploy_check(args: &[String]) -> Result<()> {
    let root = xtask::repo_root();
    let agones = match args {
        [] => root.join("../shared/agones"),
        [flag, dir] if flag == "--agones" => std::path::PathBuf::from(dir),
        other => bail!("deploy-check: unexpected arguments {other:?}\n\n{USAGE}"),
    };
    if !agones.join("crds.yaml").is_file() {
        bail!(
            "deploy-check: no Agones snapshot at {} (crds.yaml; pass --agones DIR)",
            agones.display()
        );
    }
    let venv = std::env::var_os("ENGINE_VENV")
        .map_or_else(|| "/var/tmp/engine-venv".into(), std::path::PathBuf::from);
    let python = venv.join("bin/python3");
    if !python.is_file() {
        bail!(
            "deploy-check: no Python at {} (scripts/test.sh creates the venv with \
             kubernetes-validate; or set ENGINE_VENV)",
            python.display()
        );
    }
    let script_dir = root.join("xtask/deploy");
    let status = std::process::Command::new(&python)
        .args(["-m", "unittest", "-q", "test_deploy_check"])
        .current_dir(&script_dir)
        .env("AGONES_DIR", &agones)
        .status()?;
    if !status.success() {
        bail!("deploy-check: the validator's own tests failed");
    }
    let mut manifests: Vec<_> = std::fs::read_dir(root.join("deploy"))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "yaml" || x == "yml"))
        .collect();
    manifests.sort();
    let status = std::process::Command::new(&python)
        .arg(script_dir.join("deploy_check.py"))
        .arg("--agones")
        .arg(&agones)
        .args(&manifests)
        .status()?;
    if !status.success() {
        bail!("deploy-check: deploy/ has invalid manifests");
    }
    Ok(())
}

fn run(args: &[String]) -> Result<()> {
    match args.first().map(String::as_str) {
        Some("gen-assets") => gen_assets(&args[1..]),
        Some("lock-policy") if args.len() == 1 => lock_policy(),
        Some("audit") => audit(&args[1..]),
        Some("bench-goals") if args.len() == 2 => bench_goals(&args[1]),
        Some("deploy-check") => deploy_check(&args[1..]),
        Some("help" | "-h" | "--help") => {
            writeln!(std::io::stdout().lock(), "{USAGE}")?;
            Ok(())
        }
        Some(other) => bail!("unknown subcommand '{other}'\n\n{USAGE}"),
        None => bail!("no subcommand given\n\n{USAGE}"),
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
