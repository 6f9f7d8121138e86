//! The HTML report in a real browser (issue 21): a short soak with a planted fault writes
//! `--report-html`; Debian's chromium, headless, loads it from disk (no network: the page must
//! not need any) and both dumps its DOM and takes a screenshot. The DOM must hold a drawn path
//! with a point per window for every plotted series, a legend entry for each, the violation
//! markers and the replay command; the screenshot must show the series' colours, the
//! violation markers' red and the legend, so the plots are really drawn, not just written.

use std::path::Path;
use std::process::Command;

mod common;

use common::{BIN, temp_dir};

const SERIES: [(&str, [u8; 3]); 9] = [
    ("p50", [0x1f, 0x77, 0xb4]),
    ("p99", [0xff, 0x7f, 0x0e]),
    ("max", [0xd6, 0x27, 0x28]),
    ("live heap", [0x2c, 0xa0, 0x2c]),
    ("resident", [0x94, 0x67, 0xbd]),
    ("bytes/s per client", [0x17, 0xbe, 0xcf]),
    ("connects", [0x2c, 0xa0, 0x2c]),
    ("disconnects", [0xd6, 0x27, 0x28]),
    ("players", [0x7f, 0x7f, 0x7f]),
];

fn chromium() -> &'static str {
    for c in ["chromium", "chromium-browser", "google-chrome"] {
        if Command::new(c)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
        {
            return c;
        }
    }
    panic!("no chromium: install Debian's `chromium` (scripts/test.sh does)");
}

fn browser(args: &[&str], page: &Path, home: &Path) -> std::process::Output {
    Command::new(chromium())
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--no-first-run",
            // Nothing may be fetched: the report must stand alone.
            "--host-resolver-rules=MAP * ~NOTFOUND",
        ])
        .args(args)
        .arg(format!("file://{}", page.display()))
        .env("HOME", home)
        .output()
        .expect("chromium runs")
}

/// The browser's DOM holds a drawn path for the series, with at least three points.
fn assert_drawn(dom: &str, name: &str) {
    let needle = format!("data-series=\"{name}\" d=\"M");
    let path = dom
        .split(&needle)
        .nth(1)
        .unwrap_or_else(|| panic!("no drawn path for {name} in the browser's DOM"));
    let points = 1 + path.split('"').next().unwrap().matches(" L").count();
    assert!(points >= 3, "{name}: {points} points");
}

#[test]
fn the_html_report_draws_its_plots_in_a_real_browser() {
    let dir = temp_dir("html");
    let page = dir.join("soak.html");
    let out = Command::new(BIN)
        .current_dir(&dir)
        .args([
            "run",
            "--bots",
            "3",
            "--duration",
            "16s",
            "--churn",
            "1",
            "--plant-fault",
            "600",
            "--max-tick-p99",
            "1000",
            "--max-tick",
            "1000",
            "--out-dir",
            "faults",
            "--report-html",
        ])
        .arg(&page)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(1),
        "the planted fault fails the run: {stdout}"
    );
    let html = std::fs::read_to_string(&page).expect("the HTML report");
    assert!(!html.contains("http://") && !html.contains("https://") && !html.contains("<script"));

    // The browser's DOM: every series drawn with a point per window, its legend, the markers.
    let dom = browser(&["--dump-dom"], &page, &dir);
    let dom = String::from_utf8_lossy(&dom.stdout).to_string();
    for (name, _) in SERIES {
        assert_drawn(&dom, name);
        assert!(
            dom.contains(&format!("class=\"legend-item\" data-series=\"{name}\"")),
            "no legend entry for {name}"
        );
    }
    assert!(
        dom.matches("class=\"violation\"").count() >= 5,
        "a marker per plot"
    );
    assert!(
        dom.contains("soak replay faults/violation-"),
        "the replay command"
    );

    // The screenshot: the series' colours and the markers' red are on the page.
    let shot = dir.join("soak.png");
    let s = browser(
        &[
            &format!("--screenshot={}", shot.display()),
            "--window-size=880,2200",
        ],
        &page,
        &dir,
    );
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let img = image::open(&shot).expect("the screenshot").to_rgb8();
    let count = |rgb: [u8; 3]| {
        img.pixels()
            .filter(|p| p.0.iter().zip(rgb).all(|(a, b)| a.abs_diff(b) <= 12))
            .count()
    };
    for (name, rgb) in SERIES {
        let n = count(rgb);
        assert!(n > 40, "{name}: {n} pixels of its colour on the screenshot");
    }
    let red = count([0xc6, 0x28, 0x28]);
    eprintln!("screenshot {}: violation red {red} px", shot.display());
    assert!(red > 40, "violation markers: {red} px");
}

/// A long soak killed with SIGKILL 30 s in leaves its rolling log; `soak resume-report`
/// rebuilds the report from it, says the run was cut short, and the rebuilt HTML page draws
/// every series in the browser.
#[test]
fn a_killed_soak_leaves_a_log_the_html_report_is_rebuilt_from() {
    let dir = temp_dir("killed");
    let mut child = Command::new(BIN)
        .current_dir(&dir)
        .args(["run", "--bots", "3", "--duration", "10m", "--churn", "1"])
        .args([
            "--max-tick-p99",
            "1000",
            "--max-tick",
            "1000",
            "--out-dir",
            "long",
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let log = dir.join("long/soak-log.jsonl");
    let started = std::time::Instant::now();
    std::thread::sleep(std::time::Duration::from_secs(30));
    // SIGKILL: no handler, no final report, nothing flushed at exit.
    child.kill().unwrap();
    let _ = child.wait();
    let text = std::fs::read_to_string(&log).expect("the rolling log");
    let samples = text.matches("\"kind\":\"sample\"").count();
    let secs = started.elapsed().as_secs_f64();
    assert!(samples >= 4, "{samples} samples in {secs:.0} s:\n{text}");
    assert!(text.matches("\"kind\":\"ticks\"").count() >= 3, "{text}");
    assert!(!text.contains("\"kind\":\"end\""), "killed before its end");

    let page = dir.join("rebuilt.html");
    let json = dir.join("rebuilt.json");
    let out = Command::new(BIN)
        .current_dir(&dir)
        .arg("resume-report")
        .arg(&log)
        .arg("--report-html")
        .arg(&page)
        .arg("--report")
        .arg(&json)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "a cut run fails: {stdout}");
    assert!(stdout.contains("cut short"), "{stdout}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["bots"].as_u64(), Some(3));
    assert_eq!(report["duration_s"].as_f64().map(|d| d < 40.0), Some(true));
    assert!(report["series"].as_array().unwrap().len() >= 4, "{report}");
    assert!(report["ticks"].as_u64().unwrap() > 600, "{report}");

    let dom = browser(&["--dump-dom"], &page, &dir);
    let dom = String::from_utf8_lossy(&dom.stdout).to_string();
    for (name, _) in SERIES {
        assert_drawn(&dom, name);
    }
    assert!(dom.contains("cut short"), "the page says so");
}
