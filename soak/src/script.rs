//! The bot script language of soak tests (documented with examples in `assets/soak/README.md`):
//! a parser into [`Script`] and a deterministic [`ScriptRunner`] that turns a script, a seed
//! and what the bot observes of itself into the commands it sends each tick.
//!
//! ```text
//! # waypoints, then wander, forever
//! repeat {
//!   goto 10 0 run          # steer to x = 10, z = 0, running
//!   look 90 0
//!   fire 3 every 200ms
//!   wander 5s
//!   leave 2s               # disconnect, rejoin two seconds later (churn)
//! }
//! ```

use engine_protocol::messages::ClientCommand;

/// Parses a duration like `500ms`, `2s`, `1.5m`, `2h` (the script language's, also `--duration`).
pub use crate::expect::parse_duration;
use crate::expect::{self, Expectation, parse_duration as parse_seconds};

use engine_sim::rng::SimRng;

/// A duration, in seconds.
pub type Seconds = f64;

/// One instruction.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    /// Move with this intent for a while (`walk`, or `run` with `run = true`).
    Move {
        forward: f32,
        strafe: f32,
        run: bool,
        seconds: Seconds,
    },
    /// Turn by this many degrees (positive toward +X from +Z).
    Turn {
        degrees: f32,
    },
    /// Look at absolute angles, degrees.
    Look {
        yaw: f32,
        pitch: f32,
    },
    Jump,
    Fire {
        count: u32,
        every: Seconds,
    },
    Use,
    Respawn,
    Wait {
        seconds: Seconds,
    },
    /// Steer to a point on the ground plane until within `within` metres, or give up.
    Goto {
        x: f32,
        z: f32,
        run: bool,
        within: f32,
        timeout: Seconds,
    },
    /// Random walk: a new heading every 1–3 s, occasional jumps.
    Wander {
        seconds: Seconds,
    },
    /// Disconnect and reconnect after a while.
    Leave {
        seconds: Seconds,
    },
    /// Start judging an expectation (instant: the script goes on while it is judged).
    Expect(Expectation),
    /// The body `count` times, or forever.
    Repeat {
        count: Option<u32>,
        body: Vec<Step>,
    },
}

/// A parsed script.
#[derive(Debug, Clone, PartialEq)]
pub struct Script {
    pub name: String,
    /// Where it came from (the file given, or the shipped script's name): expectations name it.
    pub source: String,
    /// At most one bot runs it at a time when bots cycle through several scripts (it uses
    /// something only one player can, like the elevator).
    pub exclusive: bool,
    pub seed: Option<u64>,
    pub steps: Vec<Step>,
}

/// A parse error with its line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{source_name}:{line}: {message}")]
pub struct ScriptError {
    pub source_name: String,
    pub line: usize,
    pub message: String,
}

/// The scripts shipped in `assets/soak/`, embedded (name, text).
pub const SHIPPED: &[(&str, &str)] = &[
    (
        "random_walk.txt",
        include_str!("../../assets/soak/random_walk.txt"),
    ),
    (
        "waypoints.txt",
        include_str!("../../assets/soak/waypoints.txt"),
    ),
    (
        "jump_fire.txt",
        include_str!("../../assets/soak/jump_fire.txt"),
    ),
    (
        "elevator.txt",
        include_str!("../../assets/soak/elevator.txt"),
    ),
    ("corners.txt", include_str!("../../assets/soak/corners.txt")),
    ("churn.txt", include_str!("../../assets/soak/churn.txt")),
    ("stairs.txt", include_str!("../../assets/soak/stairs.txt")),
    (
        "ramps_slab.txt",
        include_str!("../../assets/soak/ramps_slab.txt"),
    ),
    (
        "map_features.txt",
        include_str!("../../assets/soak/map_features.txt"),
    ),
];

/// Which script each of `bots` bots runs when they cycle through `scripts`: bot i runs
/// script i mod n, except that an `exclusive` script already taken passes the bot on to the
/// next script that is free (or not exclusive). When every script is exclusive and taken, the
/// bot runs its own in turn anyway.
pub fn assign(scripts: &[Script], bots: u32) -> Vec<usize> {
    let n = scripts.len().max(1);
    let mut taken = vec![false; n];
    (0..bots as usize)
        .map(|i| {
            let first = i % n;
            let pick = (0..n)
                .map(|k| (first + k) % n)
                .find(|&c| !(scripts.get(c).is_some_and(|s| s.exclusive) && taken[c]))
                .unwrap_or(first);
            taken[pick] = true;
            pick
        })
        .collect()
}

/// Parses every shipped script.
pub fn shipped() -> Vec<Script> {
    SHIPPED
        .iter()
        .map(|(name, text)| parse(text, name).expect("shipped scripts parse (tested)"))
        .collect()
}

/// Longest script accepted, and deepest `repeat` nesting.
pub const MAX_SCRIPT_BYTES: usize = 64 * 1024;
pub const MAX_DEPTH: usize = 8;

fn number(word: Option<&&str>, what: &str, lo: f32, hi: f32) -> Result<f32, String> {
    let word = word.ok_or_else(|| format!("missing {what}"))?;
    let v: f32 = word
        .parse()
        .map_err(|_| format!("{what} `{word}` is not a number"))?;
    if !v.is_finite() || v < lo || v > hi {
        return Err(format!("{what} {v} is outside [{lo}, {hi}]"));
    }
    Ok(v)
}

/// Parses a script; `source_name` names it in errors.
pub fn parse(text: &str, source_name: &str) -> Result<Script, ScriptError> {
    let err = |line: usize, message: String| ScriptError {
        source_name: source_name.to_string(),
        line,
        message,
    };
    if text.len() > MAX_SCRIPT_BYTES {
        return Err(err(
            1,
            format!("script longer than {MAX_SCRIPT_BYTES} bytes"),
        ));
    }
    let mut script = Script {
        name: source_name.to_string(),
        source: source_name.to_string(),
        exclusive: false,
        seed: None,
        steps: Vec::new(),
    };
    // Stack of open blocks: (line it opened on, repeat count, steps so far).
    let mut stack: Vec<(usize, Option<u32>, Vec<Step>)> = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let code = raw.split('#').next().unwrap_or("").trim();
        if code.is_empty() {
            continue;
        }
        let words: Vec<&str> = code.split_whitespace().collect();
        let at = |m: String| err(line, m);
        let step = match words[0] {
            "name" if stack.is_empty() => {
                script.name = words[1..].join(" ");
                continue;
            }
            "exclusive" if stack.is_empty() && words.len() == 1 => {
                script.exclusive = true;
                continue;
            }
            "seed" if stack.is_empty() => {
                let s = words.get(1).and_then(|w| w.parse::<u64>().ok());
                script.seed = Some(s.ok_or_else(|| at("seed needs a whole number".into()))?);
                continue;
            }
            "repeat" => {
                let count = match words.get(1) {
                    None | Some(&"{") => None,
                    Some(w) => Some(
                        w.parse::<u32>()
                            .map_err(|_| at(format!("repeat count `{w}` is not a whole number")))?,
                    ),
                };
                if words.last() != Some(&"{") {
                    return Err(at("repeat needs `{` at the end of its line".into()));
                }
                if stack.len() >= MAX_DEPTH {
                    return Err(at(format!("repeat nested deeper than {MAX_DEPTH}")));
                }
                stack.push((line, count, Vec::new()));
                continue;
            }
            "}" => {
                let Some((_, count, body)) = stack.pop() else {
                    return Err(at("`}` without an open repeat".into()));
                };
                if body.is_empty() {
                    return Err(at("empty repeat block".into()));
                }
                Step::Repeat { count, body }
            }
            "walk" | "run" => {
                let forward = number(words.get(1), "forward", -1.0, 1.0).map_err(at)?;
                let strafe = number(words.get(2), "strafe", -1.0, 1.0).map_err(at)?;
                let seconds =
                    parse_seconds(words.get(3).ok_or_else(|| at("missing duration".into()))?)
                        .map_err(at)?;
                Step::Move {
                    forward,
                    strafe,
                    run: words[0] == "run",
                    seconds,
                }
            }
            "turn" => Step::Turn {
                degrees: number(words.get(1), "degrees", -3600.0, 3600.0).map_err(at)?,
            },
            "look" => Step::Look {
                yaw: number(words.get(1), "yaw", -3600.0, 3600.0).map_err(at)?,
                pitch: number(words.get(2), "pitch", -89.0, 89.0).map_err(at)?,
            },
            "jump" => Step::Jump,
            "use" => Step::Use,
            "respawn" => Step::Respawn,
            "fire" => {
                let count = match words.get(1) {
                    Some(w) => w
                        .parse::<u32>()
                        .ok()
                        .filter(|&c| (1..=10_000).contains(&c))
                        .ok_or_else(|| at(format!("fire count `{w}` must be 1..=10000")))?,
                    None => 1,
                };
                let every = match (words.get(2), words.get(3)) {
                    (None, _) => 0.1,
                    (Some(&"every"), Some(d)) => parse_seconds(d).map_err(at)?,
                    _ => return Err(at("expected `fire [count] [every <duration>]`".into())),
                };
                Step::Fire { count, every }
            }
            "wait" => Step::Wait {
                seconds: parse_seconds(words.get(1).ok_or_else(|| at("missing duration".into()))?)
                    .map_err(at)?,
            },
            "wander" => Step::Wander {
                seconds: parse_seconds(words.get(1).ok_or_else(|| at("missing duration".into()))?)
                    .map_err(at)?,
            },
            "leave" => Step::Leave {
                seconds: parse_seconds(words.get(1).ok_or_else(|| at("missing duration".into()))?)
                    .map_err(at)?,
            },
            "goto" => {
                let x = number(words.get(1), "x", -1e5, 1e5).map_err(at)?;
                let z = number(words.get(2), "z", -1e5, 1e5).map_err(at)?;
                let (mut run, mut within, mut timeout) = (false, 1.0, 20.0);
                let mut i = 3;
                while i < words.len() {
                    match words[i] {
                        "run" => run = true,
                        "within" => {
                            within = number(words.get(i + 1), "within", 0.05, 100.0).map_err(at)?;
                            i += 1;
                        }
                        "timeout" => {
                            timeout = parse_seconds(
                                words
                                    .get(i + 1)
                                    .ok_or_else(|| at("missing timeout".into()))?,
                            )
                            .map_err(at)?;
                            i += 1;
                        }
                        w => {
                            return Err(at(format!(
                                "unexpected `{w}` in goto (run, within <m>, timeout <duration>)"
                            )));
                        }
                    }
                    i += 1;
                }
                Step::Goto {
                    x,
                    z,
                    run,
                    within,
                    timeout,
                }
            }
            "expect" => {
                let (condition, window) = expect::parse(&words[1..], parse_seconds)
                    .map_err(|m| at(format!("expect: {m}")))?;
                Step::Expect(Expectation {
                    condition,
                    window,
                    source: source_name.to_string(),
                    line: u32::try_from(line).unwrap_or(u32::MAX),
                    text: code.to_string(),
                })
            }
            other => return Err(at(format!("unknown instruction `{other}`"))),
        };
        let arity_ok = match &step {
            Step::Jump | Step::Use | Step::Respawn => words.len() == 1,
            _ => true,
        };
        if !arity_ok {
            return Err(at(format!("`{}` takes no arguments", words[0])));
        }
        match stack.last_mut() {
            Some((_, _, body)) => body.push(step),
            None => script.steps.push(step),
        }
    }
    if let Some((opened, _, _)) = stack.last() {
        return Err(err(*opened, "repeat block is never closed".into()));
    }
    if script.steps.is_empty() {
        return Err(err(1, "script has no instructions".into()));
    }
    Ok(script)
}

/// What the bot sees of itself (from the snapshots it receives).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observed {
    pub x: f32,
    pub z: f32,
}

/// What the runner wants this tick.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Action {
    pub commands: Vec<ClientCommand>,
    /// Disconnect now and reconnect after this many seconds.
    pub leave_for: Option<Seconds>,
    /// Expectations the script reached this tick, to be judged from now on.
    pub expectations: Vec<Expectation>,
}

#[derive(Debug, Clone)]
struct Frame {
    steps: Vec<Step>,
    pc: usize,
    remaining: Option<u32>,
}

/// Within this many metres of its point a `goto` slows down (its intent scales with the
/// distance left, down to a fifth).
const ARRIVAL_METRES: f32 = 2.0;

/// Runs a script tick by tick. Deterministic for a given script, seed and observations.
#[derive(Debug, Clone)]
pub struct ScriptRunner {
    stack: Vec<Frame>,
    rng: SimRng,
    dt: Seconds,
    yaw: f32,
    /// Progress within the current step.
    elapsed: Seconds,
    fired: u32,
    wander_heading_left: Seconds,
    wander_intent: (f32, f32, bool),
    finished: bool,
}

impl ScriptRunner {
    /// `tick_rate` is the rate `tick` is called at.
    pub fn new(script: &Script, seed: u64, tick_rate: u32) -> Self {
        Self {
            stack: vec![Frame {
                steps: script.steps.clone(),
                pc: 0,
                remaining: Some(1),
            }],
            rng: SimRng::new(script.seed.unwrap_or(seed)),
            dt: 1.0 / f64::from(tick_rate.max(1)),
            yaw: 0.0,
            elapsed: 0.0,
            fired: 0,
            wander_heading_left: 0.0,
            wander_intent: (0.0, 0.0, false),
            finished: false,
        }
    }

    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Starts the script over from its first step, keeping its random state and heading (the
    /// soak does this when the bot died and its script did not expect it: the steps after the
    /// death assume a place it is no longer at).
    pub fn restart(&mut self) {
        self.stack.truncate(1);
        if let Some(root) = self.stack.first_mut() {
            root.pc = 0;
            root.remaining = Some(1);
        }
        self.elapsed = 0.0;
        self.fired = 0;
        self.wander_heading_left = 0.0;
        self.finished = false;
    }

    fn current(&mut self) -> Option<Step> {
        loop {
            let frame = self.stack.last_mut()?;
            if frame.pc < frame.steps.len() {
                let step = frame.steps[frame.pc].clone();
                if let Step::Repeat { count, body } = step {
                    frame.pc += 1;
                    self.stack.push(Frame {
                        steps: body,
                        pc: 0,
                        remaining: count,
                    });
                    continue;
                }
                return Some(step);
            }
            // End of a block: loop it or pop it.
            match frame.remaining {
                Some(n) if n <= 1 => {
                    self.stack.pop();
                }
                Some(n) => {
                    frame.remaining = Some(n - 1);
                    frame.pc = 0;
                }
                None => frame.pc = 0,
            }
        }
    }

    fn advance(&mut self) {
        if let Some(frame) = self.stack.last_mut() {
            frame.pc += 1;
        }
        self.elapsed = 0.0;
        self.fired = 0;
    }

    /// The commands for the next tick. `observed` is the bot's latest known position (`None`
    /// before its first snapshot).
    pub fn tick(&mut self, observed: Option<Observed>) -> Action {
        let mut action = Action::default();
        // Instant steps run back to back (bounded, so a script of only instant steps inside a
        // `repeat` cannot spin forever within one tick).
        for _ in 0..64 {
            let Some(step) = self.current() else {
                self.finished = true;
                action.commands.push(ClientCommand::Move {
                    forward: 0.0,
                    strafe: 0.0,
                    run: false,
                });
                return action;
            };
            match step {
                Step::Turn { degrees } => {
                    self.yaw = wrap(self.yaw + degrees.to_radians());
                    action.commands.push(self.look(0.0));
                    self.advance();
                }
                Step::Look { yaw, pitch } => {
                    self.yaw = wrap(yaw.to_radians());
                    action.commands.push(self.look(pitch.to_radians()));
                    self.advance();
                }
                Step::Jump => {
                    action.commands.push(ClientCommand::Jump);
                    self.advance();
                }
                Step::Use => {
                    action.commands.push(ClientCommand::Use);
                    self.advance();
                }
                Step::Respawn => {
                    action.commands.push(ClientCommand::Respawn);
                    self.advance();
                }
                Step::Expect(e) => {
                    action.expectations.push(e);
                    self.advance();
                }
                Step::Leave { seconds } => {
                    action.leave_for = Some(seconds);
                    self.advance();
                    return action;
                }
                Step::Move {
                    forward,
                    strafe,
                    run,
                    seconds,
                } => {
                    action.commands.push(ClientCommand::Move {
                        forward,
                        strafe,
                        run,
                    });
                    return self.timed(action, seconds);
                }
                Step::Wait { seconds } => {
                    action.commands.push(ClientCommand::Move {
                        forward: 0.0,
                        strafe: 0.0,
                        run: false,
                    });
                    return self.timed(action, seconds);
                }
                Step::Fire { count, every } => {
                    let due = self.fired == 0 || self.elapsed >= f64::from(self.fired) * every;
                    if due {
                        action.commands.push(ClientCommand::Fire);
                        self.fired += 1;
                    }
                    self.elapsed += self.dt;
                    if self.fired >= count {
                        self.advance();
                    }
                    return action;
                }
                Step::Wander { seconds } => {
                    if self.wander_heading_left <= 0.0 {
                        self.wander_heading_left = 1.0 + 2.0 * self.rng.f64();
                        self.yaw = wrap(self.yaw + ((self.rng.f64() - 0.5) * 4.0) as f32);
                        let run = self.rng.f64() < 0.3;
                        self.wander_intent = (1.0, ((self.rng.f64() - 0.5) * 0.6) as f32, run);
                        action.commands.push(self.look(0.0));
                        if self.rng.f64() < 0.25 {
                            action.commands.push(ClientCommand::Jump);
                        }
                    }
                    self.wander_heading_left -= self.dt;
                    let (forward, strafe, run) = self.wander_intent;
                    action.commands.push(ClientCommand::Move {
                        forward,
                        strafe,
                        run,
                    });
                    return self.timed(action, seconds);
                }
                Step::Goto {
                    x,
                    z,
                    run,
                    within,
                    timeout,
                } => {
                    let Some(me) = observed else {
                        // Nothing seen yet: wait (the timeout still runs).
                        action.commands.push(ClientCommand::Move {
                            forward: 0.0,
                            strafe: 0.0,
                            run: false,
                        });
                        return self.timed(action, timeout);
                    };
                    let (dx, dz) = (x - me.x, z - me.z);
                    if (dx * dx + dz * dz).sqrt() <= within {
                        action.commands.push(ClientCommand::Move {
                            forward: 0.0,
                            strafe: 0.0,
                            run: false,
                        });
                        self.advance();
                        continue;
                    }
                    // Heading 0 looks along +Z, positive turns toward +X.
                    self.yaw = dx.atan2(dz);
                    action.commands.push(self.look(0.0));
                    // Arrive rather than overshoot: the bot sees itself a snapshot late and a
                    // body takes a while to stop, so it slows down over the last metres.
                    let d = (dx * dx + dz * dz).sqrt();
                    action.commands.push(ClientCommand::Move {
                        forward: (d / ARRIVAL_METRES).clamp(0.2, 1.0),
                        strafe: 0.0,
                        run: run && d > ARRIVAL_METRES,
                    });
                    return self.timed(action, timeout);
                }
                Step::Repeat { .. } => unreachable!("current() expands repeats"),
            }
        }
        action
    }

    fn timed(&mut self, action: Action, seconds: Seconds) -> Action {
        self.elapsed += self.dt;
        if self.elapsed + 1e-9 >= seconds {
            self.advance();
        }
        action
    }

    fn look(&self, pitch: f32) -> ClientCommand {
        ClientCommand::Look {
            yaw: self.yaw,
            pitch,
        }
    }
}

fn wrap(yaw: f32) -> f32 {
    let tau = std::f32::consts::TAU;
    (yaw + std::f32::consts::PI).rem_euclid(tau) - std::f32::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_script_parses_and_runs() {
        let dir =
            std::path::PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("run by cargo"))
                .join("../assets/soak");
        let on_disk: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter(|n| n.ends_with(".txt"))
            .collect();
        assert_eq!(
            on_disk.len(),
            SHIPPED.len(),
            "every script in assets/soak is embedded"
        );
        for script in shipped() {
            let mut r = ScriptRunner::new(&script, 1, 60);
            let commands: usize = (0..6000)
                .map(|_| r.tick(Some(Observed { x: 0.0, z: 0.0 })).commands.len())
                .sum();
            assert!(commands > 0, "{} sends nothing", script.name);
        }
    }

    #[test]
    fn scripts_parse_with_line_numbers_in_errors() {
        let s = parse("name corners\nseed 5\nrepeat 2 {\n  walk 1 -1 1s  # into a corner\n  fire 3 every 100ms\n}\nleave 500ms\n", "t").unwrap();
        assert_eq!(s.name, "corners");
        assert_eq!(s.seed, Some(5));
        assert_eq!(s.steps.len(), 2);
        assert!(matches!(&s.steps[0], Step::Repeat { count: Some(2), body } if body.len() == 2));
        for (text, line) in [
            ("walk 1 0\n", 1),
            ("wait 1s\nfly 3\n", 2),
            ("repeat {\nwalk 2 0 1s\n}\n", 2),
            ("repeat {\njump\n", 1),
            ("}\n", 1),
            ("goto 1 2 sideways\n", 1),
            ("jump high\n", 1),
            ("wait 9999h\n", 1),
            ("fire 0\n", 1),
            ("# nothing\n", 1),
        ] {
            let e = parse(text, "bad.txt").unwrap_err();
            assert_eq!(e.line, line, "{text:?}: {e}");
            assert!(e.to_string().starts_with(&format!("bad.txt:{line}:")));
        }
        assert!(parse(&"repeat {\n".repeat(9), "deep").is_err());
    }

    #[test]
    fn the_runner_follows_the_script_tick_by_tick() {
        let s = parse(
            "walk 1 0 100ms\nfire 2 every 50ms\nturn 90\nleave 1s\nwait 50ms\n",
            "t",
        )
        .unwrap();
        let mut r = ScriptRunner::new(&s, 1, 100);
        let mut ticks = Vec::new();
        while !r.finished() && ticks.len() < 100 {
            ticks.push(r.tick(None));
        }
        // 10 ticks of walking, then fire at 0 and 50 ms (6 ticks), then turn + leave at once.
        assert!(ticks[..10].iter().all(|a| a.commands
            == vec![ClientCommand::Move {
                forward: 1.0,
                strafe: 0.0,
                run: false
            }]));
        let fires: Vec<usize> = ticks
            .iter()
            .enumerate()
            .filter(|(_, a)| a.commands.contains(&ClientCommand::Fire))
            .map(|(i, _)| i)
            .collect();
        assert_eq!(fires, vec![10, 15]);
        let leave = ticks.iter().position(|a| a.leave_for.is_some()).unwrap();
        assert_eq!(ticks[leave].leave_for, Some(1.0));
        assert!(
            matches!(ticks[leave].commands[0], ClientCommand::Look { yaw, .. } if (yaw - std::f32::consts::FRAC_PI_2).abs() < 1e-6)
        );
        assert!(r.finished());
    }

    #[test]
    fn goto_steers_toward_the_point_and_stops_there() {
        let s = parse("goto 10 0 within 0.5\n", "t").unwrap();
        let mut r = ScriptRunner::new(&s, 1, 60);
        let mut me = Observed { x: 0.0, z: 0.0 };
        for _ in 0..600 {
            let a = r.tick(Some(me));
            if r.finished() {
                break;
            }
            // A toy body: 5 m/s along the commanded heading.
            if let Some(ClientCommand::Look { yaw, .. }) = a.commands.first() {
                me.x += yaw.sin() * 5.0 / 60.0;
                me.z += yaw.cos() * 5.0 / 60.0;
            }
        }
        assert!(r.finished());
        assert!((me.x - 10.0).abs() < 0.6 && me.z.abs() < 0.1, "{me:?}");
    }

    #[test]
    fn wander_is_deterministic_per_seed_and_instant_loops_are_bounded() {
        let s = parse("wander 2s\n", "t").unwrap();
        let run = |seed| {
            let mut r = ScriptRunner::new(&s, seed, 60);
            (0..120).map(|_| r.tick(None)).collect::<Vec<_>>()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
        let spin = parse("repeat {\nturn 1\n}\n", "t").unwrap();
        let a = ScriptRunner::new(&spin, 1, 60).tick(None);
        assert_eq!(a.commands.len(), 64);
        assert_eq!(parse_duration("1.5m"), Ok(90.0));
    }

    #[test]
    fn an_exclusive_script_runs_on_one_bot_only() {
        let a = parse("walk 1 0 1s\n", "a").unwrap();
        let lift = parse("exclusive\nuse\n", "lift").unwrap();
        assert!(lift.exclusive && !a.exclusive);
        let b = parse("wander 1s\n", "b").unwrap();
        let scripts = [a, lift, b];
        assert_eq!(assign(&scripts, 7), vec![0, 1, 2, 0, 2, 2, 0]);
        // Only exclusive scripts: every bot still gets one.
        let only = [parse("exclusive\njump\n", "x").unwrap()];
        assert_eq!(assign(&only, 3), vec![0, 0, 0]);
        assert!(parse("repeat {\nexclusive\n}\n", "t").is_err());
        assert!(parse("exclusive now\njump\n", "t").is_err());
    }

    #[test]
    fn restart_goes_back_to_the_first_step_from_inside_a_repeat() {
        let s = parse(
            "expect on_ground\nrepeat {\n  walk 1 0 50ms\n  fire\n}\n",
            "t",
        )
        .unwrap();
        let mut r = ScriptRunner::new(&s, 1, 100);
        let first = r.tick(None);
        assert_eq!(first.expectations.len(), 1);
        assert_eq!(first.expectations[0].line, 1);
        for _ in 0..7 {
            assert!(r.tick(None).expectations.is_empty());
        }
        r.restart();
        let again = r.tick(None);
        assert_eq!(again.expectations.len(), 1, "{again:?}");
        assert_eq!(again.commands, first.commands);
    }
}
