//! Expectations in bot scripts (`expect …`, documented in `assets/soak/README.md`): what a
//! script says should happen to its bot, judged on the authoritative world tick by tick.
//!
//! A script's `expect` line is an instant step: the bot's runner hands it to the soak, which
//! starts a [`Watch`] on the bot's body on the tick it arrives and judges it on that tick and
//! the following ones, while the script goes on. A watch ends in one of three ways:
//! - **passed**: the condition held when it had to (`by`: on some tick of the window; `for`: on
//!   every tick of it; neither: on the tick it started);
//! - **failed**: a violation ([`crate::invariants::Violation::Expectation`]) naming the
//!   script's file and line, the reason and the bot's state, with a reproduction file like the
//!   physics invariants';
//! - **void**: something outside the script took the premise away: the bot died or respawned
//!   (unless that is what it expects), left the game, another character touched it, or —
//!   for an expectation about its health — something else damaged it while the watch ran. A crowded soak (several bots on one script) voids some;
//!   the report counts them so a run where nothing was judged shows.
//!
//! Watches live in the invariant checker's state and registrations are recorded with the
//! inputs, so `soak replay` of an expectation's reproduction fails it again on the same tick.

use engine_protocol::EntityId;
use engine_protocol::messages::ElevatorPhase;
use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::events::Event;
use crate::physics_socket::Body;
use crate::world::World;

/// A duration, in seconds.
pub type Seconds = f64;

/// What is expected of the bot's body.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Condition {
    /// Its centre within `within` metres of (x, z) on the ground plane.
    Near {
        x: f64,
        z: f64,
        within: f64,
    },
    /// Its feet above / below this height (metres).
    HeightAbove(f64),
    HeightBelow(f64),
    /// Standing on something (ground contact).
    OnGround,
    /// Health above this.
    HealthAbove(f64),
    /// Its centre at least this many metres from where it was when the watch started.
    Moved(f64),
    /// An event about it.
    Event(EventKind),
}

/// The events a script can expect.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EventKind {
    /// It died.
    Died,
    /// It killed another player.
    Fragged,
    Respawned,
    /// It took damage.
    Damaged,
    /// A teleporter moved it.
    Teleported,
    /// A jump pad threw it.
    Launched,
    /// It took a pickup.
    PickedUp,
    /// An elevator (any) arrived at a floor.
    ElevatorArrived,
    /// A mover squeezed it.
    Crushed,
}

impl EventKind {
    pub const ALL: [(&'static str, EventKind); 9] = [
        ("died", EventKind::Died),
        ("fragged", EventKind::Fragged),
        ("respawned", EventKind::Respawned),
        ("damaged", EventKind::Damaged),
        ("teleported", EventKind::Teleported),
        ("launched", EventKind::Launched),
        ("picked_up", EventKind::PickedUp),
        ("elevator_arrived", EventKind::ElevatorArrived),
        ("crushed", EventKind::Crushed),
    ];

    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(_, k)| *k == self)
            .map_or("?", |(n, _)| n)
    }

    /// Whether `event` is this kind of event about `me`.
    fn matches(self, event: &Event, me: EntityId) -> bool {
        match (self, event) {
            (EventKind::Died, Event::Died { victim, .. }) => *victim == me,
            (EventKind::Fragged, Event::Died { victim, killer, .. }) => {
                *killer == Some(me) && *victim != me
            }
            (EventKind::Respawned, Event::Respawned { entity, .. })
            | (EventKind::Teleported, Event::Teleported { entity, .. })
            | (EventKind::Launched, Event::Launched { entity, .. })
            | (EventKind::PickedUp, Event::PickedUp { entity, .. }) => *entity == me,
            (EventKind::Damaged, Event::Damaged { target, .. }) => *target == me,
            (EventKind::Crushed, Event::Crushed { rider, .. }) => *rider == me,
            (EventKind::ElevatorArrived, Event::Elevator { state, .. }) => {
                *state == ElevatorPhase::Waiting
            }
            _ => false,
        }
    }
}

/// When the condition is judged.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Window {
    /// On the tick the watch starts.
    Now,
    /// On every tick for this long.
    For(Seconds),
    /// On some tick within this long.
    By(Seconds),
}

/// One `expect` line of a script.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Expectation {
    pub condition: Condition,
    pub window: Window,
    /// The script's file (as given to `--script`, or the shipped name) and line.
    pub source: String,
    pub line: u32,
    /// The line as written (without its comment).
    pub text: String,
}

fn number(words: &[&str], i: usize, what: &str) -> Result<f64, String> {
    let w = words.get(i).ok_or_else(|| format!("missing {what}"))?;
    let v: f64 = w
        .parse()
        .map_err(|_| format!("{what} `{w}` is not a number"))?;
    if !v.is_finite() || v.abs() > 1e5 {
        return Err(format!(
            "{what} `{w}` must be a finite number within ±100000"
        ));
    }
    Ok(v)
}

const USAGE: &str = "expected `expect near <x> <z> within <m> [by <duration>]`, `expect height \
                     above|below <y>`, `expect on_ground`, `expect health above <n>` (each with \
                     an optional `for <duration>` or `by <duration>`), `expect moved <m> in \
                     <duration>` or `expect event <kind> within <duration>`";

/// Parses the words after `expect`; `seconds` parses a duration word.
pub fn parse(
    words: &[&str],
    seconds: impl Fn(&str) -> Result<Seconds, String>,
) -> Result<(Condition, Window), String> {
    // An optional trailing `for <d>` / `by <d>`, after `rest` words of the condition.
    let window_after = |rest: usize| -> Result<Window, String> {
        match words.get(rest..).unwrap_or(&[]) {
            [] => Ok(Window::Now),
            ["for", d] => Ok(Window::For(seconds(d)?)),
            ["by", d] => Ok(Window::By(seconds(d)?)),
            other => Err(format!("unexpected `{}`: {USAGE}", other.join(" "))),
        }
    };
    match words.first().copied() {
        Some("near") => {
            let (x, z) = (number(words, 1, "x")?, number(words, 2, "z")?);
            if words.get(3) != Some(&"within") {
                return Err(format!("`near` needs `within <m>`: {USAGE}"));
            }
            let within = number(words, 4, "within")?;
            if within <= 0.0 {
                return Err(format!("within {within} must be above 0"));
            }
            Ok((Condition::Near { x, z, within }, window_after(5)?))
        }
        Some("height") => {
            let y = number(words, 2, "height")?;
            let c = match words.get(1).copied() {
                Some("above") => Condition::HeightAbove(y),
                Some("below") => Condition::HeightBelow(y),
                _ => return Err(format!("`height` needs `above` or `below`: {USAGE}")),
            };
            Ok((c, window_after(3)?))
        }
        Some("on_ground") => Ok((Condition::OnGround, window_after(1)?)),
        Some("health") => {
            if words.get(1) != Some(&"above") {
                return Err(format!("`health` needs `above <n>`: {USAGE}"));
            }
            Ok((
                Condition::HealthAbove(number(words, 2, "health")?),
                window_after(3)?,
            ))
        }
        Some("moved") => {
            let m = number(words, 1, "distance")?;
            match words.get(2..) {
                Some(["in", d]) if m > 0.0 => Ok((Condition::Moved(m), Window::By(seconds(d)?))),
                _ => Err(format!(
                    "`moved` needs a distance above 0 and `in <duration>`: {USAGE}"
                )),
            }
        }
        Some("event") => {
            let name = words
                .get(1)
                .ok_or_else(|| format!("missing event kind: {USAGE}"))?;
            let kind = EventKind::ALL
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, k)| *k)
                .ok_or_else(|| {
                    let known: Vec<&str> = EventKind::ALL.iter().map(|(n, _)| *n).collect();
                    format!("unknown event `{name}` (one of {})", known.join(", "))
                })?;
            match words.get(2..) {
                Some(["within", d]) => Ok((Condition::Event(kind), Window::By(seconds(d)?))),
                _ => Err(format!("`event` needs `within <duration>`: {USAGE}")),
            }
        }
        _ => Err(USAGE.to_string()),
    }
}

/// Parses a duration like `500ms`, `2s`, `1.5m`, `2h`, at most a week (the script language's
/// durations and the soak's `--duration`).
pub fn parse_duration(word: &str) -> Result<Seconds, String> {
    let (number, scale) = if let Some(n) = word.strip_suffix("ms") {
        (n, 0.001)
    } else if let Some(n) = word.strip_suffix('s') {
        (n, 1.0)
    } else if let Some(n) = word.strip_suffix('m') {
        (n, 60.0)
    } else if let Some(n) = word.strip_suffix('h') {
        (n, 3600.0)
    } else {
        return Err(format!(
            "`{word}` is not a duration (like 500ms, 2s, 1.5m, 2h)"
        ));
    };
    let value: f64 = number
        .parse()
        .map_err(|_| format!("`{word}` is not a duration (like 500ms, 2s, 1.5m, 2h)"))?;
    if !value.is_finite() || value < 0.0 || value * scale > 7.0 * 86_400.0 {
        return Err(format!("duration `{word}` must be between 0 and a week"));
    }
    Ok(value * scale)
}

/// The bot's body as the checker sees it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BodyView {
    /// The ellipsoid's centre.
    pub centre: DVec3,
    /// Height of its feet (standing on flat ground at y = 0 reads 0).
    pub feet: f64,
    pub velocity: DVec3,
    pub grounded: bool,
    pub health: f64,
    pub alive: bool,
    /// Horizontal and vertical radii.
    pub radii: (f64, f64),
}

impl BodyView {
    /// The character `id` in `world`, if it is one.
    pub fn of(world: &World, id: EntityId) -> Option<Self> {
        let e = world.scene().get(id)?;
        let Some(Body::Character { config, state }) = e.physics.as_ref().map(|p| &p.body) else {
            return None;
        };
        let status = world.player_status(id);
        Some(Self {
            centre: state.position,
            feet: state.position.y - config.centre_above_feet(),
            velocity: state.velocity,
            grounded: state.grounded,
            health: status.map_or(0.0, |s| f64::from(s.health)),
            alive: status.is_some_and(|s| s.alive),
            radii: (config.radii.x.max(config.radii.z), config.radii.y),
        })
    }

    /// A character of the default shape seen at `centre` moving at `velocity`, of which
    /// nothing else is known (what a bot sees of itself): not grounded, no health, alive.
    pub fn seen(centre: DVec3, velocity: DVec3) -> Self {
        let config = crate::physics::character::CharacterConfig::default();
        Self {
            centre,
            feet: centre.y - config.centre_above_feet(),
            velocity,
            grounded: false,
            health: 0.0,
            alive: true,
            radii: (config.radii.x.max(config.radii.z), config.radii.y),
        }
    }

    fn touches(&self, other: &BodyView) -> bool {
        const SLACK: f64 = 0.1;
        let d = other.centre - self.centre;
        d.x.hypot(d.z) < self.radii.0 + other.radii.0 + SLACK
            && d.y.abs() < self.radii.1 + other.radii.1 + SLACK
    }
}

/// An expectation being judged.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Watch {
    pub bot: u32,
    pub entity: EntityId,
    pub expectation: Expectation,
    pub start_tick: u64,
    /// The last tick of its window.
    pub end_tick: u64,
    /// Where it started (for `moved`).
    start: DVec3,
    /// The closest the body came to the condition so far (distance, height, health or
    /// displacement; for the failure's message).
    best: Option<f64>,
}

/// An expectation arriving from a bot: which bot, its body then (`None` when it is not in
/// game) and the expectation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Registration {
    pub bot: u32,
    pub entity: Option<EntityId>,
    pub expectation: Expectation,
}

/// How many expectations were started, and how they ended.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ExpectCounts {
    pub started: u64,
    pub passed: u64,
    pub failed: u64,
    pub voided: u64,
}

/// A failed expectation, for the violation.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    pub entity: EntityId,
    pub expectation: Expectation,
    pub reason: String,
    pub body: BodyView,
}

/// The watches running, and the counts of those that ended.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Expectations {
    watches: Vec<Watch>,
    pub counts: ExpectCounts,
    /// The most recent voids' reasons (bounded), for the report.
    pub recent_voids: Vec<String>,
    /// Bots whose watch was voided since [`Self::take_voided_bots`] last ran (their scripts
    /// start over: what follows assumed what was taken away). Not part of the saved state.
    #[serde(skip)]
    voided_bots: Vec<u32>,
}

/// At most this many void reasons are kept.
const VOIDS_KEPT: usize = 16;
/// At most this many watches run at once; more are voided on arrival (a script that expects
/// in a tight loop cannot grow the checker without bound).
pub const MAX_WATCHES: usize = 4096;

impl Expectations {
    pub fn running(&self) -> usize {
        self.watches.len()
    }

    /// Whether a running watch on `entity` expects an event of `kind`.
    pub fn expects(&self, entity: EntityId, kind: EventKind) -> bool {
        self.watches
            .iter()
            .any(|w| w.entity == entity && w.expectation.condition == Condition::Event(kind))
    }

    /// The bots whose expectations were voided since the last call, each once.
    pub fn take_voided_bots(&mut self) -> Vec<u32> {
        let mut bots = std::mem::take(&mut self.voided_bots);
        bots.sort_unstable();
        bots.dedup();
        bots
    }

    /// Counts an expectation that cannot be judged where it arrived (`reason` says why) as
    /// started and void. Nothing took its premise away, so its bot's script goes on.
    pub fn skip(&mut self, reason: String) {
        self.counts.started += 1;
        self.count_void(reason);
    }

    /// A void that took the bot's premise away: its script starts over.
    fn void(&mut self, bot: u32, reason: String) {
        self.voided_bots.push(bot);
        self.count_void(reason);
    }

    fn count_void(&mut self, reason: String) {
        self.counts.voided += 1;
        if self.recent_voids.len() == VOIDS_KEPT {
            self.recent_voids.remove(0);
        }
        self.recent_voids.push(reason);
    }

    /// Starts watching `r` from `tick` (after the world stepped it).
    pub fn register(&mut self, world: &World, tick: u64, r: Registration) {
        let body = r.entity.and_then(|e| BodyView::of(world, e));
        self.register_seen(tick, world.config.tick_rate, r, body);
    }

    /// [`Self::register`] from what is known of the body (`None`: not seen), at `tick_rate`
    /// ticks per second: the authoritative world, or what a bot sees of itself.
    pub fn register_seen(
        &mut self,
        tick: u64,
        tick_rate: u32,
        r: Registration,
        body: Option<BodyView>,
    ) {
        self.counts.started += 1;
        let what = format!(
            "{}:{} `{}`",
            r.expectation.source, r.expectation.line, r.expectation.text
        );
        let Some(entity) = r.entity else {
            self.void(r.bot, format!("{what}: bot {} is not in game", r.bot));
            return;
        };
        let Some(body) = body.filter(|b| b.alive) else {
            self.void(r.bot, format!("{what}: {entity} is not a living character"));
            return;
        };
        if self.watches.len() >= MAX_WATCHES {
            self.void(
                r.bot,
                format!("{what}: {MAX_WATCHES} expectations already running"),
            );
            return;
        }
        let ticks = match r.expectation.window {
            Window::Now => 0,
            Window::For(s) | Window::By(s) => (s * f64::from(tick_rate.max(1))).round() as u64,
        };
        self.watches.push(Watch {
            bot: r.bot,
            entity,
            expectation: r.expectation,
            start_tick: tick,
            end_tick: tick + ticks,
            start: body.centre,
            best: None,
        });
    }

    /// Judges every running watch on the world after `tick` and its events; returns the
    /// failures, in the order the watches started.
    pub fn check(&mut self, world: &World, tick: u64, events: &[Event]) -> Vec<Failure> {
        if self.watches.is_empty() {
            return Vec::new();
        }
        let bodies: Vec<(EntityId, BodyView)> = world
            .scene()
            .iter()
            .filter_map(|e| BodyView::of(world, e.id).map(|b| (e.id, b)))
            .collect();
        self.judge(tick, world.config.dt(), &bodies, events)
    }

    /// [`Self::check`] on the bodies as known after `tick` (`dt` seconds a tick): every
    /// character of the world, or just what a bot sees of itself.
    pub fn judge(
        &mut self,
        tick: u64,
        dt: f64,
        bodies: &[(EntityId, BodyView)],
        events: &[Event],
    ) -> Vec<Failure> {
        if self.watches.is_empty() {
            return Vec::new();
        }
        let mut failures = Vec::new();
        let mut voids = Vec::new();
        let mut passed = 0;
        self.watches.retain_mut(|w| {
            let me = w.entity;
            let what = format!(
                "{}:{} `{}`",
                w.expectation.source, w.expectation.line, w.expectation.text
            );
            let expected = match w.expectation.condition {
                Condition::Event(k) => Some(k),
                _ => None,
            };
            let Some(body) = bodies.iter().find(|(id, _)| *id == me).map(|(_, b)| *b) else {
                voids.push((w.bot, format!("{what}: {me} left the game")));
                return false;
            };
            // Outside the script's control: death, respawn, being touched or damaged by
            // another player (unless the expectation is about exactly that).
            let interference = events.iter().find_map(|e| match e {
                Event::Died { victim, .. }
                    if *victim == me && expected != Some(EventKind::Died) =>
                {
                    Some("it died".to_string())
                }
                Event::Respawned { entity, .. }
                    if *entity == me && expected != Some(EventKind::Respawned) =>
                {
                    Some("it respawned".to_string())
                }
                // A mover another player called squeezed it.
                Event::Crushed { rider, .. }
                    if *rider == me && expected != Some(EventKind::Crushed) =>
                {
                    Some("a mover crushed it".to_string())
                }
                // Damage only moves health (explosions do not push), so it voids only what is
                // about health.
                Event::Damaged { target, source, .. }
                    if *target == me
                        && *source != Some(me)
                        && matches!(w.expectation.condition, Condition::HealthAbove(_)) =>
                {
                    Some("something else damaged it".to_string())
                }
                _ => None,
            });
            let touched = bodies
                .iter()
                .find(|(id, b)| *id != me && b.alive && body.touches(b))
                .map(|(id, _)| format!("{id} touched it"));
            if let Some(why) = interference.or(touched) {
                voids.push((w.bot, format!("{what}: voided on tick {tick}, {why}")));
                return false;
            }
            let holds = w.holds(&body, events);
            let seconds = (tick - w.start_tick) as f64 * dt;
            let verdict = match w.expectation.window {
                Window::Now | Window::By(_) if holds => Some(Ok(())),
                Window::Now => Some(Err(w.describe_miss(&body, None))),
                Window::By(s) if tick >= w.end_tick => Some(Err(w.describe_miss(&body, Some(s)))),
                Window::For(_) if !holds => Some(Err(format!(
                    "{} {seconds:.2} s into its window",
                    w.describe_now(&body)
                ))),
                Window::For(_) if tick >= w.end_tick => Some(Ok(())),
                _ => None,
            };
            match verdict {
                None => true,
                Some(Ok(())) => {
                    passed += 1;
                    false
                }
                Some(Err(reason)) => {
                    failures.push(Failure {
                        entity: me,
                        expectation: w.expectation.clone(),
                        reason,
                        body,
                    });
                    false
                }
            }
        });
        self.counts.passed += passed;
        self.counts.failed += failures.len() as u64;
        for (bot, why) in voids {
            self.void(bot, why);
        }
        failures
    }
}

impl Watch {
    /// Whether the condition holds now; keeps the closest approach.
    fn holds(&mut self, b: &BodyView, events: &[Event]) -> bool {
        let keep = |best: &mut Option<f64>, v: f64, lower_is_better: bool| {
            *best = Some(match *best {
                Some(old) if lower_is_better => old.min(v),
                Some(old) => old.max(v),
                None => v,
            });
        };
        match self.expectation.condition {
            Condition::Near { x, z, within } => {
                let d = (b.centre.x - x).hypot(b.centre.z - z);
                keep(&mut self.best, d, true);
                d <= within
            }
            Condition::HeightAbove(y) => {
                keep(&mut self.best, b.feet, false);
                b.feet > y
            }
            Condition::HeightBelow(y) => {
                keep(&mut self.best, b.feet, true);
                b.feet < y
            }
            Condition::OnGround => b.grounded,
            Condition::HealthAbove(n) => {
                keep(&mut self.best, b.health, false);
                b.health > n
            }
            Condition::Moved(m) => {
                let d = b.centre.distance(self.start);
                keep(&mut self.best, d, false);
                d >= m
            }
            Condition::Event(k) => events.iter().any(|e| k.matches(e, self.entity)),
        }
    }

    /// Why a `by` (or instant) expectation failed.
    fn describe_miss(&self, b: &BodyView, window: Option<Seconds>) -> String {
        let within = window.map_or_else(
            || "when it was checked".to_string(),
            |s| format!("within {s:.2} s"),
        );
        let best = self.best.unwrap_or(f64::NAN);
        match self.expectation.condition {
            Condition::Near { x, z, .. } => format!(
                "never got near ({x:.2}, {z:.2}) {within}: closest {best:.2} m, now {:.2} m",
                (b.centre.x - x).hypot(b.centre.z - z)
            ),
            Condition::HeightAbove(y) => {
                format!("its feet were never above {y:.2} m {within}: highest {best:.2} m")
            }
            Condition::HeightBelow(y) => {
                format!("its feet were never below {y:.2} m {within}: lowest {best:.2} m")
            }
            Condition::OnGround => format!("it was never on the ground {within}"),
            Condition::HealthAbove(n) => {
                format!("its health was never above {n:.0} {within}: highest {best:.0}")
            }
            Condition::Moved(m) => {
                format!(
                    "it never moved {m:.2} m from where it started {within}: farthest {best:.2} m"
                )
            }
            Condition::Event(k) => format!("no `{}` event {within}", k.name()),
        }
    }

    /// Why a `for` expectation stopped holding.
    fn describe_now(&self, b: &BodyView) -> String {
        match self.expectation.condition {
            Condition::Near { x, z, within } => format!(
                "it was {:.2} m from ({x:.2}, {z:.2}), farther than {within:.2} m,",
                (b.centre.x - x).hypot(b.centre.z - z)
            ),
            Condition::HeightAbove(y) => {
                format!("its feet fell to {:.2} m (not above {y:.2})", b.feet)
            }
            Condition::HeightBelow(y) => {
                format!("its feet rose to {:.2} m (not below {y:.2})", b.feet)
            }
            Condition::OnGround => "it lost ground contact".to_string(),
            Condition::HealthAbove(n) => {
                format!("its health fell to {:.0} (not above {n:.0})", b.health)
            }
            // `moved` and `event` are `by` windows only.
            Condition::Moved(_) | Condition::Event(_) => "it stopped holding".to_string(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::command::{Command, Input};
    use crate::world::WorldConfig;

    fn secs(w: &str) -> Result<Seconds, String> {
        parse_duration(w)
    }

    #[test]
    fn every_form_parses_and_bad_ones_say_why() {
        let p = |s: &str| parse(&s.split_whitespace().collect::<Vec<_>>(), secs);
        assert_eq!(
            p("near 1 -2 within 0.5 by 5s"),
            Ok((
                Condition::Near {
                    x: 1.0,
                    z: -2.0,
                    within: 0.5
                },
                Window::By(5.0)
            ))
        );
        assert_eq!(
            p("height above 3.5"),
            Ok((Condition::HeightAbove(3.5), Window::Now))
        );
        assert_eq!(
            p("height below 1 for 500ms"),
            Ok((Condition::HeightBelow(1.0), Window::For(0.5)))
        );
        assert_eq!(
            p("on_ground for 2s"),
            Ok((Condition::OnGround, Window::For(2.0)))
        );
        assert_eq!(
            p("health above 50 by 1m"),
            Ok((Condition::HealthAbove(50.0), Window::By(60.0)))
        );
        assert_eq!(
            p("moved 3 in 2s"),
            Ok((Condition::Moved(3.0), Window::By(2.0)))
        );
        assert_eq!(
            p("event elevator_arrived within 10s"),
            Ok((
                Condition::Event(EventKind::ElevatorArrived),
                Window::By(10.0)
            ))
        );
        for (bad, says) in [
            ("near 1 2 by 5s", "within"),
            ("near 1 2 within 0 by 5s", "above 0"),
            ("height over 3", "above"),
            ("height above nan", "finite"),
            ("health above x", "not a number"),
            ("on_ground during 2s", "unexpected"),
            ("moved 3", "in <duration>"),
            ("event exploded within 1s", "unknown event"),
            ("event died", "within"),
            ("levitating", "expected"),
            ("on_ground for soon", "duration"),
        ] {
            let e = p(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    fn expectation(condition: Condition, window: Window) -> Expectation {
        Expectation {
            condition,
            window,
            source: "t.txt".into(),
            line: 7,
            text: "expect …".into(),
        }
    }

    struct Run {
        world: World,
        me: EntityId,
        exp: Expectations,
        failures: Vec<Failure>,
    }

    impl Run {
        fn new() -> Self {
            let map = engine_content::default_map();
            let mut world = World::new(&map, WorldConfig::default()).unwrap();
            let me = world.add_player(1);
            // Settle on the ground.
            for _ in 0..30 {
                let t = world.tick() + 1;
                world.step(t, &[]);
            }
            Self {
                world,
                me,
                exp: Expectations::default(),
                failures: Vec::new(),
            }
        }

        fn expect(&mut self, condition: Condition, window: Window) {
            let t = self.world.tick();
            self.exp.register(
                &self.world,
                t,
                Registration {
                    bot: 0,
                    entity: Some(self.me),
                    expectation: expectation(condition, window),
                },
            );
        }

        fn step(&mut self, n: usize, command: Option<Command>) {
            for _ in 0..n {
                let t = self.world.tick() + 1;
                let inputs: Vec<Input> = command
                    .iter()
                    .map(|c| Input {
                        client: 1,
                        entity: self.me,
                        command: *c,
                    })
                    .collect();
                let events = self.world.step(t, &inputs);
                self.failures
                    .extend(self.exp.check(&self.world, t, &events));
            }
        }
    }

    #[test]
    fn by_passes_when_reached_and_fails_with_its_closest_approach() {
        let mut r = Run::new();
        let start = r.world.position(r.me).unwrap();
        r.expect(Condition::Moved(1.0), Window::By(2.0));
        r.expect(Condition::Moved(500.0), Window::By(1.0));
        r.expect(
            Condition::Near {
                x: start.x,
                z: start.z,
                within: 0.5,
            },
            Window::Now,
        );
        r.step(
            90,
            Some(Command::Move {
                forward: 1.0,
                strafe: 0.0,
                run: true,
            }),
        );
        assert_eq!(r.exp.counts.started, 3);
        assert_eq!(r.exp.counts.passed, 2, "{:?}", r.failures);
        assert_eq!(r.exp.counts.failed, 1);
        assert_eq!(r.exp.running(), 0);
        let f = &r.failures[0];
        assert_eq!(f.entity, r.me);
        assert!(f.reason.contains("never moved 500.00 m"), "{}", f.reason);
        assert!(f.reason.contains("within 1.00 s"), "{}", f.reason);
        // The farthest it got is what it ran in 1 s, at most run speed.
        let farthest: f64 = f
            .reason
            .rsplit("farthest ")
            .next()
            .unwrap()
            .trim_end_matches(" m")
            .parse()
            .unwrap();
        assert!(farthest > 1.0 && farthest < 12.0, "{}", f.reason);
    }

    #[test]
    fn for_fails_on_the_tick_it_stops_holding() {
        let mut r = Run::new();
        r.expect(Condition::OnGround, Window::For(2.0));
        r.step(20, None);
        assert!(r.failures.is_empty());
        r.step(1, Some(Command::Jump));
        r.step(10, None);
        assert_eq!(r.failures.len(), 1);
        assert!(
            r.failures[0].reason.contains("lost ground contact"),
            "{}",
            r.failures[0].reason
        );
        assert!(!r.failures[0].body.grounded);
        // Held for its whole window: passed.
        let mut r = Run::new();
        r.expect(Condition::HeightBelow(50.0), Window::For(0.5));
        r.step(40, None);
        assert_eq!((r.exp.counts.passed, r.exp.counts.failed), (1, 0));
    }

    #[test]
    fn death_voids_a_watch_unless_death_is_expected() {
        let mut r = Run::new();
        r.expect(Condition::Moved(100.0), Window::By(5.0));
        r.expect(Condition::Event(EventKind::Died), Window::By(5.0));
        r.step(1, None);
        // Below the kill height: the world kills it on its next tick.
        let p = r.world.position(r.me).unwrap();
        let down = r.world.kill_height() - 1.0;
        assert!(r.world.place_character(r.me, DVec3::new(p.x, down, p.z)));
        r.step(5, None);
        assert_eq!(r.exp.counts.voided, 1, "{:?}", r.exp.recent_voids);
        assert!(r.exp.recent_voids[0].contains("it died"));
        assert_eq!(r.exp.counts.passed, 1);
        assert!(r.failures.is_empty());
        // Not in game: void on arrival.
        let mut r = Run::new();
        let t = r.world.tick();
        r.exp.register(
            &r.world,
            t,
            Registration {
                bot: 3,
                entity: None,
                expectation: expectation(Condition::OnGround, Window::Now),
            },
        );
        assert_eq!(r.exp.counts.voided, 1);
        assert!(r.exp.recent_voids[0].contains("bot 3 is not in game"));
    }
}
