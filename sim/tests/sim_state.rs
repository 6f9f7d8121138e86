//! The loop as a pure function: identical inputs give bitwise-identical worlds, and a world saved
//! at tick 3000 of a 6000-tick scripted run and restored into a fresh world finishes with the
//! same state hash as the uninterrupted run. Bad saved state is an error, not a panic.

use engine_sim::bots::WanderBot;
use engine_sim::command::Input;
use engine_sim::world::{World, WorldConfig, WorldError};

fn bots(world: &mut World, n: u32) -> Vec<WanderBot> {
    (0..n)
        .map(|c| WanderBot::new(c, world.add_player(c), 1000 + c as u64))
        .collect()
}

fn inputs(bots: &mut [WanderBot]) -> Vec<Input> {
    let mut out = Vec::new();
    for b in bots.iter_mut() {
        b.inputs(&mut out);
    }
    out
}

fn run(world: &mut World, bots: &mut [WanderBot], from: u64, to: u64) {
    for tick in from..=to {
        let i = inputs(bots);
        world.step(tick, &i);
    }
}

#[test]
fn checkpoint_at_3000_restores_to_the_same_state_at_6000() {
    let map = engine_content::default_map_ref();
    let config = WorldConfig::default();
    let mut world = World::new(map, config.clone()).unwrap();
    let mut b = bots(&mut world, 8);
    run(&mut world, &mut b, 1, 3000);
    let checkpoint = world.save_state();
    let bots_at_checkpoint = b.clone();
    run(&mut world, &mut b, 3001, 6000);
    let uninterrupted = world.state_hash();

    let mut restored = World::load_state(map, config.clone(), &checkpoint).unwrap();
    assert_eq!(restored.tick(), 3000);
    let mut b2 = bots_at_checkpoint;
    run(&mut restored, &mut b2, 3001, 6000);
    assert_eq!(
        restored.state_hash(),
        uninterrupted,
        "restored run diverged"
    );
    assert_eq!(restored.save_state(), world.save_state());

    // And the run did something: players moved, shots were fired.
    let stats = world.stats();
    assert!(stats.commands_applied > 8 * 6000, "{stats:?}");
}

#[test]
fn two_identical_runs_are_bitwise_identical() {
    let map = engine_content::default_map_ref();
    let hash = || {
        let mut w = World::new(map, WorldConfig::default()).unwrap();
        let mut b = bots(&mut w, 4);
        run(&mut w, &mut b, 1, 1500);
        w.state_hash()
    };
    assert_eq!(hash(), hash());
}

#[test]
fn corrupt_or_foreign_state_is_rejected() {
    let map = engine_content::default_map_ref();
    let mut w = World::new(map, WorldConfig::default()).unwrap();
    let mut b = bots(&mut w, 2);
    run(&mut w, &mut b, 1, 60);
    let bytes = w.save_state();
    for bad in [&bytes[..bytes.len() / 2], &[0xff; 16][..], &[][..]] {
        assert!(matches!(
            World::load_state(map, WorldConfig::default(), bad),
            Err(WorldError::Decode(_))
        ));
    }
    let mut other = map.clone();
    other.digest[0] ^= 1;
    assert!(matches!(
        World::load_state(&other, WorldConfig::default(), &bytes),
        Err(WorldError::WrongMap { .. })
    ));
}

/// A world reset in place from a saved state (`restore_state`, what the fuzzer does per input)
/// runs exactly as the world it was saved from, however far it had run on its own before, and
/// refuses the state of another map.
#[test]
fn a_world_restored_in_place_runs_as_the_saved_one() {
    let map = engine_content::default_map_ref();
    let mut w = World::new(map, WorldConfig::default()).unwrap();
    let mut b = bots(&mut w, 6);
    run(&mut w, &mut b, 1, 300);
    let saved = w.save_state();
    let bots_then = b.clone();
    run(&mut w, &mut b, 301, 900);
    let want = w.state_hash();
    // Another world of the map, 700 ticks into a different run, with other players.
    let mut other = World::new(map, WorldConfig::default()).unwrap();
    let mut ob = bots(&mut other, 11);
    run(&mut other, &mut ob, 1, 700);
    other.restore_state(&saved).unwrap();
    assert_eq!(other.tick(), 300);
    let mut b2 = bots_then;
    run(&mut other, &mut b2, 301, 900);
    assert_eq!(other.state_hash(), want, "the restored world diverged");

    let mut foreign = map.clone();
    foreign.digest[0] ^= 1;
    let mut f = World::new(&foreign, WorldConfig::default()).unwrap();
    assert!(matches!(
        f.restore_state(&saved),
        Err(WorldError::WrongMap { .. })
    ));
    assert!(matches!(
        other.restore_state(&saved[..saved.len() / 2]),
        Err(WorldError::Decode(_))
    ));
}
