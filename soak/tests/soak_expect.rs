//! Expectations in bot scripts, end to end through the `soak` binary: a script expecting its
//! bot to reach a ledge no jump reaches fails the soak, naming the script's line, and `soak
//! replay` of its reproduction fails it again on the same tick; the same script with a height
//! a jump does reach passes. Tick timings are not judged (see `soak_process.rs`).

use std::path::Path;
use std::process::{Command, Output};

mod common;

use common::{BIN, temp_dir};

/// The script, expecting the bot's feet above `height` within 4 s of jumping on open floor.
fn ledge_script(height: f64) -> String {
    format!(
        "name ledge\n\
         goto 0 -13 run timeout 15s\n\
         expect height above {height} by 4s\n\
         repeat {{\n  jump\n  wait 700ms\n}}\n"
    )
}

fn soak(dir: &Path, script: &Path, seed: u32, out_dir: &str) -> (Output, serde_json::Value) {
    let report = dir.join(format!("{out_dir}.json"));
    let out = Command::new(BIN)
        .current_dir(dir)
        .args(["run", "--bots", "1", "--duration", "22s", "--churn", "0"])
        .args(["--seed", &seed.to_string(), "--out-dir", out_dir])
        .args(["--max-tick-p99", "1000", "--max-tick", "1000", "--script"])
        .arg(script)
        .arg("--report")
        .arg(&report)
        .output()
        .unwrap();
    let json = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    (out, json)
}

/// Runs until the expectation was judged rather than voided (a soldier's shots can kill the
/// bot before its window ends; that voids it), at most three seeds.
fn judged(dir: &Path, script: &Path, out_dir: &str) -> (Output, serde_json::Value) {
    let mut last = None;
    for seed in [11, 12, 13] {
        let (out, json) = soak(dir, script, seed, &format!("{out_dir}-{seed}"));
        let e = &json["expectations"];
        if e["passed"].as_u64().unwrap() + e["failed"].as_u64().unwrap() >= 1 {
            return (out, json);
        }
        last = Some(json);
    }
    panic!("the expectation was never judged: {}", last.unwrap());
}

#[test]
fn an_unreachable_ledge_fails_names_its_line_and_replays_and_a_reachable_one_passes() {
    let dir = temp_dir("expect");
    // A jump lifts the feet 1.27 m: 3.5 m is out of reach, 0.8 m is not.
    let unreachable = dir.join("ledge.txt");
    std::fs::write(&unreachable, ledge_script(3.5)).unwrap();
    let (out, json) = judged(&dir, &unreachable, "unreachable");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "{stdout}");
    assert!(stdout.contains("FAILED"), "{stdout}");
    assert!(
        stdout.contains("ledge.txt:3"),
        "the failure names the line: {stdout}"
    );
    assert!(
        stdout.contains("its feet were never above 3.50 m within 4.00 s"),
        "{stdout}"
    );
    let e = &json["expectations"];
    assert_eq!(e["failed"].as_u64(), Some(1), "{json}");
    assert_eq!(e["passed"].as_u64(), Some(0), "{json}");
    let v = &json["violations"][0]["Expectation"];
    assert_eq!(v["line"].as_u64(), Some(3), "{json}");
    assert_eq!(v["text"].as_str(), Some("expect height above 3.5 by 4s"));
    // It jumped: the highest its feet got is a jump's height, and it is reported.
    let reason = v["reason"].as_str().unwrap();
    let highest: f64 = reason
        .rsplit("highest ")
        .next()
        .unwrap()
        .trim_end_matches(" m")
        .parse()
        .unwrap();
    assert!((1.0..1.4).contains(&highest), "{reason}");
    let repro = json["repro_file"].as_str().expect("a reproduction file");
    let out = Command::new(BIN)
        .current_dir(&dir)
        .arg("replay")
        .arg(repro)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("reproduced"), "{text}");
    assert!(text.contains("ledge.txt:3"), "{text}");

    let reachable = dir.join("low.txt");
    std::fs::write(&reachable, ledge_script(0.8)).unwrap();
    let (out, json) = judged(&dir, &reachable, "reachable");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    assert!(stdout.contains("soak PASSED"), "{stdout}");
    let e = &json["expectations"];
    assert_eq!(e["passed"].as_u64(), Some(1), "{json}");
    assert_eq!(e["failed"].as_u64(), Some(0), "{json}");
    assert_eq!(json["violations"].as_array().unwrap().len(), 0);
}
