//! The client's game loop against a live server over loopback QUIC, headless: it joins, loads
//! the server's map, renders frames in game (the first-person view with the HUD), and after the
//! server restarts on the same address it is back in game on its next reconnect attempt (the
//! backoff is capped at 5 s, so that is within 5 s; the time is printed, not judged here). A
//! map the client does not have ends the session with a message that names the map and its
//! digest. Waits are conditions with generous deadlines: lavapipe frames on a shared 2-core
//! machine are slow, and no assertion here is on a duration.
#![allow(
    clippy::disallowed_methods,
    reason = "waits on a real server over real time"
)]

#[path = "common/loopback.rs"]
mod loopback;

use std::time::{Duration, Instant};

use engine_client::app::game::GameOptions;
use engine_client::app::headless_live::HeadlessGame;
use engine_client::app::hud::Screen;
use engine_client::app::input::Action;
use engine_client::render::Backend;
use engine_server::net::host::HostConfig;
use loopback::{start, start_on, state_dir};

fn options(server: &engine_server::net::run::RunningServer, name: &str) -> GameOptions {
    GameOptions {
        server: server.addr(),
        fingerprint: Some(server.fingerprint()),
        name: name.into(),
        map: None,
        reconnect: true,
        predict: true,
        spectate: false,
    }
}

/// Standard deviation of the luma of an image.
fn luma_spread(img: &image::RgbaImage) -> f64 {
    let l: Vec<f64> = img
        .pixels()
        .map(|p| 0.2126 * f64::from(p[0]) + 0.7152 * f64::from(p[1]) + 0.0722 * f64::from(p[2]))
        .collect();
    let mean = l.iter().sum::<f64>() / l.len() as f64;
    (l.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / l.len() as f64).sqrt()
}

#[test]
fn headless_client_plays_renders_and_is_back_in_game_on_the_next_attempt_after_a_restart() {
    let dir = state_dir("client-live");
    let server = start(&dir, HostConfig::default(), false);
    let addr = server.addr();
    let mut g =
        HeadlessGame::connect(options(&server, "live"), Backend::Auto, (320, 180)).expect("client");
    let first = g.until_in_game(Duration::from_secs(30)).expect("frames");
    assert!(first.in_game, "not in game: {:?}", g.game.screen());
    let mut last = first;
    for _ in 0..5 {
        last = g.frame().expect("frame");
        assert!(last.in_game);
    }
    // The camera is at the player's eye, on the server's player.
    let eye = last.eye.expect("an eye in game");
    let id = g.game.player().expect("a player");
    let on_server = server
        .host()
        .world()
        .scene()
        .get(id)
        .and_then(|e| e.physics.as_ref().map(|p| p.position()))
        .expect("the player on the server");
    let d = (eye.as_dvec3() - on_server).length();
    assert!(d < 1.0, "eye {eye} vs server player {on_server} ({d:.3} m)");
    let image = g.renderer.read_output().expect("readback");
    assert_eq!(image.dimensions(), (320, 180));
    assert!(
        luma_spread(&image) > 8.0,
        "the frame is flat: {}",
        luma_spread(&image)
    );
    // The crosshair is drawn at the centre: white pixels next to it.
    let bright = (150..=170)
        .flat_map(|x| (80..=100).map(move |y| (x, y)))
        .filter(|&(x, y)| {
            let p = image.get_pixel(x, y);
            p[0] > 230 && p[1] > 230 && p[2] > 230
        })
        .count();
    assert!(
        bright >= 6,
        "no crosshair at the centre ({bright} white pixels)"
    );

    // The elevator (a replicated entity) is drawn with its own transform.
    let world = g.game.world().expect("the world");
    assert!(!world.draws().is_empty() && world.objects().len() >= 2);
    assert!(
        world
            .draws()
            .iter()
            .all(|d| (d.object as usize) < world.objects().len())
    );
    let map_lights = world.map.lights.len();
    // Firing: the server applies it, the Fired event comes back, a muzzle flash lights up and
    // sparks fly.
    g.game.input.action(Action::Fire, true);
    g.game.input_changed();
    let fired = Instant::now();
    let (flash, sparks) = loop {
        g.frame().expect("frame");
        let w = g.game.world().expect("the world");
        let (particles, flashes) = w.effect_counts();
        if flashes > 0 && particles > 0 {
            assert!(
                w.lights().len() > map_lights,
                "the flash is one of the frame's lights"
            );
            break (flashes, particles);
        }
        assert!(
            fired.elapsed() < Duration::from_secs(30),
            "no muzzle flash 30 s after firing"
        );
    };
    g.game.input.action(Action::Fire, false);
    g.game.input_changed();
    eprintln!("firing: {flash} flash lights, {sparks} particles");

    // The server restarts on the same address (same certificate from the state directory).
    server.shutdown();
    let down = Instant::now();
    let mut screens = Vec::new();
    while down.elapsed() < Duration::from_secs(30) {
        let r = g.frame().expect("frame");
        if !r.in_game {
            screens.push(g.game.screen());
        }
        if screens
            .iter()
            .any(|s| matches!(s, Screen::Reconnecting { .. }))
        {
            break;
        }
    }
    // The player sees the connection was lost and when the next attempt comes.
    let countdown = screens.iter().find_map(|s| match s {
        Screen::Reconnecting {
            remaining, last, ..
        } => Some((*remaining, last.clone())),
        _ => None,
    });
    let (remaining, last) = countdown.unwrap_or_else(|| panic!("no reconnect screen: {screens:?}"));
    // The next attempt is never more than the backoff's cap away.
    assert!(remaining <= Duration::from_secs(5), "{remaining:?}");
    assert!(last.contains("shut"), "the reason shown: {last}");
    let attempt_of = |s: &Screen| match s {
        Screen::Reconnecting { attempt, .. } => Some(*attempt),
        _ => None,
    };
    let server = start_on(&dir, addr, HostConfig::default(), false);
    // The attempt scheduled (or in flight) when the server came back.
    let before = g.game.screen();
    let at_restart = screens
        .iter()
        .chain(std::iter::once(&before))
        .filter_map(attempt_of)
        .max()
        .unwrap_or(1);
    let restarted = Instant::now();
    let mut latest = at_restart;
    let back = loop {
        let r = g.frame().expect("frame");
        latest = latest.max(attempt_of(&g.game.screen()).unwrap_or(0));
        if r.in_game && g.game.net().connections() >= 2 {
            break restarted.elapsed();
        }
        assert!(
            restarted.elapsed() < Duration::from_secs(60),
            "not back in game 60 s after the restart: {:?}",
            g.game.screen()
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    // The server's map did not change, so the client kept it rather than loading it again.
    assert_eq!(g.game.counters.map_loads, 1);
    // Back on the attempt that was due when the server came up, or the one after it (one in
    // flight while the port was still closed may fail): no failed attempts against a running
    // server.
    assert!(
        latest <= at_restart + 1,
        "reconnect attempt {latest} got in, the server was up from attempt {at_restart}"
    );
    eprintln!(
        "back in game {:.2} s after the restart (attempt {latest}; the backoff caps the wait at 5 s)",
        back.as_secs_f64()
    );
    g.game.close();
    server.shutdown();
}

#[test]
fn a_map_the_client_does_not_have_ends_the_session_with_its_name_and_digest() {
    let dir = state_dir("client-live-map");
    let server = start(&dir, HostConfig::default(), false);
    let digest = engine_content::default_map_ref().digest_hex();
    // A local "copy" that is not the server's map.
    let other = dir.join("arena.glb");
    std::fs::create_dir_all(&*dir).unwrap();
    let mut bytes = engine_content::DEFAULT_MAP_GLB.to_vec();
    // The same map with one name changed (a space in the JSON chunk becomes '_'): still valid,
    // a different file.
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let space = bytes[20..20 + json_len]
        .iter()
        .position(|&b| b == b' ')
        .expect("a space in a name");
    bytes[20 + space] = b'_';
    std::fs::write(&other, &bytes).unwrap();
    let mut o = options(&server, "wrong-map");
    o.map = Some(other.clone());
    let mut g = HeadlessGame::connect(o, Backend::Auto, (160, 90)).expect("client");
    let start = Instant::now();
    let reason = loop {
        g.frame().expect("frame");
        if let Screen::Disconnected { reason } = g.game.screen() {
            break reason;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "{:?}",
            g.game.screen()
        );
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(
        reason.contains("arena.glb") && reason.contains(&digest),
        "{reason}"
    );
    assert!(reason.contains(&other.display().to_string()), "{reason}");
    server.shutdown();
}

#[test]
fn client_headless_connect_renders_frames_in_game_and_writes_the_screenshot() {
    let dir = state_dir("client-live-cli");
    let server = start(&dir, HostConfig::default(), false);
    std::fs::create_dir_all(&*dir).unwrap();
    let shot = dir.join("live.png");
    let options = engine_client::app::headless_live::LiveOptions {
        game: options(&server, "cli"),
        size: (256, 144),
        frames: 5,
        screenshot: shot.clone(),
        timeout: Duration::from_secs(30),
        backend: Backend::Auto,
    };
    let report = engine_client::app::headless_live::run(&options).expect("a live headless run");
    assert_eq!(report.frames_in_game, 5);
    assert!(report.entities >= 1 && report.eye.is_some(), "{report:?}");
    let image = image::open(&shot).expect("the screenshot").to_rgba8();
    assert_eq!(image.dimensions(), (256, 144));
    assert!(luma_spread(&image) > 8.0, "the frame is flat");
    // It left cleanly: the server has no player any more.
    let start = Instant::now();
    while server.host().players() > 0 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the player is still in game"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    server.shutdown();
}

/// Over real QUIC through the soak's impairment relay at 100 ms RTT: holding W moves the
/// client's camera on the next command tick (within the first frames after the press), while
/// the server's player only starts moving when the input has crossed the link (≥ 50 ms).
#[test]
fn over_a_100_ms_link_the_camera_moves_before_the_server_hears_of_the_key() {
    use engine_client::app::input::Binding;
    use engine_soak::impair::{self, Impairment};
    use winit::keyboard::KeyCode;
    let dir = state_dir("client-predict-relay");
    let server = start(&dir, HostConfig::default(), false);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let one_way = Duration::from_millis(50);
    let relay = rt
        .block_on(impair::start(
            server.addr(),
            Impairment {
                latency: one_way,
                jitter: Duration::ZERO,
                loss: 0.0,
                seed: 7,
            },
        ))
        .expect("relay");
    let mut opts = options(&server, "predicted");
    opts.server = relay.addr;
    let mut g = HeadlessGame::connect(opts, Backend::Auto, (160, 90)).expect("client");
    g.until_in_game(Duration::from_secs(30)).expect("in game");
    let id = g.game.player().expect("a player");
    let on_server = |server: &engine_server::net::run::RunningServer| {
        server
            .host()
            .world()
            .scene()
            .get(id)
            .and_then(|e| e.physics.as_ref().map(|p| p.position()))
            .expect("the player on the server")
    };
    // Stand until the prediction has its base and the view is still.
    let mut rest = None;
    let settle = Instant::now();
    let mut still = 0;
    while still < 20 {
        let r = g.frame().expect("frame");
        g.renderer.gpu.wait_idle().expect("gpu");
        if r.eye.is_some() && r.eye == rest && g.game.predicting() {
            still += 1;
        } else {
            still = 0;
            rest = r.eye;
        }
        assert!(
            settle.elapsed() < Duration::from_secs(60),
            "never stood still"
        );
    }
    let rest = rest.expect("an eye");
    let server_rest = on_server(&server);
    let sent = g.game.counters.input_frames;
    g.game.input.button(Binding::Key(KeyCode::KeyW), true);
    let pressed = Instant::now();
    g.game.input_changed();
    // Frames, and the steps (the press's own `input_changed`, then each frame) that sent
    // command ticks: the prediction must show a key by the first step that sends it, however
    // fast frames come (a 6 ms frame can come two or three times in one 16.7 ms command tick).
    let mut frames = 0;
    let mut ticked = usize::from(g.game.counters.input_frames > sent);
    let camera = loop {
        let sent = g.game.counters.input_frames;
        let r = g.frame().expect("frame");
        g.renderer.gpu.wait_idle().expect("gpu");
        frames += 1;
        ticked += usize::from(g.game.counters.input_frames > sent);
        if r.eye.is_some_and(|e| e.distance(rest) > 1e-4) {
            break pressed.elapsed();
        }
        assert!(frames < 60, "the camera never moved");
    };
    let moved_on_server_before_camera = on_server(&server).distance(server_rest) > 1e-4;
    let server_moved = loop {
        if on_server(&server).distance(server_rest) > 1e-4 {
            break pressed.elapsed();
        }
        g.frame().expect("frame");
        assert!(
            pressed.elapsed() < Duration::from_secs(30),
            "the server never moved"
        );
    };
    eprintln!(
        "relay 100 ms RTT: camera moved after {:.1} ms ({frames} frames, {ticked} of them \
         sending commands), the server's player after {:.1} ms",
        camera.as_secs_f64() * 1e3,
        server_moved.as_secs_f64() * 1e3
    );
    // With the first command tick after the press, at the latest.
    assert!(
        ticked <= 1,
        "the camera moved only after {frames} frames, {ticked} of them sending commands"
    );
    assert!(
        !moved_on_server_before_camera || camera >= one_way,
        "the camera waited for the server"
    );
    assert!(
        server_moved >= one_way,
        "the server moved before the input could arrive"
    );
    g.game.input.button(Binding::Key(KeyCode::KeyW), false);
    // A shot's cosmetic feedback is immediate too: the muzzle flash and the sound cue come
    // with the next command tick, not after the server's `Fired` a round trip later.
    // Counted as the steps (the press's own `input_changed`, then each frame) that sent
    // command ticks before the cue: it must come with the first, however fast frames come.
    g.game.take_cues();
    let sent = g.game.counters.input_frames;
    g.game.input.action(Action::Fire, true);
    g.game.input_changed();
    let own_shot = |g: &mut HeadlessGame| {
        g.game
            .take_cues()
            .contains(&engine_client::app::game::SoundCue::OwnShot)
    };
    let mut ticked = usize::from(g.game.counters.input_frames > sent);
    let mut frames = 0;
    let mut shown = own_shot(&mut g);
    while !shown {
        let sent = g.game.counters.input_frames;
        g.frame().expect("frame");
        frames += 1;
        ticked += usize::from(g.game.counters.input_frames > sent);
        shown = own_shot(&mut g);
        assert!(frames < 60, "no predicted shot");
    }
    let flashes = g.game.world().expect("the world").effect_counts().1;
    eprintln!(
        "relay 100 ms RTT: own shot shown after {frames} frames, with the first of {ticked} \
         steps that sent commands"
    );
    assert_eq!(
        ticked, 1,
        "the shot showed after {frames} frames and {ticked} steps that sent commands"
    );
    assert!(flashes > 0, "the muzzle flash is lit");
    assert_eq!(g.game.counters.predicted_shots, 1);
    g.game.input.action(Action::Fire, false);
    g.game.close();
    drop(relay);
    server.shutdown();
}

/// `client --spectate` over real QUIC: joins on a spectator slot with no body, follows a bot
/// (its camera behind and above it), cycles to another, and the server counts a spectator and
/// no player.
#[test]
fn a_spectating_client_follows_the_bots_without_a_body() {
    let dir = state_dir("client-live-spectate");
    let config = HostConfig {
        bots: 3,
        ..HostConfig::default()
    };
    let server = start(&dir, config, false);
    let mut opts = options(&server, "watcher");
    opts.spectate = true;
    let mut g =
        engine_client::app::headless_live::HeadlessGame::connect(opts, Backend::Auto, (256, 144))
            .expect("headless client");
    let first = g.until_in_game(Duration::from_secs(30)).unwrap();
    assert!(first.in_game, "{:?}", g.game.screen());
    assert!(g.game.spectating() && g.game.player().is_none());
    // Frames until the bots are in view (the camera has been reported), then follow one.
    let start = Instant::now();
    while g.game.watchable().len() < 3 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the bots never came into view"
        );
        g.frame().unwrap();
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut followed = Vec::new();
    for _ in 0..3 {
        g.game.cycle_follow(true);
        let report = g.frame().unwrap();
        let id = g.game.watch.as_ref().and_then(|w| w.followed()).unwrap();
        let eye = report.eye.unwrap();
        let mut out = Vec::new();
        g.game.net().entities(&mut out);
        let body = out.iter().find(|e| e.id == id).unwrap().position;
        let d = (eye - body).length();
        assert!(
            (3.0..8.0).contains(&d),
            "camera {d} m from the followed body"
        );
        followed.push(id);
    }
    followed.sort();
    followed.dedup();
    assert_eq!(followed.len(), 3, "cycling visits every bot");
    let host = server.host();
    assert_eq!((host.players(), host.spectators()), (0, 1));
    drop(host);
    g.game.close();
    server.shutdown();
}
