//! The real `client` binary in a real window: an Xvfb display (lavapipe renders), a real server
//! on loopback, and synthetic X input from `xdotool` going through winit exactly as a player's
//! keyboard and mouse would. Asserts that the server saw the player join, move (W held) and fire
//! (mouse clicks after a click captured the mouse), that F12 wrote a screenshot matching the
//! golden of the spawn view, that the renderer followed a window resize, and that closing the
//! window left the game cleanly (the server records `ClientQuit`). `scripts/test.sh` installs
//! Xvfb and xdotool; without them this test fails with the command to install them.
#![allow(
    clippy::disallowed_methods,
    reason = "a process test waits on real time for a real window and server"
)]

use std::io::{BufRead, BufReader};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use engine_protocol::messages::{DisconnectReason, PlayerStatus};
use engine_server::net::host::HostConfig;
use engine_server::net::run::{LoopConfig, RunningServer, ServerOptions};
use engine_server::net::tls::CertSource;
use engine_sim::command::ClientId;
use engine_sim::world::WorldConfig;

const CLIENT: &str = env!("CARGO_BIN_EXE_client");
const W: u32 = 480;
const H: u32 = 270;

fn need(tool: &str) {
    let found = Command::new("sh")
        .args(["-c", &format!("command -v {tool}")])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        found,
        "{tool} is missing: run ./scripts/test.sh (it installs xvfb and xdotool) or \
         `apt-get install -y xvfb xdotool`"
    );
}

struct Display {
    child: Child,
    name: String,
}

impl Drop for Display {
    fn drop(&mut self) {
        // SIGTERM first so Xvfb removes its socket and lock file; a SIGKILLed server leaves
        // both behind, and stale ones used to pile up across runs on one machine.
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Starts Xvfb on a display number it picks itself (`-displayfd`): the server skips numbers in
/// use and reclaims stale locks whose process is gone, which a number guessed here cannot know.
/// The display is then asked for its geometry until it answers: once a reported display
/// refused every client (CI: "Failed to open connection to X server" right after the previous
/// test's server on the same number shut down), so a server that never answers is replaced.
fn xvfb() -> Display {
    need("Xvfb");
    need("xdotool");
    for _ in 0..3 {
        let display = start_xvfb();
        let deadline = Instant::now() + Duration::from_secs(10);
        while Instant::now() < deadline {
            let answered = Command::new("xdotool")
                .arg("getdisplaygeometry")
                .env("DISPLAY", &display.name)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .status()
                .is_ok_and(|s| s.success());
            if answered {
                return display;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        eprintln!("Xvfb on {} never answered; starting another", display.name);
    }
    panic!("three Xvfb servers in a row never answered on their displays");
}

fn start_xvfb() -> Display {
    let mut child = Command::new("Xvfb")
        .args([
            "-displayfd",
            "1",
            "-screen",
            "0",
            "800x600x24",
            "-nolisten",
            "tcp",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("Xvfb starts");
    let stdout = child.stdout.take().expect("Xvfb's stdout is piped");
    let mut stderr = child.stderr.take().expect("Xvfb's stderr is piped");
    // The first line on stdout is the display number; both pipes are then drained for the
    // server's life so it never blocks on (or dies of) a closed or full pipe.
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        let mut out = BufReader::new(stdout);
        let mut first = String::new();
        let _ = out.read_line(&mut first);
        let _ = tx.send(first);
        let _ = std::io::copy(&mut out, &mut std::io::sink());
    });
    let number = rx
        .recv_timeout(Duration::from_secs(20))
        .ok()
        .and_then(|l| l.trim().parse::<u32>().ok());
    if let Some(n) = number {
        std::thread::spawn(move || std::io::copy(&mut stderr, &mut std::io::sink()));
        return Display {
            child,
            name: format!(":{n}"),
        };
    }
    let _ = child.kill();
    let _ = child.wait();
    let mut why = String::new();
    let _ = std::io::Read::read_to_string(&mut stderr, &mut why);
    panic!("Xvfb did not report a display number; its stderr:\n{why}");
}

fn xdotool(display: &Display, args: &[&str]) -> String {
    let out = Command::new("xdotool")
        .args(args)
        .env("DISPLAY", &display.name)
        .output()
        .expect("xdotool runs");
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

fn lines(r: impl std::io::Read + Send + 'static) -> Receiver<String> {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        for l in BufReader::new(r).lines().map_while(Result::ok) {
            if tx.send(l).is_err() {
                break;
            }
        }
    });
    rx
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("engine-window-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn server(dir: &Path) -> RunningServer {
    let map = engine_content::default_map();
    // No soldiers: nobody else moves or shoots, so the spawn view is the same every run.
    let world = WorldConfig {
        soldiers: false,
        ..WorldConfig::default()
    };
    let options = ServerOptions {
        bind: SocketAddr::from(([127, 0, 0, 1], 0)),
        cert: CertSource::SelfSigned {
            state_dir: dir.to_path_buf(),
        },
        rendezvous: Some(dir.join("rendezvous")),
        host: HostConfig::default(),
        run: LoopConfig::default(),
        io_threads: 1,
    };
    RunningServer::start(&map, world, options).expect("server starts")
}

/// The player's client id, position and status on the server, once it has joined.
fn player(server: &RunningServer) -> Option<(ClientId, glam::DVec3, PlayerStatus)> {
    let host = server.host();
    let c = host.clients().into_iter().find(|c| c.name == "xvfb")?;
    let (client, id) = (c.client?, c.player?);
    let entity = host.world().scene().get(id)?;
    let position = entity.physics.as_ref()?.position();
    Some((client, position, host.world().player_status(id)?))
}

/// The player's heading on the server.
fn yaw(server: &RunningServer) -> Option<f64> {
    let host = server.host();
    let c = host.clients().into_iter().find(|c| c.name == "xvfb")?;
    Some(host.world().scene().get(c.player?)?.physics.as_ref()?.yaw)
}

fn wait_for<T>(timeout: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn goldens_dir() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
        .join("../tests/goldens")
}

/// FLIP mean and 99th percentile of `test` against `reference`.
fn flip(reference: &image::RgbImage, test: &image::RgbImage) -> (f32, f32) {
    let r = nv_flip::FlipImageRgb8::with_data(reference.width(), reference.height(), reference);
    let t = nv_flip::FlipImageRgb8::with_data(test.width(), test.height(), test);
    let error = nv_flip::flip(r, t, nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    let mut pool = nv_flip::FlipPool::from_image(&error);
    (pool.mean(), pool.get_percentile(0.99, false))
}

/// The client binary in `display`'s window with settings `config`, screenshots into `shots`,
/// at most two minutes, its log on a pipe; `args` say what to show.
fn client(display: &Display, config: &Path, shots: &Path, args: &[&str]) -> Child {
    Command::new(CLIENT)
        .args(args)
        .arg("--config")
        .arg(config)
        .arg("--screenshot-dir")
        .arg(shots)
        .args(["--seconds", "120"])
        .env("DISPLAY", &display.name)
        .env("RUST_LOG", "engine_client=info")
        .env_remove("WAYLAND_DISPLAY")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("client starts")
}

/// `line` without its terminal colour sequences (ESC [ … m).
fn strip_ansi(line: &str) -> String {
    let mut out = String::new();
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for c in chars.by_ref() {
                if c == 'm' {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

fn screenshots(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    v.retain(|p| p.extension().is_some_and(|e| e == "png"));
    v.sort();
    v
}

#[test]
fn the_window_client_moves_fires_screenshots_resizes_and_leaves_cleanly() {
    play_in_the_window("vulkan", "Vulkan");
}

/// The same session on the GL backend (EGL on Mesa's llvmpipe), held to the same golden.
#[test]
fn the_window_client_plays_on_the_gl_backend() {
    play_in_the_window("gl", "Gl");
}

/// Joins a server in the window on `backend` (`--backend`; the log must name `wgpu_name`),
/// screenshots the spawn against its golden, walks, turns, fires, resizes, shows the overlay
/// and leaves.
fn play_in_the_window(backend: &str, wgpu_name: &str) {
    let display = xvfb();
    let dir = temp_dir(&format!("play-{backend}"));
    let server = server(&dir.join("state"));
    let config = dir.join("client.toml");
    std::fs::write(
        &config,
        format!("[window]\nwidth = {W}\nheight = {H}\n[player]\nname = \"xvfb\"\n"),
    )
    .unwrap();
    let shots = dir.join("shots");
    let mut client = client(
        &display,
        &config,
        &shots,
        &[
            "--backend",
            backend,
            "--connect",
            &server.addr().to_string(),
            "--cert-hash",
            &server.fingerprint().to_string(),
        ],
    );
    let log = lines(client.stderr.take().unwrap());
    let mut seen = Vec::new();
    let mut wait_log = |needle: &str, timeout: Duration| {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match log.recv_timeout(left) {
                Ok(l) => {
                    let hit = l.contains(needle);
                    seen.push(l.clone());
                    if hit {
                        return l;
                    }
                }
                Err(_) => panic!(
                    "no `{needle}` from the client; it said:\n{}",
                    seen.join("\n")
                ),
            }
        }
    };
    let ready = strip_ansi(&wait_log("renderer device ready", Duration::from_secs(60)));
    assert!(
        ready.contains(&format!("backend={wgpu_name} ")),
        "not on {wgpu_name}: {ready}"
    );
    wait_log("in game", Duration::from_secs(60));
    let (client_id, spawn, before) =
        wait_for(Duration::from_secs(10), "the player on the server", || {
            player(&server)
        });
    assert!(before.alive && before.ammo == before.max_ammo && before.max_ammo > 0);
    let window = wait_for(Duration::from_secs(10), "the window", || {
        let id = xdotool(&display, &["search", "--name", "Deferred engine"]);
        id.lines().next().map(str::to_string)
    });
    xdotool(&display, &["windowfocus", &window]);
    // Let interpolation settle on the spawn (the HUD's join message fades in 6 s anyway).
    std::thread::sleep(Duration::from_secs(1));

    // F12: the screenshot of the spawn view, through the client's own path.
    xdotool(&display, &["key", "--window", &window, "F12"]);
    let first = wait_for(Duration::from_secs(20), "the F12 screenshot", || {
        screenshots(&shots).into_iter().next()
    });
    std::thread::sleep(Duration::from_millis(300));
    let shot = image::open(&first).expect("a PNG").to_rgb8();
    assert_eq!((shot.width(), shot.height()), (W, H));
    let golden = goldens_dir().join("client_window_spawn.png");
    if std::env::var("UPDATE_GOLDENS").is_ok_and(|v| v == "1") {
        shot.save(&golden).unwrap();
    } else {
        let reference = image::open(&golden)
            .unwrap_or_else(|e| panic!("{}: {e} (UPDATE_GOLDENS=1 creates it)", golden.display()))
            .to_rgb8();
        let (mean, p99) = flip(&reference, &shot);
        eprintln!("F12 screenshot vs golden: FLIP mean {mean:.4}, p99 {p99:.4}");
        // The render goldens' limits: the spawn view is deterministic (no soldiers, nothing
        // else moves in view), so the live window is held as tightly as an offscreen frame.
        assert!(
            mean <= 0.002 && p99 <= 0.05,
            "F12 screenshot differs from the golden: FLIP mean {mean:.4} (limit 0.002), p99 \
             {p99:.4} (limit 0.05), {}",
            first.display()
        );
    }

    // A click captures the mouse; W held walks. Mouse events go through XTest (winit reads
    // the mouse through XInput2, which synthetic XSendEvent clicks do not reach); keys are sent
    // to the window.
    xdotool(
        &display,
        &[
            "mousemove",
            "--window",
            &window,
            &(W / 2).to_string(),
            &(H / 2).to_string(),
        ],
    );
    xdotool(&display, &["click", "1"]);
    xdotool(&display, &["keydown", "--window", &window, "w"]);
    let moved = wait_for(Duration::from_secs(15), "the player to walk", || {
        let (_, p, _) = player(&server)?;
        let d = (p - spawn).length();
        (d > 1.5).then_some(d)
    });
    xdotool(&display, &["keyup", "--window", &window, "w"]);
    // Mouse-look: moving the captured mouse right turns the player right (its yaw falls: the
    // heading grows towards +X, which is screen-left in the right-handed view).
    let yaw0 = yaw(&server).expect("the player's yaw");
    let turned = wait_for(Duration::from_secs(15), "the player to turn", || {
        xdotool(&display, &["mousemove_relative", "--", "40", "0"]);
        std::thread::sleep(Duration::from_millis(100));
        let d = engine_client::app::input::wrap_angle((yaw(&server)? - yaw0) as f32);
        (d < -0.1).then_some(d)
    });
    // Clicks while captured fire.
    let deadline = Instant::now() + Duration::from_secs(15);
    let fired = loop {
        xdotool(&display, &["click", "1"]);
        std::thread::sleep(Duration::from_millis(100));
        if let Some((_, _, s)) = player(&server)
            && s.ammo < before.ammo
        {
            break before.ammo - s.ammo;
        }
        if Instant::now() > deadline {
            xdotool(&display, &["windowclose", &window]);
            std::thread::sleep(Duration::from_secs(3));
            let _ = client.kill();
            let rest: Vec<String> = log.try_iter().collect();
            panic!(
                "the player never fired; the client said:\n{}\n{}",
                seen.join("\n"),
                rest.join("\n")
            );
        }
    };

    // The renderer follows the window's new size: the next screenshot has it. F3 turns the
    // debug overlay on (its text is drawn in the overlay's blue, top left).
    xdotool(&display, &["windowsize", &window, "400", "300"]);
    xdotool(&display, &["key", "--window", &window, "F3"]);
    std::thread::sleep(Duration::from_millis(1500));
    xdotool(&display, &["key", "--window", &window, "F12"]);
    let second = wait_for(Duration::from_secs(20), "the second screenshot", || {
        screenshots(&shots).into_iter().nth(1)
    });
    std::thread::sleep(Duration::from_millis(300));
    let resized = image::open(&second).expect("a PNG").to_rgb8();
    assert_eq!((resized.width(), resized.height()), (400, 300));
    let overlay_text = (0..200)
        .flat_map(|x| (0..60).map(move |y| (x, y)))
        .filter(|&(x, y)| {
            let p = resized.get_pixel(x, y);
            p[2] > 200 && p[1] > 150 && p[0] < 190
        })
        .count();
    assert!(
        overlay_text > 150,
        "no debug overlay text top left ({overlay_text} pixels)"
    );

    // Closing the window leaves the game: the server hears ClientQuit.
    xdotool(&display, &["windowclose", &window]);
    let status = wait_for(Duration::from_secs(20), "the client to exit", || {
        client.try_wait().unwrap()
    });
    let left = wait_for(Duration::from_secs(10), "the departure", || {
        server
            .host()
            .take_departures()
            .into_iter()
            .find(|d| d.client == client_id)
    });
    assert_eq!(left.reason, DisconnectReason::ClientQuit);
    assert!(status.success(), "client exit status {status}");
    eprintln!(
        "window client on {backend}: walked {moved:.2} m, turned {:.1} degrees, fired {fired} rounds, \
         screenshots {} and {}",
        turned.to_degrees(),
        first.display(),
        second.display()
    );
    server.shutdown();
    let _ = std::fs::remove_dir_all(&dir);
}

/// `client --demo FILE` in the window, driven by keys: F12 screenshots while paused (Space)
/// are the same frame, Right skips 10 s (the timeline and the world change), closing the window
/// exits 0.
#[test]
fn the_window_plays_a_demo_with_its_keys() {
    let display = xvfb();
    let dir = temp_dir("demo");
    // Twenty seconds of four bots, recorded by the server's own file writer.
    let file = dir.join("match.edemo");
    {
        let map = engine_content::default_map();
        let config = HostConfig {
            bots: 4,
            ..HostConfig::default()
        };
        let mut host =
            engine_server::net::host::Host::new(&map, WorldConfig::default(), config).unwrap();
        let sink = engine_server::net::demo_file::DemoFile::create(&file).unwrap();
        host.start_recording(Box::new(sink), "match", None, String::new(), 0)
            .unwrap();
        for t in 1..=1200u32 {
            host.step(Duration::from_micros(16_667) * t);
        }
        host.stop_recording().unwrap();
        assert_eq!(
            engine_server::net::demo_file::wait_for_writers(Duration::from_secs(20)),
            0
        );
    }
    let config = dir.join("client.toml");
    std::fs::write(&config, format!("[window]\nwidth = {W}\nheight = {H}\n")).unwrap();
    let shots = dir.join("shots");
    let mut client = client(
        &display,
        &config,
        &shots,
        &["--demo", file.to_str().unwrap()],
    );
    let log = lines(client.stderr.take().unwrap());
    let deadline = Instant::now() + Duration::from_secs(90);
    let window = loop {
        let id = xdotool(&display, &["search", "--name", "Deferred engine"]);
        if let Some(w) = id.lines().next() {
            break w.to_string();
        }
        let exited = client.try_wait().unwrap();
        if exited.is_some() || Instant::now() > deadline {
            std::thread::sleep(Duration::from_millis(300));
            let said: Vec<String> = log.try_iter().collect();
            panic!(
                "no demo window (client {exited:?}); it said:\n{}",
                said.join("\n")
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    xdotool(&display, &["windowfocus", &window]);
    std::thread::sleep(Duration::from_secs(1));
    let shot = |n: usize| {
        xdotool(&display, &["key", "--window", &window, "F12"]);
        let path = wait_for(Duration::from_secs(20), "a screenshot", || {
            screenshots(&shots).into_iter().nth(n)
        });
        std::thread::sleep(Duration::from_millis(300));
        image::open(&path).expect("a PNG").to_rgb8()
    };
    xdotool(&display, &["key", "--window", &window, "space"]);
    std::thread::sleep(Duration::from_millis(800));
    let a = shot(0);
    std::thread::sleep(Duration::from_millis(800));
    let b = shot(1);
    assert_eq!((a.width(), a.height()), (W, H));
    let (mean, _) = flip(&a, &b);
    assert!(mean < 1e-4, "paused frames differ (FLIP mean {mean})");
    xdotool(&display, &["key", "--window", &window, "Right"]);
    std::thread::sleep(Duration::from_millis(800));
    let c = shot(2);
    let (mean, _) = flip(&b, &c);
    assert!(
        mean > 1e-3,
        "skipping 10 s changed nothing (FLIP mean {mean})"
    );
    xdotool(&display, &["windowclose", &window]);
    let status = wait_for(Duration::from_secs(20), "the client to exit", || {
        client.try_wait().unwrap()
    });
    assert!(status.success(), "client exit status {status}");
    let _ = std::fs::remove_dir_all(&dir);
}
