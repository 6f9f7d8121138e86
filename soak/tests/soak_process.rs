//! The `soak` binary as CI and a developer run it: a short soak passes and writes its JSON
//! report; a planted fault fails the run, writes a reproduction file, and `soak replay`
//! reproduces it. Tick timings are not judged here (the test shares the machine with the rest
//! of the suite; CI's own soak judges them on a quiet machine): the runs are given thresholds
//! no tick can miss, and the test asserts on counts and states.

use std::process::Command;

mod common;

use common::{BIN, temp_dir};

#[test]
fn short_soak_passes_and_a_planted_fault_replays() {
    let dir = temp_dir("soak");
    let report = dir.join("report.json");
    let out = Command::new(BIN)
        .current_dir(&dir)
        .args([
            "run",
            "--bots",
            "4",
            "--duration",
            "8s",
            "--churn",
            "3",
            "--seed",
            "7",
            "--max-tick-p99",
            "1000",
            "--max-tick",
            "1000",
            "--report",
        ])
        .arg(&report)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("soak PASSED: 4 bots"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    // 480 ticks at 60 Hz in 8 s; a loaded machine may run fewer, but not a quarter of that.
    assert!(json["ticks"].as_u64().unwrap() > 120, "{json}");
    assert!(json["tick_p99_ms"].as_f64().unwrap() > 0.0);
    assert!(json["client_out_bytes_per_s_p50"].as_f64().unwrap() > 100.0);
    assert!(json["snapshots_received"].as_u64().unwrap() > 100);
    assert!(json["invariant_checks"].as_u64().unwrap() > 1000);
    assert_eq!(json["violations"].as_array().unwrap().len(), 0);
    assert!(json["memory_samples"].as_array().unwrap().len() >= 5);

    let out = Command::new(BIN)
        .current_dir(&dir)
        .args([
            "run",
            "--bots",
            "2",
            "--duration",
            "9s",
            "--plant-fault",
            "120",
            "--max-tick-p99",
            "1000",
            "--max-tick",
            "1000",
            "--out-dir",
            "faults",
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("FAILED"), "{stdout}");
    assert!(stdout.contains("fell below the map"), "{stdout}");
    let repro = std::fs::read_dir(dir.join("faults"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "repro"))
        .expect("a reproduction file");
    let out = Command::new(BIN)
        .arg("replay")
        .arg(&repro)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(text.contains("reproduced"), "{text}");
    assert!(text.contains("fell below the map"), "{text}");
}
