//! The void map's soak (issue 15, "maps from the real world"): 16 bots wander for 60 s over
//! the generated void map (`engine_soak::void_map`: platforms, gaps and ramps over nothing,
//! open on every side), through the `soak` binary as a developer runs it. They walk off inner
//! and outer edges; every fall must end in a death at the kill height, counted in the report,
//! with no invariant broken: nobody alive below the map or outside its horizontal bounds for
//! longer or farther than a fall explains, nobody stuck, inside geometry or through it. Tick
//! timings are not judged here (the test shares the machine with the rest of the suite; CI's
//! own soak judges them on a quiet machine); the verdict on everything else is the soak's.

use std::path::Path;
use std::process::Command;

mod common;

use common::{BIN, temp_dir};

#[test]
fn sixteen_bots_for_a_minute_on_the_void_map_fall_off_edges_and_break_nothing() {
    let dir = temp_dir("void");
    let report = dir.join("report.json");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../assets/soak/random_walk.txt");
    let out = Command::new(BIN)
        .current_dir(&dir)
        .args([
            "run",
            "--map",
            engine_soak::void_map::VOID_MAP_NAME,
            "--script",
        ])
        .arg(&script)
        .args([
            "--bots",
            "16",
            "--duration",
            "60s",
            "--seed",
            "15",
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
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.contains("soak PASSED: 16 bots"), "{stdout}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(json["bots"].as_u64(), Some(16), "{stdout}");
    assert_eq!(
        json["scripts"],
        serde_json::json!(["random walk"]),
        "{stdout}"
    );
    assert!(json["duration_s"].as_f64().unwrap() >= 60.0, "{stdout}");
    // 3600 ticks at 60 Hz in 60 s; a loaded machine may run fewer, but not half of that.
    assert!(json["ticks"].as_u64().unwrap() > 1800, "{stdout}");
    // Every bot in game for most of the run: 16 bodies checked on most ticks.
    assert!(
        json["invariant_checks"].as_u64().unwrap() > 16 * 1800,
        "{stdout}"
    );
    assert_eq!(json["violations"].as_array().unwrap().len(), 0, "{stdout}");
    assert_eq!(json["panics"].as_u64(), Some(0), "{stdout}");
    // The bots did walk off edges, outer ones too: the out-of-bounds rule was exercised on
    // every one of those falls, and none of them broke it.
    let falls = json["falls_out_of_world"].as_u64().unwrap();
    let outside = json["falls_outside_bounds"].as_u64().unwrap();
    assert!(falls > 0 && outside > 0 && outside <= falls, "{stdout}");
    // The slowest ticks are named, slowest first, the first being the CPU maximum, each with
    // its split and what happened in it (issue 16: an outlier must be traceable).
    let slow = json["slowest_ticks"].as_array().unwrap();
    assert!((1..=5).contains(&slow.len()), "{stdout}");
    let cpu = |t: &serde_json::Value| t["cpu_ms"].as_f64().unwrap();
    assert!(
        slow.windows(2).all(|w| cpu(&w[0]) >= cpu(&w[1])),
        "{stdout}"
    );
    assert_eq!(cpu(&slow[0]), json["tick_cpu_max_ms"].as_f64().unwrap());
    for t in slow {
        let tick = t["tick"].as_u64().unwrap();
        assert!(
            tick > 0 && tick <= json["ticks"].as_u64().unwrap() + 1,
            "{t}"
        );
        let (wall, sim, rep) = (
            t["wall_ms"].as_f64().unwrap(),
            t["simulate_ms"].as_f64().unwrap(),
            t["replicate_ms"].as_f64().unwrap(),
        );
        assert!(sim > 0.0 && rep >= 0.0 && sim + rep <= wall + 1e-6, "{t}");
        assert!(t["players"].as_u64().unwrap() <= 16, "{t}");
    }
    assert!(stdout.contains("slow tick #"), "{stdout}");
    eprintln!("{stdout}");
    // Kept when the test fails: the report and any reproduction file are in it.
    let _ = std::fs::remove_dir_all(&dir);
}
