//! The soak's rolling log: one JSON object per line, appended and flushed as the run goes
//! (`<out-dir>/soak-log.jsonl` unless `--log` says otherwise), so a soak that crashes or is
//! killed still leaves its data up to that moment. `soak resume-report LOG` rebuilds the report
//! (JSON and HTML) from it: the whole report when the run ended and wrote its `end` line,
//! otherwise one assembled from what the log holds, marked as cut short.
//!
//! Lines, by `kind`:
//! - `start`: the run's settings (a report with only them filled: bots, scripts, seed, the
//!   planned duration, tick rate and budget, thresholds, impairment, bandwidth cap);
//! - `sample`: a series window's sampled state (memory, traffic, RTT, players) and the bots'
//!   connections and drops so far;
//! - `ticks`: a closed series window's tick times and violations;
//! - `violation`: each violation as it is found (the first hundred);
//! - `end`: the final, judged report.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tracing::warn;

use crate::invariants::Violation;
use crate::report::{SeriesPoint, SoakReport, Thresholds, TickWindow, assemble_series};

/// One line of the log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum LogLine {
    Start {
        report: Box<SoakReport>,
    },
    Sample {
        window: u64,
        point: SeriesPoint,
        connects: u64,
        drops: u64,
    },
    Ticks {
        window: u64,
        ticks: TickWindow,
    },
    Violation {
        violation: Violation,
    },
    End {
        report: Box<SoakReport>,
    },
}

/// Appends lines to the log, flushing each; after a write error it warns once and stops (the
/// soak goes on without its log).
#[derive(Debug)]
pub struct LogWriter {
    path: PathBuf,
    file: Option<std::fs::File>,
}

impl LogWriter {
    /// Creates (truncates) the log.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        Ok(Self {
            path: path.to_path_buf(),
            file: Some(std::fs::File::create(path)?),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn write(&mut self, line: &LogLine) {
        let Some(file) = self.file.as_mut() else {
            return;
        };
        let mut text = serde_json::to_string(line).expect("plain data serialises");
        text.push('\n');
        if let Err(e) = file.write_all(text.as_bytes()).and_then(|()| file.flush()) {
            warn!(error = %e, log = %self.path.display(), "the soak log could not be written; going on without it");
            self.file = None;
        }
    }
}

/// What [`rebuild`] read.
#[derive(Debug, Clone, PartialEq)]
pub struct Rebuilt {
    pub report: SoakReport,
    /// The run wrote its final report (it was not cut short).
    pub complete: bool,
    /// Lines that did not parse (a line cut by the kill, or damage), skipped.
    pub skipped_lines: Vec<usize>,
}

/// Rebuilds the report from a log: the final report when it is there, else one assembled from
/// the settings, samples, tick windows and violations the log holds, judged against its
/// thresholds, with a failure saying the run was cut short and where.
pub fn rebuild(text: &str, source: &str) -> Result<Rebuilt, String> {
    let mut start: Option<SoakReport> = None;
    let mut samples: Vec<(u64, SeriesPoint, u64, u64)> = Vec::new();
    let mut ticks: BTreeMap<u64, TickWindow> = BTreeMap::new();
    let mut violations = Vec::new();
    let mut skipped_lines = Vec::new();
    for (n, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<LogLine>(line) {
            Ok(LogLine::Start { report }) => start = Some(*report),
            Ok(LogLine::Sample {
                window,
                point,
                connects,
                drops,
            }) => samples.push((window, point, connects, drops)),
            Ok(LogLine::Ticks { window, ticks: t }) => {
                ticks.insert(window, t);
            }
            Ok(LogLine::Violation { violation }) => violations.push(violation),
            Ok(LogLine::End { report }) => {
                return Ok(Rebuilt {
                    report: *report,
                    complete: true,
                    skipped_lines,
                });
            }
            Err(_) => skipped_lines.push(n + 1),
        }
    }
    let mut report = start.ok_or_else(|| {
        format!("{source}: no `start` line: not a soak log, or it was cut before its first line")
    })?;
    samples.sort_by_key(|s| s.0);
    let planned = report.duration_s;
    let warmup = report.warmup_s;
    report.series = assemble_series(&samples, &ticks);
    report.duration_s = samples.last().map_or(0.0, |s| s.1.t);
    // Tick statistics from the windows after warm-up: exact ticks counted, the median of the
    // windows' medians weighted by ticks, the worst window's p99 and the longest tick.
    let judged: Vec<&SeriesPoint> = report.series.iter().filter(|p| p.t >= warmup).collect();
    let n: u64 = judged.iter().map(|p| u64::from(p.ticks)).sum();
    report.ticks = report.series.iter().map(|p| u64::from(p.ticks)).sum();
    report.tick_p50_ms = judged
        .iter()
        .map(|p| p.tick_p50_ms * f64::from(p.ticks))
        .sum::<f64>()
        / n.max(1) as f64;
    report.tick_p99_ms = judged.iter().map(|p| p.tick_p99_ms).fold(0.0, f64::max);
    report.tick_max_ms = judged.iter().map(|p| p.tick_max_ms).fold(0.0, f64::max);
    report.memory_samples = report.series.iter().map(|p| (p.t, p.rss_bytes)).collect();
    report.heap_samples = report
        .series
        .iter()
        .filter(|p| p.heap_bytes > 0)
        .map(|p| (p.t, p.heap_bytes))
        .collect();
    let outs: Vec<f64> = report.series.iter().map(|p| p.out_bytes_per_s).collect();
    report.client_out_bytes_per_s_p50 = crate::report::percentile(&outs, 50.0);
    report.client_out_bytes_per_s_p99 = crate::report::percentile(&outs, 99.0);
    report.connects = report.series.iter().map(|p| p.connects).sum();
    report.disconnects = report.series.iter().map(|p| p.disconnects).sum();
    report.players_max = report.series.iter().map(|p| p.players).max().unwrap_or(0);
    report.violations = violations;
    report.fit_memory();
    report.cut_short = Some(format!(
        "the run was cut short: its log ends {:.0} s into a planned {planned:.0} s, with no \
         final report (rebuilt from {source}; tick figures are per-window, CPU times and the \
         slowest ticks were not logged)",
        report.duration_s
    ));
    let thresholds: Thresholds = report.thresholds;
    report.evaluate(thresholds);
    Ok(Rebuilt {
        report,
        complete: false,
        skipped_lines,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(t: f64, heap: u64) -> SeriesPoint {
        SeriesPoint {
            t,
            heap_bytes: heap,
            rss_bytes: heap * 2,
            out_bytes_per_s: 5000.0 + t,
            players: 4,
            ..SeriesPoint::default()
        }
    }

    fn log_of(lines: &[LogLine]) -> String {
        lines
            .iter()
            .map(|l| serde_json::to_string(l).unwrap() + "\n")
            .collect()
    }

    #[test]
    fn a_cut_log_rebuilds_its_series_and_says_it_was_cut() {
        let start = SoakReport {
            bots: 4,
            duration_s: 600.0,
            warmup_s: 10.0,
            tick_rate: 60,
            tick_budget_ms: 16.7,
            thresholds: Thresholds::default(),
            ..SoakReport::default()
        };
        let mut lines = vec![LogLine::Start {
            report: Box::new(start),
        }];
        for w in 0..8u64 {
            lines.push(LogLine::Sample {
                window: w,
                point: point(w as f64 * 5.0, 100_000_000),
                connects: 4 + w,
                drops: w,
            });
            lines.push(LogLine::Ticks {
                window: w,
                ticks: TickWindow {
                    ticks: 300,
                    p50: 0.5,
                    p99: 1.0 + w as f64 * 0.1,
                    max: 2.0,
                    violations: 0,
                },
            });
        }
        let mut text = log_of(&lines);
        // The kill cut the last line in half.
        text.push_str("{\"kind\":\"sample\",\"window\":8,\"po");
        let r = rebuild(&text, "log").unwrap();
        assert!(!r.complete);
        assert_eq!(r.skipped_lines, vec![lines.len() + 1]);
        assert_eq!(r.report.series.len(), 8);
        assert_eq!(r.report.duration_s, 35.0);
        assert_eq!(r.report.ticks, 8 * 300);
        assert!((r.report.tick_p99_ms - 1.7).abs() < 1e-9);
        assert_eq!(r.report.connects, 11);
        assert_eq!(r.report.disconnects, 7);
        assert!(
            r.report.failures[0].contains("cut short"),
            "{:?}",
            r.report.failures
        );
        assert!(r.report.failures[0].contains("35 s into a planned 600 s"));
        assert!(!r.report.passed());
        // With its end line, the final report as it was.
        let mut done = SoakReport {
            bots: 4,
            ..SoakReport::default()
        };
        done.failures.clear();
        lines.push(LogLine::End {
            report: Box::new(done.clone()),
        });
        let r = rebuild(&log_of(&lines), "log").unwrap();
        assert!(r.complete);
        assert_eq!(r.report, done);
        assert!(
            rebuild("garbage\n", "x")
                .unwrap_err()
                .contains("no `start` line")
        );
    }

    #[test]
    fn the_writer_appends_one_flushed_line_per_call() {
        let dir = std::env::temp_dir().join(format!("engine-soak-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("log.jsonl");
        let mut w = LogWriter::create(&path).unwrap();
        w.write(&LogLine::Ticks {
            window: 3,
            ticks: TickWindow::default(),
        });
        // Readable before the writer is dropped: flushed.
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 1);
        assert!(
            text.starts_with("{\"kind\":\"ticks\",\"window\":3"),
            "{text}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
