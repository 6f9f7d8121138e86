//! A UDP relay that impairs real loopback traffic for soak runs: each datagram, in each
//! direction, is delayed by `latency ± jitter` (so datagrams also reorder) and dropped with
//! probability `loss`. Every client address gets its own upstream socket, so the server sees one
//! peer per client exactly as without the relay. Random choices come from a seeded generator.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use tokio::net::UdpSocket;
use tokio::task::JoinHandle;

use engine_sim::rng::SimRng;

/// What to do to the traffic, per direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Impairment {
    /// Added one-way delay.
    pub latency: Duration,
    /// Uniform spread around the latency (± this much).
    pub jitter: Duration,
    /// Probability in [0, 1) that a datagram is dropped.
    pub loss: f64,
    pub seed: u64,
}

impl Impairment {
    pub fn is_none(&self) -> bool {
        self.latency.is_zero() && self.jitter.is_zero() && self.loss <= 0.0
    }
}

/// What the relay did.
#[derive(Debug, Default)]
pub struct RelayStats {
    pub forwarded: AtomicU64,
    pub dropped: AtomicU64,
}

/// A running relay; dropping it stops it.
#[derive(Debug)]
pub struct Relay {
    pub addr: SocketAddr,
    pub stats: Arc<RelayStats>,
    task: JoinHandle<()>,
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.task.abort();
    }
}

struct Shared {
    imp: Impairment,
    rng: Mutex<SimRng>,
    stats: Arc<RelayStats>,
}

impl Shared {
    /// The delay for one datagram, or `None` to drop it.
    fn fate(&self) -> Option<Duration> {
        let mut rng = self.rng.lock().unwrap_or_else(|p| p.into_inner());
        if rng.f64() < self.imp.loss {
            self.stats.dropped.fetch_add(1, Ordering::Relaxed);
            return None;
        }
        let spread = self.imp.jitter.as_secs_f64() * (2.0 * rng.f64() - 1.0);
        let delay = (self.imp.latency.as_secs_f64() + spread).max(0.0);
        self.stats.forwarded.fetch_add(1, Ordering::Relaxed);
        Some(Duration::from_secs_f64(delay))
    }
}

fn send_later(socket: Arc<UdpSocket>, to: Option<SocketAddr>, data: Vec<u8>, delay: Duration) {
    tokio::spawn(async move {
        if !delay.is_zero() {
            tokio::time::sleep(delay).await;
        }
        let _ = match to {
            Some(addr) => socket.send_to(&data, addr).await,
            None => socket.send(&data).await,
        };
    });
}

/// Starts a relay on `127.0.0.1:0` in front of `upstream`.
pub async fn start(upstream: SocketAddr, imp: Impairment) -> std::io::Result<Relay> {
    let front = Arc::new(UdpSocket::bind("127.0.0.1:0").await?);
    let addr = front.local_addr()?;
    let stats = Arc::new(RelayStats::default());
    let shared = Arc::new(Shared {
        imp,
        rng: Mutex::new(SimRng::new(imp.seed)),
        stats: stats.clone(),
    });
    let task = tokio::spawn(async move {
        let mut peers: HashMap<SocketAddr, Arc<UdpSocket>> = HashMap::new();
        let mut buf = vec![0u8; 65_536];
        loop {
            let Ok((n, from)) = front.recv_from(&mut buf).await else {
                continue;
            };
            let back = match peers.get(&from) {
                Some(s) => s.clone(),
                None => {
                    let Ok(s) = UdpSocket::bind("127.0.0.1:0").await else {
                        continue;
                    };
                    if s.connect(upstream).await.is_err() {
                        continue;
                    }
                    let s = Arc::new(s);
                    // Server → this client.
                    let (reply, front, shared) = (s.clone(), front.clone(), shared.clone());
                    tokio::spawn(async move {
                        let mut buf = vec![0u8; 65_536];
                        while let Ok(n) = reply.recv(&mut buf).await {
                            if let Some(delay) = shared.fate() {
                                send_later(front.clone(), Some(from), buf[..n].to_vec(), delay);
                            }
                        }
                    });
                    peers.insert(from, s.clone());
                    s
                }
            };
            if let Some(delay) = shared.fate() {
                send_later(back, None, buf[..n].to_vec(), delay);
            }
        }
    });
    Ok(Relay { addr, stats, task })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn datagrams_are_delayed_and_some_dropped() {
        let server = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let relay = start(
            server.local_addr().unwrap(),
            Impairment {
                latency: Duration::from_millis(30),
                jitter: Duration::from_millis(10),
                loss: 0.2,
                seed: 1,
            },
        )
        .await
        .unwrap();
        let client = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        client.connect(relay.addr).await.unwrap();
        let sent_at = tokio::time::Instant::now();
        for i in 0..200u8 {
            client.send(&[i]).await.unwrap();
        }
        let mut got = Vec::new();
        let mut buf = [0u8; 16];
        let mut first = None;
        while let Ok(Ok((_, _))) =
            tokio::time::timeout(Duration::from_millis(300), server.recv_from(&mut buf)).await
        {
            first.get_or_insert(sent_at.elapsed());
            got.push(buf[0]);
        }
        assert!(
            first.unwrap() >= Duration::from_millis(19),
            "arrived after {:?}",
            first
        );
        let lost = 200 - got.len();
        assert!((20..=60).contains(&lost), "lost {lost} of 200 at 20%");
        assert_eq!(relay.stats.dropped.load(Ordering::Relaxed) as usize, lost);
        let sorted = got.windows(2).all(|w| w[0] < w[1]);
        assert!(!sorted, "±10 ms jitter reorders a burst");
    }
}
