//! Seed inputs for every target, built with the real encoders so each seed reaches deep into
//! its target: whole sessions (join, inputs, acks, pings, goodbye), real snapshot datagrams
//! against the harness's baseline, the default config, small glTF maps in both containers.
//! `examples/gen_corpus.rs` writes them to `corpus/<target>/`.

use base64::Engine as _;
use engine_protocol::EntityId;
use engine_protocol::messages::{
    ClientCommand, ClientDatagram, ClientMsg, DespawnReason, DisconnectReason, EntityKind,
    GameEvent, InputFrame, InputPacket, MAX_CLIENT_MESSAGE, MAX_SERVER_MESSAGE, MatchInfo,
    ModelKind, PROTOCOL_VERSION, Pong, ScoreRow, ServerMsg, Welcome, encode_frame,
};
use engine_server::ops::config::default_config_toml;
use engine_sim::command::{Command, Input};
use serde_json::json;

use crate::records::push;
use crate::snapshot::{BASELINE_TICK, codec, encode, world_frame};

/// One named seed of one target.
pub type Seed = (&'static str, Vec<u8>);

fn client_frame(msg: &ClientMsg) -> Vec<u8> {
    let mut out = Vec::new();
    encode_frame(msg, MAX_CLIENT_MESSAGE, &mut out).expect("seed message fits");
    out
}

fn server_frame(msg: &ServerMsg) -> Vec<u8> {
    let mut out = Vec::new();
    encode_frame(msg, MAX_SERVER_MESSAGE, &mut out).expect("seed message fits");
    out
}

fn hello() -> ClientMsg {
    ClientMsg::Hello {
        version: PROTOCOL_VERSION,
        name: "player".into(),
    }
}

fn input(seq: u32, frames: usize) -> ClientDatagram {
    let frame = |i: usize| InputFrame {
        commands: vec![
            ClientCommand::Move {
                forward: 1.0,
                strafe: if i % 2 == 0 { -0.5 } else { 0.5 },
                run: i % 3 == 0,
            },
            ClientCommand::Look {
                yaw: 0.1 * seq as f32,
                pitch: -0.2,
            },
            if seq % 5 == 0 {
                ClientCommand::Jump
            } else {
                ClientCommand::Fire
            },
        ],
        ..Default::default()
    };
    ClientDatagram::Input(InputPacket {
        seq,
        frames: (0..frames).map(frame).collect(),
    })
}

fn datagram(d: &ClientDatagram) -> Vec<u8> {
    d.encode().expect("seed datagram fits")
}

pub fn client_msg() -> Vec<Seed> {
    let mut session = Vec::new();
    push(&mut session, 0, &client_frame(&hello()));
    for seq in 1..=6 {
        push(&mut session, 1, &datagram(&input(seq, 4)));
        push(&mut session, 2, &16u16.to_le_bytes());
    }
    push(&mut session, 1, &datagram(&ClientDatagram::Ack { tick: 3 }));
    push(
        &mut session,
        1,
        &datagram(&ClientDatagram::Ping {
            nonce: 7,
            client_time_us: 1_000_000,
        }),
    );
    push(
        &mut session,
        0,
        &client_frame(&ClientMsg::Bye {
            reason: DisconnectReason::ClientQuit,
        }),
    );

    // The hello cut in the middle of its length prefix and of its body.
    let hello_bytes = client_frame(&hello());
    let mut split = Vec::new();
    push(&mut split, 0, &hello_bytes[..2]);
    push(&mut split, 0, &hello_bytes[2..7]);
    push(&mut split, 0, &hello_bytes[7..]);
    push(&mut split, 1, &datagram(&input(1, 1)));

    let mut old = Vec::new();
    push(
        &mut old,
        0,
        &client_frame(&ClientMsg::Hello {
            version: PROTOCOL_VERSION + 1,
            name: "future".into(),
        }),
    );

    let mut idle = Vec::new();
    push(&mut idle, 0, &client_frame(&hello()));
    push(&mut idle, 2, &20_000u16.to_le_bytes());
    push(&mut idle, 1, &datagram(&input(1, 8)));

    vec![
        ("session", session),
        ("split_hello", split),
        ("version_mismatch", old),
        ("idle", idle),
    ]
}

/// The `Welcome` of the server-side seeds: bounds and tick rate of `snapshot::codec(0)`.
pub fn server_welcome() -> Welcome {
    Welcome {
        version: PROTOCOL_VERSION,
        client: 3,
        player: EntityId::new(0, 0),
        tick_rate: 60,
        snapshot_rate: 30,
        tick: BASELINE_TICK - 10,
        map: "arena.glb".into(),
        map_digest: "00".into(),
        bounds_min: [-64.0, -8.0, -64.0],
        bounds_max: [64.0, 24.0, 64.0],
        max_input_rate: 120,
        movement: engine_sim::movement::params(&engine_sim::world::WorldConfig::default()),
    }
}

pub fn server_msg() -> Vec<Seed> {
    let cfg = codec(0);
    let base = world_frame(BASELINE_TICK, 0.0);
    let next = world_frame(BASELINE_TICK + 2, 0.4);
    let mut game = Vec::new();
    push(
        &mut game,
        0,
        &server_frame(&ServerMsg::Welcome(server_welcome())),
    );
    let mut spawns = Vec::new();
    for (i, e) in base.entities.iter().enumerate() {
        let (kind, model) = match i % 4 {
            0 => (EntityKind::Player, ModelKind::Player),
            1 => (EntityKind::Soldier, ModelKind::Soldier),
            2 => (EntityKind::Projectile, ModelKind::Projectile),
            _ => (EntityKind::Elevator, ModelKind::ElevatorPlatform),
        };
        spawns.extend(server_frame(&ServerMsg::Spawn {
            tick: BASELINE_TICK,
            entity: e.id,
            kind,
            model,
            name: format!("e{i}"),
        }));
    }
    push(&mut game, 0, &spawns);
    for part in encode(&cfg, &base, None) {
        push(&mut game, 1, &part);
    }
    push(&mut game, 2, &33u16.to_le_bytes());
    push(&mut game, 3, &[]);
    for part in encode(&cfg, &next, Some(&base)) {
        push(&mut game, 1, &part);
    }
    let pong = Pong {
        nonce: 1,
        client_time_us: 1_000_000,
        server_tick: BASELINE_TICK,
        since_tick_us: 500,
    };
    push(&mut game, 1, &pong.encode());
    let mut world = Vec::new();
    for msg in [
        ServerMsg::Event {
            tick: BASELINE_TICK + 2,
            event: GameEvent::Damaged {
                target: base.entities[0].id,
                amount: 25.0,
                source: Some(base.entities[1].id),
                health: 75.0,
            },
        },
        ServerMsg::Match {
            tick: BASELINE_TICK + 2,
            info: MatchInfo {
                restart_at: None,
                winner: None,
                frag_limit: 20,
                scores: vec![ScoreRow {
                    entity: base.entities[0].id,
                    frags: 3,
                    deaths: 1,
                }],
            },
        },
        ServerMsg::Notice {
            tick: BASELINE_TICK + 2,
            text: "server shutting down in 5 s: fuzz".into(),
        },
        ServerMsg::Despawn {
            tick: BASELINE_TICK + 3,
            entity: base.entities[2].id,
            reason: DespawnReason::OutOfView,
        },
    ] {
        world.extend(server_frame(&msg));
    }
    push(&mut game, 0, &world);
    push(&mut game, 2, &100u16.to_le_bytes());
    push(
        &mut game,
        0,
        &server_frame(&ServerMsg::Bye {
            reason: DisconnectReason::ServerShutdown,
        }),
    );

    let mut refused = Vec::new();
    push(
        &mut refused,
        0,
        &server_frame(&ServerMsg::Refused {
            reason: DisconnectReason::ServerFull { max_clients: 16 },
        }),
    );
    vec![("game", game), ("refused", refused)]
}

pub fn snapshot() -> Vec<Seed> {
    let mut seeds = Vec::new();
    for (name, select) in [("rate60", 0u8), ("rate7", 1), ("large_map", 2)] {
        let cfg = codec(select);
        let base = world_frame(BASELINE_TICK, 0.0);
        let f1 = world_frame(BASELINE_TICK + 1, 0.3);
        let f2 = world_frame(BASELINE_TICK + 3, 0.9);
        let mut fewer = world_frame(BASELINE_TICK + 4, 1.2);
        fewer.entities.retain(|e| e.id.index % 3 != 0);
        let mut data = vec![select];
        // A delta on the baseline, a delta on that delta, parts of a later one out of order,
        // then a frame where a third of the entities left.
        for part in encode(&cfg, &f1, Some(&base)) {
            push(&mut data, 0, &part);
        }
        for part in encode(&cfg, &f2, Some(&f1)).into_iter().rev() {
            push(&mut data, 0, &part);
        }
        for part in encode(&cfg, &fewer, Some(&f2)) {
            push(&mut data, 0, &part);
        }
        seeds.push((name, data));
    }
    let cfg = codec(0);
    let mut key = vec![0u8];
    for part in encode(&cfg, &world_frame(BASELINE_TICK + 5, 2.0), None) {
        push(&mut key, 0, &part);
    }
    seeds.push(("keyframe", key));
    seeds
}

pub fn sim_input() -> Vec<Seed> {
    let mut play = Vec::new();
    for seq in 1..=24u32 {
        push(&mut play, 0, &datagram(&input(seq, 4)));
        push(&mut play, 1, &datagram(&input(seq * 2, 2)));
        push(&mut play, 2, &16u16.to_le_bytes());
        push(&mut play, 3, &[]);
    }
    let me = EntityId::new(0, 0);
    let raw = vec![
        Input {
            client: 0,
            entity: me,
            command: Command::Move {
                forward: f32::NAN,
                strafe: 3.0,
                run: true,
            },
        },
        Input {
            client: 0,
            entity: me,
            command: Command::Damage {
                amount: 1e30,
                source: None,
            },
        },
        Input {
            client: 1,
            entity: me,
            command: Command::Fire,
        },
        Input {
            client: 0,
            entity: me,
            command: Command::Call { floor: 7 },
        },
        Input {
            client: 0,
            entity: me,
            command: Command::Look {
                yaw: 1e9,
                pitch: -1e9,
            },
        },
    ];
    let mut direct = Vec::new();
    push(
        &mut direct,
        4,
        &postcard::to_allocvec(&raw).expect("inputs serialise"),
    );
    for _ in 0..4 {
        push(&mut direct, 3, &[]);
    }
    vec![("play", play), ("direct", direct)]
}

pub fn server_config() -> Vec<Seed> {
    vec![
        ("default", default_config_toml().into_bytes()),
        (
            "custom",
            b"tick_rate = 30\nsnapshot_rate = 30\nmax_players = 4\nbots = 2\nlog_format = \"json\"\n"
                .to_vec(),
        ),
        ("bad_rate", b"tick_rate = 0\n".to_vec()),
        ("unknown_key", b"[metrics]\nport = \"x\"\n".to_vec()),
    ]
}

/// A floor, a player spawn, a soldier with waypoints, a trigger and a light, as a JSON glTF
/// document and its binary buffer.
fn small_map() -> (serde_json::Value, Vec<u8>) {
    let positions: [[f32; 3]; 4] = [
        [-10.0, 0.0, -10.0],
        [-10.0, 0.0, 10.0],
        [10.0, 0.0, 10.0],
        [10.0, 0.0, -10.0],
    ];
    let indices: [u16; 6] = [0, 1, 2, 0, 2, 3];
    let mut bin: Vec<u8> = positions
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let index_offset = bin.len();
    bin.extend(indices.iter().flat_map(|i| i.to_le_bytes()));
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let doc = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1.0, 0.9, 0.8], "intensity": 40.0, "range": 12.0},
            {"type": "spot", "intensity": 10.0, "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.6}}
        ]}},
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 2, 3, 4, 5]}],
        "nodes": [
            {"name": "floor", "mesh": 0},
            {"name": "spawn", "translation": [1.0, 0.0, 1.0], "extras": {"entity": "player_spawn"}},
            {"name": "soldier", "translation": [-3.0, 0.0, 0.0],
             "extras": {"entity": "soldier_spawn", "waypoints": [[-3.0, 0.0, 0.0], [3.0, 0.0, 0.0]]}},
            {"name": "zone", "translation": [0.0, 1.0, 5.0],
             "extras": {"entity": "trigger", "half_extents": [1.0, 1.0, 1.0]}},
            {"name": "lamp", "translation": [0.0, 4.0, 0.0], "extensions": {"KHR_lights_punctual": {"light": 0}}},
            {"name": "spot", "translation": [2.0, 3.0, 0.0], "rotation": [0.0, 0.0, 0.3826834, 0.9238795],
             "scale": [1.0, 2.0, 1.0], "extensions": {"KHR_lights_punctual": {"light": 1}}}
        ],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [-10.0, 0.0, -10.0], "max": [10.0, 0.0, 10.0]},
            {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": index_offset},
            {"buffer": 0, "byteOffset": index_offset, "byteLength": 12}
        ],
        "buffers": [{"byteLength": bin.len()}]
    });
    (doc, bin)
}

/// The GLB container: header, JSON chunk (space padded), BIN chunk (zero padded).
pub fn glb(json: &serde_json::Value, bin: &[u8]) -> Vec<u8> {
    let mut text = serde_json::to_vec(json).expect("json serialises");
    while text.len() % 4 != 0 {
        text.push(b' ');
    }
    let mut bin = bin.to_vec();
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let total = 12 + 8 + text.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(text.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&text);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

pub fn gltf_map() -> Vec<Seed> {
    let (doc, bin) = small_map();
    let mut embedded = doc.clone();
    embedded["buffers"][0]["uri"] = json!(format!(
        "data:application/octet-stream;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&bin)
    ));
    let mut no_spawn = doc.clone();
    no_spawn["scenes"][0]["nodes"] = json!([0]);
    vec![
        ("small.glb", glb(&doc, &bin)),
        (
            "small.gltf",
            serde_json::to_vec_pretty(&embedded).expect("json serialises"),
        ),
        ("no_spawn.glb", glb(&no_spawn, &bin)),
    ]
}

/// A small image in `format` (8×8, a gradient with a stripe, so every mip level differs).
fn tiny_image(format: image::ImageFormat) -> Vec<u8> {
    let img = image::RgbaImage::from_fn(8, 8, |x, y| {
        image::Rgba([
            (x * 32) as u8,
            (y * 32) as u8,
            if x == y { 255 } else { 40 },
            255,
        ])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    match format {
        image::ImageFormat::Jpeg => image::DynamicImage::ImageRgba8(img)
            .to_rgb8()
            .write_to(&mut out, format),
        _ => img.write_to(&mut out, format),
    }
    .expect("the image encodes");
    out.into_inner()
}

/// A textured quad for the render loader: positions, normals, UVs; a material with a PNG base
/// colour and normal map and a JPEG emissive map in the binary chunk, a sampler, a second
/// alpha-blended double-sided material, and a child node under a rotated, scaled parent.
fn textured_quad() -> (serde_json::Value, Vec<u8>) {
    let positions: [[f32; 3]; 4] = [
        [-1.0, 0.0, -1.0],
        [-1.0, 0.0, 1.0],
        [1.0, 0.0, 1.0],
        [1.0, 0.0, -1.0],
    ];
    let normals = [[0.0f32, 1.0, 0.0]; 4];
    let uvs: [[f32; 2]; 4] = [[0.0, 0.0], [0.0, 2.0], [2.0, 2.0], [2.0, 0.0]];
    let indices: [u16; 6] = [0, 1, 2, 0, 2, 3];
    let mut bin = Vec::new();
    let view = |bin: &mut Vec<u8>, bytes: &[u8]| {
        while bin.len() % 4 != 0 {
            bin.push(0);
        }
        let at = bin.len();
        bin.extend_from_slice(bytes);
        json!({"buffer": 0, "byteOffset": at, "byteLength": bytes.len()})
    };
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let views = vec![
        view(&mut bin, &f32s(positions.as_flattened())),
        view(&mut bin, &f32s(normals.as_flattened())),
        view(&mut bin, &f32s(uvs.as_flattened())),
        view(
            &mut bin,
            &indices
                .iter()
                .flat_map(|i| i.to_le_bytes())
                .collect::<Vec<u8>>(),
        ),
        view(&mut bin, &tiny_image(image::ImageFormat::Png)),
        view(&mut bin, &tiny_image(image::ImageFormat::Jpeg)),
    ];
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [
            {"name": "parent", "rotation": [0.0, 0.3826834, 0.0, 0.9238795], "scale": [2.0, 1.0, 2.0], "children": [1]},
            {"name": "quad", "mesh": 0, "translation": [0.0, 1.0, 0.0]}
        ],
        "meshes": [{"primitives": [
            {"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}, "indices": 3, "material": 0},
            {"attributes": {"POSITION": 0, "TEXCOORD_0": 2}, "indices": 3, "material": 1}
        ]}],
        "materials": [
            {"name": "painted", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "roughnessFactor": 0.4},
             "normalTexture": {"index": 1, "scale": 0.8}, "emissiveTexture": {"index": 2}, "emissiveFactor": [1.0, 0.5, 0.2]},
            {"name": "glass", "alphaMode": "BLEND", "doubleSided": true,
             "pbrMetallicRoughness": {"baseColorFactor": [0.2, 0.4, 0.9, 0.3]}}
        ],
        "textures": [{"source": 0, "sampler": 0}, {"source": 0}, {"source": 1, "sampler": 0}],
        "images": [{"bufferView": 4, "mimeType": "image/png"}, {"bufferView": 5, "mimeType": "image/jpeg"}],
        "samplers": [{"magFilter": 9729, "minFilter": 9987, "wrapS": 33648, "wrapT": 10497}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [-1.0, 0.0, -1.0], "max": [1.0, 0.0, 1.0]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"}
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": bin.len()}]
    });
    (doc, bin)
}

/// The render loader's seeds: the textured quad as GLB and as JSON glTF with everything in
/// data: URIs (an image among them), the small map, and the client's own player model.
pub fn gltf_render() -> Vec<Seed> {
    let (doc, bin) = textured_quad();
    let mut embedded = doc.clone();
    let b64 = |bytes: &[u8]| base64::engine::general_purpose::STANDARD.encode(bytes);
    embedded["buffers"][0]["uri"] = json!(format!(
        "data:application/octet-stream;base64,{}",
        b64(&bin)
    ));
    embedded["images"][1] = json!({"uri": format!("data:image/png;base64,{}", b64(&tiny_image(image::ImageFormat::Png)))});
    let (map, map_bin) = small_map();
    vec![
        ("textured_quad.glb", glb(&doc, &bin)),
        (
            "textured_quad.gltf",
            serde_json::to_vec(&embedded).expect("json serialises"),
        ),
        ("small_map.glb", glb(&map, &map_bin)),
        (
            "player.glb",
            engine_client::scene::BuiltinModel::Player.glb().to_vec(),
        ),
    ]
}

/// A checkpoint of the arena two seconds into a game of two players (the bytes the server's
/// store writes, from its own encoder), and one of another map.
pub fn checkpoint() -> Vec<Seed> {
    use engine_server::ops::checkpoint::encode;
    use engine_sim::world::{World, WorldConfig};
    let map = engine_content::default_map_ref();
    let mut world = World::new(map, WorldConfig::default()).expect("the arena loads");
    for c in 0..2 {
        world.add_player(c);
    }
    for t in 1..=120 {
        world.step(t, &[]);
    }
    let state = world.save_state();
    let arena = encode(120, &map.digest_hex(), &state).expect("the arena's digest is hex");
    let other = encode(121, &"0".repeat(64), &state).expect("a hex digest");
    // The payload alone, behind an odd first byte: the harness wraps it.
    let mut payload = vec![1u8];
    payload.extend(state);
    vec![
        ("arena-120.ckpt", arena),
        ("other-map.ckpt", other),
        ("payload-120", payload),
    ]
}

/// The demo header the `demo` harness puts in front of records it frames itself: an
/// all-seeing viewer's `Welcome` of the arena.
pub fn demo_header() -> Vec<u8> {
    use engine_server::net::host::{Host, HostConfig};
    let map = engine_content::default_map_ref();
    let mut host = Host::new(
        map,
        engine_sim::world::WorldConfig::default(),
        HostConfig::default(),
    )
    .expect("the arena loads");
    let sink = engine_server::replication::demo::MemorySink::default();
    let bytes = sink.bytes();
    host.start_recording(Box::new(sink), "seed", None, "fuzz".into(), 0)
        .expect("recording starts");
    let header = bytes.lock().map(|b| b.clone()).unwrap_or_default();
    header
}

/// Demos the server records: three seconds of two bots on the arena with a keyframe every
/// second (spawns, despawns, events, deltas and keyframes), that demo cut in the middle of a
/// record, and its records' payloads alone for the framing mode (odd first byte).
pub fn demo() -> Vec<Seed> {
    use engine_server::net::host::{Host, HostConfig};
    let map = engine_content::default_map_ref();
    let config = HostConfig {
        bots: 2,
        ..HostConfig::default()
    };
    let mut host =
        Host::new(map, engine_sim::world::WorldConfig::default(), config).expect("the arena loads");
    let sink = engine_server::replication::demo::MemorySink::default();
    let bytes = sink.bytes();
    host.start_recording(Box::new(sink), "seed", None, "fuzz".into(), 60)
        .expect("recording starts");
    for t in 1..=180u32 {
        host.step(std::time::Duration::from_micros(16_667) * t);
    }
    host.stop_recording();
    let whole = bytes.lock().map(|b| b.clone()).unwrap_or_default();
    let parsed = engine_protocol::demo::Demo::parse(&whole).expect("the recording parses");
    let mut framed = vec![1u8];
    for r in parsed.records.iter().take(12) {
        let payload = postcard::to_allocvec(r).expect("a record serialises");
        crate::records::push(&mut framed, 0, &payload);
    }
    let torn = whole[..whole.len() * 2 / 3].to_vec();
    vec![
        ("arena-3s.edemo", whole),
        ("torn.edemo", torn),
        ("records", framed),
    ]
}

/// Every target's seeds, by target name.
pub fn all() -> Vec<(&'static str, Vec<Seed>)> {
    vec![
        ("client_msg", client_msg()),
        ("server_msg", server_msg()),
        ("snapshot", snapshot()),
        ("sim_input", sim_input()),
        ("server_config", server_config()),
        ("gltf_map", gltf_map()),
        ("gltf_render", gltf_render()),
        ("checkpoint", checkpoint()),
        ("demo", demo()),
    ]
}

#[cfg(test)]
mod tests {
    //! The seeds must reach what they were built for, or the fuzzer starts from the surface.

    use std::time::Duration;

    use engine_content::load_map_bytes;
    use engine_netclient::net::{ClientSession, SessionConfig as ClientConfig};
    use engine_protocol::messages::Phase;
    use engine_protocol::snapshot::FrameAssembler;
    use engine_server::net::session::{Session, SessionConfig, SessionEvent};
    use engine_server::ops::config::ServerConfig;

    use super::*;
    use crate::records::Records;

    fn seed(seeds: Vec<Seed>, name: &str) -> Vec<u8> {
        seeds
            .into_iter()
            .find(|(n, _)| *n == name)
            .expect("seed exists")
            .1
    }

    #[test]
    fn every_seed_runs_clean_through_its_target() {
        for (target, seeds) in all() {
            let run: fn(&[u8]) = match target {
                "client_msg" => crate::client_msg::run,
                "server_msg" => crate::server_msg::run,
                "snapshot" => crate::snapshot::run,
                "sim_input" => crate::sim_input::run,
                "server_config" => crate::server_config::run,
                "gltf_map" => crate::gltf_map::run,
                "gltf_render" => crate::gltf_render::run,
                "checkpoint" => crate::checkpoint::run,
                "demo" => crate::demo::run,
                other => panic!("no harness for {other}"),
            };
            for (_, bytes) in seeds {
                run(&bytes);
            }
        }
    }

    #[test]
    fn the_client_session_seed_joins_and_sends_inputs() {
        let data = seed(client_msg(), "session");
        let mut s = Session::new(Duration::ZERO, SessionConfig::default());
        let mut datagrams = 0;
        for r in Records::new(&data) {
            match r.tag {
                0 => s.handle_stream(Duration::ZERO, r.bytes),
                1 => s.handle_datagram(Duration::ZERO, r.bytes),
                _ => {}
            }
            while let Some(e) = s.poll_event() {
                match e {
                    SessionEvent::JoinRequest { .. } => {
                        s.accept(Duration::ZERO, crate::client_msg::welcome())
                    }
                    SessionEvent::Datagram(_) => datagrams += 1,
                    SessionEvent::Closed { .. } => {}
                }
            }
        }
        assert_eq!(datagrams, 8, "six inputs, an ack and a ping are delivered");
        assert!(s.is_closed(), "the closing Bye is read");
    }

    #[test]
    fn the_server_game_seed_applies_snapshots_on_the_client() {
        let data = seed(server_msg(), "game");
        let mut c = ClientSession::new(Duration::ZERO, ClientConfig::default());
        for r in Records::new(&data).take_while(|r| r.tag != 2) {
            match r.tag {
                0 => c.handle_stream(Duration::ZERO, r.bytes),
                _ => c.handle_datagram(Duration::ZERO, r.bytes),
            }
        }
        assert_eq!(c.phase(), Phase::InGame);
        let frame = c.latest_frame().expect("the keyframe completed");
        assert_eq!((frame.tick, frame.entities.len()), (BASELINE_TICK, 24));
    }

    #[test]
    fn snapshot_seeds_complete_every_frame() {
        for (name, data) in snapshot() {
            let cfg = codec(data[0]);
            let mut a = FrameAssembler::new(32);
            for part in encode(&cfg, &world_frame(BASELINE_TICK, 0.0), None) {
                a.push(&cfg, &part).expect("baseline");
            }
            for r in Records::new(&data[1..]) {
                a.push(&cfg, r.bytes)
                    .unwrap_or_else(|e| panic!("{name}: {e}"));
            }
            let want = if name == "keyframe" { 2 } else { 4 };
            assert_eq!(a.stats().frames, want, "{name}");
        }
    }

    #[test]
    fn the_checkpoint_seed_verifies_and_restores_the_arena_world() {
        use engine_server::ops::checkpoint::verify;
        use engine_sim::world::{World, WorldConfig};
        let (tick, digest, payload) = verify(&seed(checkpoint(), "arena-120.ckpt")).unwrap();
        let map = engine_content::default_map_ref();
        assert_eq!((tick, digest), (120, map.digest_hex()));
        let world = World::load_state(map, WorldConfig::default(), &payload).unwrap();
        assert_eq!(world.tick(), 120);
    }

    #[test]
    fn the_demo_seeds_play_and_the_torn_one_keeps_its_prefix() {
        use engine_protocol::demo::Demo;
        let whole = Demo::parse(&seed(demo(), "arena-3s.edemo")).unwrap();
        assert_eq!(whole.damage, None);
        assert!(whole.records.len() >= 80 && whole.keyframes().count() >= 3);
        let torn = Demo::parse(&seed(demo(), "torn.edemo")).unwrap();
        assert!(torn.damage.is_some() && torn.records.len() > 40);
        let mut p = engine_netclient::demo::DemoPlayer::new(torn).unwrap();
        p.seek(f64::from(p.span().1));
        let mut out = Vec::new();
        p.entities(&mut out);
        assert!(out.len() >= 2, "the bots are shown");
        let framed =
            Demo::parse(&crate::demo::wrap_for_test(&seed(demo(), "records")[1..])).unwrap();
        assert_eq!(framed.records.len(), 12);
        assert_eq!(framed.records[..], whole.records[..12]);
    }

    #[test]
    fn render_seeds_load_with_their_textures() {
        for name in ["textured_quad.glb", "textured_quad.gltf"] {
            let scene = engine_client::scene::load_scene_bytes(name, &seed(gltf_render(), name))
                .expect("loads");
            assert_eq!(scene.materials.len(), 2, "{name}");
            assert!(
                scene.textures.len() >= 3,
                "{name}: {} textures",
                scene.textures.len()
            );
            assert!(scene.textures.iter().all(|t| t.mips.len() == 4), "{name}");
            assert_eq!(scene.static_mesh.indices.len(), 12, "{name}");
            crate::gltf_render::check_scene(&scene);
        }
        let player = seed(gltf_render(), "player.glb");
        let scene = engine_client::scene::load_scene_bytes("player.glb", &player).expect("loads");
        assert!(!scene.static_mesh.vertices.is_empty());
    }

    #[test]
    fn config_and_map_seeds_are_valid() {
        let text = String::from_utf8(seed(server_config(), "default")).expect("utf-8");
        let config = ServerConfig::from_toml(&text, "default").expect("parses");
        config.validate().expect("validates");
        for name in ["small.glb", "small.gltf"] {
            let map = load_map_bytes(name, &seed(gltf_map(), name)).expect("loads");
            assert_eq!(map.world.triangle_count(), 2, "{name}");
            assert_eq!(map.entities.len(), 3, "{name}");
            assert_eq!(map.lights.len(), 2, "{name}");
        }
    }
}
