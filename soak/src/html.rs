//! The soak report as one self-contained HTML file (`soak run --report-html FILE`): readable
//! offline, no script and nothing fetched. Inline SVG plots of the run over time, one point per
//! 5 s window (tick time p50 / p99 / max against the budget, live heap and resident memory,
//! outbound bytes per second per client, round-trip time, connects and disconnects, players),
//! with every violation marked on each plot; the thresholds with their verdicts; the violations
//! with the command that replays the first one.
//!
//! Each plotted line is a `<path class="series" data-series="NAME">`, each legend entry a
//! `<g class="legend-item" data-series="NAME">`, each violation a `<line class="violation">`:
//! what the browser test checks.

use std::fmt::Write as _;

use crate::report::{SeriesPoint, SoakReport};

const W: f64 = 760.0;
const H: f64 = 230.0;
const LEFT: f64 = 64.0;
const RIGHT: f64 = 14.0;
const TOP: f64 = 30.0;
const BOTTOM: f64 = 34.0;

/// One plotted line.
struct Line<'a> {
    name: &'a str,
    color: &'a str,
    value: fn(&SeriesPoint) -> f64,
}

/// `text` safe inside HTML (and SVG) text and attribute values.
fn esc(text: &str) -> String {
    let mut s = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => s.push_str("&amp;"),
            '<' => s.push_str("&lt;"),
            '>' => s.push_str("&gt;"),
            '"' => s.push_str("&quot;"),
            '\'' => s.push_str("&#39;"),
            c => s.push(c),
        }
    }
    s
}

/// A round step for about `n` ticks over `0..max`.
fn nice_step(max: f64, n: f64) -> f64 {
    let raw = (max / n).max(1e-9);
    let mag = 10f64.powf(raw.log10().floor());
    let norm = raw / mag;
    let nice = if norm <= 1.0 {
        1.0
    } else if norm <= 2.0 {
        2.0
    } else if norm <= 5.0 {
        5.0
    } else {
        10.0
    };
    nice * mag
}

fn number(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// One plot: `lines` over the series, a dashed `limit` line when given, the violations as
/// red vertical lines.
fn chart(
    out: &mut String,
    title: &str,
    unit: &str,
    series: &[SeriesPoint],
    lines: &[Line<'_>],
    limit: Option<(f64, &str)>,
    violations: &[f64],
) {
    let t_max = series
        .iter()
        .map(|p| p.t)
        .chain(violations.iter().copied())
        .fold(0.0, f64::max)
        .max(1.0);
    let y_data = series
        .iter()
        .flat_map(|p| lines.iter().map(move |l| (l.value)(p)))
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let y_max = (y_data.max(limit.map_or(0.0, |l| l.0)) * 1.1).max(1e-6);
    let (pw, ph) = (W - LEFT - RIGHT, H - TOP - BOTTOM);
    let x = |t: f64| LEFT + t / t_max * pw;
    let y = |v: f64| TOP + ph - (v / y_max).clamp(0.0, 1.0) * ph;
    let _ = writeln!(
        out,
        "<figure><svg class=\"chart\" viewBox=\"0 0 {W} {H}\" width=\"{W}\" height=\"{H}\" \
         role=\"img\" aria-label=\"{t}\"><title>{t}</title>",
        t = esc(title)
    );
    let _ = writeln!(
        out,
        "<text class=\"title\" x=\"{LEFT}\" y=\"18\">{} ({})</text>",
        esc(title),
        esc(unit)
    );
    // Axes, grid and labels.
    let ystep = nice_step(y_max, 4.0);
    let mut v = 0.0;
    while v <= y_max + 1e-9 {
        let _ = writeln!(
            out,
            "<line class=\"grid\" x1=\"{LEFT}\" x2=\"{:.1}\" y1=\"{:.1}\" y2=\"{:.1}\"/>\
             <text class=\"tick\" x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
            W - RIGHT,
            y(v),
            y(v),
            LEFT - 6.0,
            y(v) + 4.0,
            number(v)
        );
        v += ystep;
    }
    let minutes = t_max > 300.0;
    let span = if minutes { t_max / 60.0 } else { t_max };
    let xstep = nice_step(span, 6.0);
    let mut s = 0.0;
    while s <= span + 1e-9 {
        let t = if minutes { s * 60.0 } else { s };
        let _ = writeln!(
            out,
            "<text class=\"tick\" x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}{}</text>",
            x(t),
            H - BOTTOM + 16.0,
            number(s),
            if minutes { " min" } else { " s" }
        );
        s += xstep;
    }
    let _ = writeln!(
        out,
        "<line class=\"axis\" x1=\"{LEFT}\" x2=\"{LEFT}\" y1=\"{TOP}\" y2=\"{:.1}\"/>\
         <line class=\"axis\" x1=\"{LEFT}\" x2=\"{:.1}\" y1=\"{:.1}\" y2=\"{:.1}\"/>",
        TOP + ph,
        W - RIGHT,
        TOP + ph,
        TOP + ph
    );
    if let Some((value, name)) = limit {
        let _ = writeln!(
            out,
            "<line class=\"limit\" x1=\"{LEFT}\" x2=\"{:.1}\" y1=\"{:.1}\" y2=\"{:.1}\"><title>{}</title></line>",
            W - RIGHT,
            y(value),
            y(value),
            esc(name)
        );
    }
    for &t in violations {
        let _ = writeln!(
            out,
            "<line class=\"violation\" x1=\"{:.1}\" x2=\"{:.1}\" y1=\"{TOP}\" y2=\"{:.1}\"><title>violation at {:.1} s</title></line>",
            x(t),
            x(t),
            TOP + ph,
            t
        );
    }
    for l in lines {
        let mut d = String::new();
        for (i, p) in series.iter().enumerate() {
            let v = (l.value)(p);
            if !v.is_finite() {
                continue;
            }
            let _ = write!(
                d,
                "{}{:.1} {:.1}",
                if i == 0 { "M" } else { " L" },
                x(p.t),
                y(v)
            );
        }
        let _ = writeln!(
            out,
            "<path class=\"series\" data-series=\"{n}\" d=\"{d}\" stroke=\"{c}\" fill=\"none\" \
             stroke-width=\"2\"><title>{n}</title></path>",
            n = esc(l.name),
            c = l.color
        );
    }
    // The legend, top right.
    let mut lx = W - RIGHT - 10.0;
    for l in lines.iter().rev() {
        let width = 26.0 + 7.0 * l.name.len() as f64;
        lx -= width;
        let _ = writeln!(
            out,
            "<g class=\"legend-item\" data-series=\"{n}\"><rect x=\"{lx:.1}\" y=\"8\" width=\"14\" \
             height=\"10\" fill=\"{c}\"/><text x=\"{:.1}\" y=\"17\">{n}</text></g>",
            lx + 18.0,
            n = esc(l.name),
            c = l.color
        );
    }
    let _ = writeln!(out, "</svg></figure>");
}

const STYLE: &str = "body{font:14px/1.4 system-ui,sans-serif;margin:24px;color:#222;max-width:820px}\
h1{font-size:22px}h2{font-size:17px;margin-top:28px}table{border-collapse:collapse}\
td,th{border:1px solid #ccc;padding:3px 8px;text-align:left}.pass{color:#1a7f37;font-weight:600}\
.fail{color:#c62828;font-weight:600}figure{margin:10px 0}svg text{font:11px sans-serif;fill:#333}\
svg .title{font-size:13px;font-weight:600}.grid{stroke:#e6e6e6}.axis{stroke:#555}\
.limit{stroke:#555;stroke-dasharray:6 4}.violation{stroke:#c62828;stroke-width:1.5;stroke-dasharray:3 2}\
code{background:#f3f3f3;padding:1px 4px}";

/// The report as a self-contained HTML page.
pub fn render(r: &SoakReport) -> String {
    let mut out = String::new();
    let verdict = if r.passed() { "PASSED" } else { "FAILED" };
    let _ = writeln!(
        out,
        "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>Soak {verdict}: \
         {} bots, {:.0} s</title><style>{STYLE}</style></head><body>",
        r.bots, r.duration_s
    );
    let _ = writeln!(
        out,
        "<h1>Soak <span class=\"{}\">{verdict}</span>: {} bots, {:.0} s, seed {}</h1>",
        if r.passed() { "pass" } else { "fail" },
        r.bots,
        r.duration_s,
        r.seed
    );
    let _ = writeln!(
        out,
        "<p>Scripts: {}. Tick rate {} Hz (budget {:.2} ms), {} ticks, warm-up {:.0} s. Link: \
         {:.0} ms latency, {:.0} ms jitter, {:.1}% loss.</p>",
        esc(&r.scripts.join(", ")),
        r.tick_rate,
        r.tick_budget_ms,
        r.ticks,
        r.warmup_s,
        r.latency_ms,
        r.jitter_ms,
        r.loss * 100.0
    );
    if let Some(why) = &r.cut_short {
        let _ = writeln!(out, "<p class=\"fail\">{}</p>", esc(why));
    }
    let violations: Vec<f64> = r
        .violations
        .iter()
        .map(|v| v.tick() as f64 / f64::from(r.tick_rate.max(1)))
        .collect();
    let s = &r.series;
    let _ = writeln!(out, "<h2>Over time</h2>");
    chart(
        &mut out,
        "Tick time per 5 s",
        "ms",
        s,
        &[
            Line {
                name: "p50",
                color: "#1f77b4",
                value: |p| p.tick_p50_ms,
            },
            Line {
                name: "p99",
                color: "#ff7f0e",
                value: |p| p.tick_p99_ms,
            },
            Line {
                name: "max",
                color: "#d62728",
                value: |p| p.tick_max_ms,
            },
        ],
        Some((r.tick_budget_ms, "tick budget")),
        &violations,
    );
    chart(
        &mut out,
        "Memory",
        "MiB",
        s,
        &[
            Line {
                name: "live heap",
                color: "#2ca02c",
                value: |p| p.heap_bytes as f64 / 1048576.0,
            },
            Line {
                name: "resident",
                color: "#9467bd",
                value: |p| p.rss_bytes as f64 / 1048576.0,
            },
        ],
        None,
        &violations,
    );
    chart(
        &mut out,
        "Outbound per client",
        "KiB/s",
        s,
        &[Line {
            name: "bytes/s per client",
            color: "#17becf",
            value: |p| p.out_bytes_per_s / 1024.0,
        }],
        (r.bandwidth_cap > 0).then(|| (f64::from(r.bandwidth_cap) / 1024.0, "bandwidth cap")),
        &violations,
    );
    chart(
        &mut out,
        "Round-trip time",
        "ms",
        s,
        &[
            Line {
                name: "p50",
                color: "#1f77b4",
                value: |p| p.rtt_ms_p50,
            },
            Line {
                name: "max",
                color: "#d62728",
                value: |p| p.rtt_ms_max,
            },
        ],
        None,
        &violations,
    );
    chart(
        &mut out,
        "Connections per 5 s, and players",
        "count",
        s,
        &[
            Line {
                name: "connects",
                color: "#2ca02c",
                value: |p| p.connects as f64,
            },
            Line {
                name: "disconnects",
                color: "#d62728",
                value: |p| p.disconnects as f64,
            },
            Line {
                name: "players",
                color: "#7f7f7f",
                value: |p| p.players as f64,
            },
        ],
        None,
        &violations,
    );
    let _ = writeln!(
        out,
        "<h2>Thresholds</h2><table><tr><th>check</th><th>measured</th><th>limit</th><th>verdict</th></tr>"
    );
    for c in r.checks(r.thresholds) {
        let _ = writeln!(
            out,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td class=\"{}\">{}</td></tr>",
            esc(&c.name),
            esc(&c.measured),
            esc(&c.limit),
            if c.passed { "pass" } else { "fail" },
            if c.passed { "pass" } else { "FAIL" }
        );
    }
    let _ = writeln!(out, "</table><h2>Summary</h2><table>");
    let rows = [
        (
            "tick p50 / p99 / max (wall)",
            format!(
                "{:.2} / {:.2} / {:.2} ms",
                r.tick_p50_ms, r.tick_p99_ms, r.tick_max_ms
            ),
        ),
        (
            "tick CPU p99 / max",
            format!("{:.2} / {:.2} ms", r.tick_cpu_p99_ms, r.tick_cpu_max_ms),
        ),
        (
            "live heap / resident growth",
            format!(
                "{:.2}% / {:.2}%",
                r.heap_growth * 100.0,
                r.memory_growth * 100.0
            ),
        ),
        (
            "outbound per client p50 / p99",
            format!(
                "{:.0} / {:.0} B/s",
                r.client_out_bytes_per_s_p50, r.client_out_bytes_per_s_p99
            ),
        ),
        (
            "round trip p50 / p99",
            format!("{:.1} / {:.1} ms", r.rtt_ms_p50, r.rtt_ms_p99),
        ),
        (
            "connects / disconnects (unexpected)",
            format!(
                "{} / {} ({})",
                r.connects, r.disconnects, r.unexpected_disconnects
            ),
        ),
        (
            "players at once / slots / refused",
            format!("{} / {} / {}", r.players_max, r.max_players, r.refused_full),
        ),
        (
            "invariant checks / falls out of the world",
            format!("{} / {}", r.invariant_checks, r.falls_out_of_world),
        ),
        (
            "expectations passed / failed / void of started",
            format!(
                "{} / {} / {} of {}",
                r.expectations.passed,
                r.expectations.failed,
                r.expectations.voided,
                r.expectations.started
            ),
        ),
        (
            "inputs sent / dropped by the server",
            format!("{} / {}", r.inputs_sent, r.inputs_dropped_by_server),
        ),
    ];
    for (k, v) in rows {
        let _ = writeln!(out, "<tr><td>{}</td><td>{}</td></tr>", esc(k), esc(&v));
    }
    if let Some(target) = &r.target {
        let verdict = r.server_verdict.as_ref().map_or_else(
            || "not run (the target has no --soak-invariants)".to_string(),
            |v| format!("{} violations in {} checks", v.violations, v.checks),
        );
        for (k, v) in [
            ("target server", target.clone()),
            ("server invariants", verdict),
        ] {
            let _ = writeln!(out, "<tr><td>{}</td><td>{}</td></tr>", esc(k), esc(&v));
        }
        for text in &r.client_expectation_failures {
            let _ = writeln!(
                out,
                "<tr><td>expectation (client side)</td><td>{}</td></tr>",
                esc(text)
            );
        }
        for (_, _, text) in r.server_verdict.iter().flat_map(|v| v.first.iter()) {
            let _ = writeln!(
                out,
                "<tr><td>server violation</td><td>{}</td></tr>",
                esc(text)
            );
        }
    }
    let _ = writeln!(out, "</table><h2>Violations ({})</h2>", r.violations.len());
    if r.violations.is_empty() {
        let _ = writeln!(out, "<p>None.</p>");
    } else {
        let _ = writeln!(out, "<ol class=\"violations\">");
        for (v, t) in r.violations.iter().zip(&violations) {
            let _ = writeln!(out, "<li>at {t:.1} s: {}</li>", esc(&v.to_string()));
        }
        let _ = writeln!(out, "</ol>");
        if let Some(f) = &r.repro_file {
            let _ = writeln!(
                out,
                "<p>Replay the first: <code>soak replay {f}</code>; as a demo: <code>soak replay \
                 {f} --demo violation.edemo</code>, then <code>client --demo violation.edemo</code>.</p>",
                f = esc(f)
            );
        }
    }
    let _ = writeln!(out, "</body></html>");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report() -> SoakReport {
        let mut r = SoakReport {
            bots: 4,
            scripts: vec!["<evil> & \"name\"".into()],
            tick_rate: 60,
            tick_budget_ms: 16.67,
            duration_s: 60.0,
            ticks: 3600,
            bandwidth_cap: 40_000,
            ..SoakReport::default()
        };
        r.series = (1..=12u32)
            .map(|i| SeriesPoint {
                t: f64::from(i) * 5.0,
                ticks: 300,
                tick_p50_ms: 0.5 + 0.01 * f64::from(i),
                tick_p99_ms: 1.5,
                tick_max_ms: 3.0 + f64::from(i % 3),
                heap_bytes: 40 << 20,
                rss_bytes: 90 << 20,
                out_bytes_per_s: 9000.0,
                rtt_ms_p50: 1.0,
                rtt_ms_max: 4.0,
                connects: u64::from(i % 2),
                disconnects: u64::from(i % 3 == 0),
                players: 4,
                violations: 0,
            })
            .collect();
        r.evaluate(crate::report::Thresholds::default());
        r
    }

    #[test]
    fn every_series_has_a_path_and_a_legend_and_text_is_escaped() {
        let html = render(&report());
        for name in [
            "p50",
            "p99",
            "max",
            "live heap",
            "resident",
            "bytes/s per client",
            "connects",
            "disconnects",
            "players",
        ] {
            let path = format!("<path class=\"series\" data-series=\"{name}\" d=\"M");
            assert!(html.contains(&path), "no path for {name}");
            assert!(
                html.contains(&format!("<g class=\"legend-item\" data-series=\"{name}\">")),
                "no legend for {name}"
            );
        }
        // 12 points: an M and 11 Ls in each path.
        let first = html.split("data-series=\"p99\" d=\"").nth(1).unwrap();
        let d = first.split('"').next().unwrap();
        assert_eq!(d.matches(" L").count(), 11, "{d}");
        assert!(!html.contains("<evil>") && html.contains("&lt;evil&gt; &amp; &quot;name&quot;"));
        assert!(
            !html.contains("<script") && !html.contains("http://") && !html.contains("https://")
        );
        assert!(html.contains("class=\"pass\">pass"));
    }

    #[test]
    fn failures_and_violations_show_with_the_replay_command() {
        let mut r = report();
        r.violations.push(crate::invariants::Violation::BelowMap {
            tick: 1800,
            entity: engine_protocol::EntityId {
                index: 3,
                generation: 1,
            },
            y: -120.0,
        });
        r.repro_file = Some("soak-out/violation-1800.repro".into());
        r.evaluate(crate::report::Thresholds::default());
        let html = render(&r);
        assert!(html.contains("Soak <span class=\"fail\">FAILED"));
        assert!(html.contains("class=\"fail\">FAIL"));
        assert!(
            html.contains("<line class=\"violation\""),
            "violation marker"
        );
        assert!(html.contains("at 30.0 s:"));
        assert!(html.contains("soak replay soak-out/violation-1800.repro"));
    }
}
