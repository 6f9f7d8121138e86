//! Soaking a server that is already running (`soak run --target HOST:PORT --cert-hash …
//! --target-metrics HOST:PORT`): the server's side of the verdict read from its Prometheus
//! endpoint — its tick times (the `engine_tick_seconds` histogram between two scrapes), its
//! live heap, and, when it runs `--soak-invariants`, the invariants it checked and broke on the
//! authoritative world. [`fetch`] is a plain HTTP/1.0 GET; [`Scrape::parse`] reads the text
//! format, ignoring what it does not know.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

use serde::{Deserialize, Serialize};

/// What one scrape of the target's `/metrics` said.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scrape {
    /// `engine_tick_seconds` buckets: (upper bound in seconds, cumulative count).
    pub buckets: Vec<(f64, u64)>,
    pub ticks: u64,
    /// Longest tick since the server started, seconds.
    pub tick_max_s: f64,
    pub tick_budget_s: f64,
    pub heap_bytes: Option<u64>,
    pub players: Option<u64>,
    /// The soak invariants, when the server runs them.
    pub soak: Option<ServerVerdict>,
}

/// The server's soak verdict (`server --soak-invariants`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ServerVerdict {
    pub checks: u64,
    pub violations: u64,
    pub by_kind: BTreeMap<String, u64>,
    /// The first violations the server names: (tick, kind, text).
    pub first: Vec<(u64, String, String)>,
}

/// The labels of a sample line, `name{a="b",c="d"} value`.
fn labels(inner: &str) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut rest = inner;
    while let Some(eq) = rest.find("=\"") {
        let key = rest[..eq].trim_start_matches(',').trim().to_string();
        let mut value = String::new();
        let mut chars = rest[eq + 2..].char_indices();
        let mut end = rest.len() - eq - 2;
        while let Some((i, c)) = chars.next() {
            match c {
                '\\' => match chars.next() {
                    Some((_, 'n')) => value.push('\n'),
                    Some((_, other)) => value.push(other),
                    None => {}
                },
                '"' => {
                    end = i + 1;
                    break;
                }
                c => value.push(c),
            }
        }
        out.insert(key, value);
        rest = &rest[(eq + 2 + end).min(rest.len())..];
    }
    out
}

impl Scrape {
    /// Reads the Prometheus text format.
    pub fn parse(text: &str) -> Self {
        let mut s = Scrape::default();
        let mut soak = ServerVerdict::default();
        let mut has_soak = false;
        for line in text.lines() {
            if line.starts_with('#') || line.trim().is_empty() {
                continue;
            }
            let (series, value) = match line.rsplit_once(' ') {
                Some((a, b)) => (a.trim(), b.trim()),
                None => continue,
            };
            let (name, labels) = match series.split_once('{') {
                Some((n, l)) => (n, labels(l.trim_end_matches('}'))),
                None => (series, BTreeMap::new()),
            };
            let num: f64 = match value.parse() {
                Ok(v) => v,
                Err(_) => continue,
            };
            let count = num.max(0.0) as u64;
            match name {
                "engine_tick_seconds_bucket" => {
                    let le = labels.get("le").map_or(f64::INFINITY, |l| {
                        if l == "+Inf" {
                            f64::INFINITY
                        } else {
                            l.parse().unwrap_or(f64::INFINITY)
                        }
                    });
                    s.buckets.push((le, count));
                }
                "engine_tick_seconds_count" => s.ticks = count,
                "engine_tick_max_seconds" => s.tick_max_s = num,
                "engine_tick_budget_seconds" => s.tick_budget_s = num,
                "engine_heap_bytes" => s.heap_bytes = Some(count),
                "engine_players" => s.players = Some(count),
                "engine_soak_invariant_checks_total" => {
                    has_soak = true;
                    soak.checks = count;
                }
                "engine_soak_violations_total" => match labels.get("kind") {
                    Some(kind) => {
                        soak.by_kind.insert(kind.clone(), count);
                    }
                    None => soak.violations = count,
                },
                "engine_soak_violation_info" => soak.first.push((
                    labels.get("tick").and_then(|t| t.parse().ok()).unwrap_or(0),
                    labels.get("kind").cloned().unwrap_or_default(),
                    labels.get("text").cloned().unwrap_or_default(),
                )),
                _ => {}
            }
        }
        s.buckets.sort_by(|a, b| a.0.total_cmp(&b.0));
        if has_soak {
            s.soak = Some(soak);
        }
        s
    }

    /// The `q` quantile (0..1) of the ticks between `before` and this scrape, in seconds: the
    /// upper bound of the bucket it falls in (as coarse as the buckets), or `None` without
    /// ticks in between.
    pub fn tick_quantile_since(&self, before: Option<&Scrape>, q: f64) -> Option<f64> {
        let base = |le: f64| {
            before
                .and_then(|b| b.buckets.iter().find(|(l, _)| *l == le))
                .map_or(0, |(_, c)| *c)
        };
        let deltas: Vec<(f64, u64)> = self
            .buckets
            .iter()
            .map(|&(le, c)| (le, c.saturating_sub(base(le))))
            .collect();
        let total = deltas.last().map_or(0, |d| d.1);
        if total == 0 {
            return None;
        }
        let want = (q * total as f64).ceil() as u64;
        let (le, _) = deltas.iter().find(|(_, c)| *c >= want.max(1))?;
        // Past the last finite bound, the longest tick is the best bound there is.
        Some(if le.is_finite() { *le } else { self.tick_max_s })
    }
}

/// `GET /metrics` from `addr`, within `timeout`.
pub fn fetch(addr: SocketAddr, timeout: Duration) -> Result<Scrape, String> {
    let fail = |e: std::io::Error| format!("metrics of {addr}: {e}");
    let mut stream = TcpStream::connect_timeout(&addr, timeout).map_err(fail)?;
    stream.set_read_timeout(Some(timeout)).map_err(fail)?;
    stream.set_write_timeout(Some(timeout)).map_err(fail)?;
    write!(
        stream,
        "GET /metrics HTTP/1.0\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .map_err(fail)?;
    let mut response = Vec::new();
    stream
        .take(16 << 20)
        .read_to_end(&mut response)
        .map_err(fail)?;
    let text = String::from_utf8_lossy(&response);
    let (head, body) = text
        .split_once("\r\n\r\n")
        .ok_or_else(|| format!("metrics of {addr}: not an HTTP response"))?;
    let status = head.split_whitespace().nth(1).unwrap_or("");
    if status != "200" {
        return Err(format!(
            "metrics of {addr}: HTTP {status} ({})",
            head.lines().next().unwrap_or("")
        ));
    }
    Ok(Scrape::parse(body))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "# HELP engine_tick_seconds x\n\
        engine_tick_seconds_bucket{le=\"0.001\"} 90\n\
        engine_tick_seconds_bucket{le=\"0.004\"} 99\n\
        engine_tick_seconds_bucket{le=\"+Inf\"} 100\n\
        engine_tick_seconds_count 100\n\
        engine_tick_max_seconds 0.02\n\
        engine_heap_bytes 123456\n\
        engine_soak_invariant_checks_total 5000\n\
        engine_soak_violations_total 2\n\
        engine_soak_violations_total{kind=\"below_map\"} 1\n\
        engine_soak_violations_total{kind=\"out_of_bounds\"} 1\n\
        engine_soak_violation_info{tick=\"310\",kind=\"below_map\",text=\"tick 310: 21v0 \\\"fell\\\" below\"} 1\n\
        garbage line\n";

    #[test]
    fn a_scrape_reads_ticks_heap_and_the_soak_verdict() {
        let s = Scrape::parse(TEXT);
        assert_eq!(s.ticks, 100);
        assert_eq!(s.heap_bytes, Some(123_456));
        assert_eq!(s.buckets.len(), 3);
        let v = s.soak.as_ref().unwrap();
        assert_eq!((v.checks, v.violations), (5000, 2));
        assert_eq!(v.by_kind["below_map"], 1);
        assert_eq!(
            v.first,
            vec![(
                310,
                "below_map".into(),
                "tick 310: 21v0 \"fell\" below".into()
            )]
        );
        // p50 in the first bucket, p99 in the second, the max past the last bound.
        assert_eq!(s.tick_quantile_since(None, 0.5), Some(0.001));
        assert_eq!(s.tick_quantile_since(None, 0.99), Some(0.004));
        assert_eq!(s.tick_quantile_since(None, 1.0), Some(0.02));
        // Between two scrapes only the new ticks count.
        let before = Scrape::parse(
            &TEXT
                .replace("} 99", "} 90")
                .replace("+Inf\"} 100", "+Inf\"} 90"),
        );
        assert_eq!(s.tick_quantile_since(Some(&before), 0.5), Some(0.004));
        assert_eq!(s.tick_quantile_since(Some(&s), 0.5), None);
        // A server without --soak-invariants has no verdict.
        assert_eq!(Scrape::parse("engine_tick_seconds_count 3\n").soak, None);
    }
}
