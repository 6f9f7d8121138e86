//! Moving world entities (an elevator platform): carrying riders, pushing bodies in the way, and
//! stopping instead of squeezing anyone into geometry.
//!
//! Owns `push_mover`. Order of work: find the bodies the motion affects (riders standing on the
//! mover, and bodies its swept box would run into), sweep each one along the motion against
//! everything else, move the mover and all of them by the smallest fraction any of them can take,
//! and report the bodies that limited it as crushed. Invariant: afterwards no body overlaps the
//! mover or the world more than it did before.

use glam::DVec3;

use super::character::CharacterState;
use super::collision::CollisionResult;
use super::collision_scene::{CollisionScene, MoverShape, Obstacle, QueryScratch};
use super::volumes::Aabb;

/// A body the mover may carry or push.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MovableBody {
    pub id: u32,
    pub radii: DVec3,
    pub state: CharacterState,
}

/// Outcome of one mover step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MoverStep {
    /// Fraction of the requested displacement actually applied.
    pub fraction: f64,
    /// The mover was stopped short by a body that could not move.
    pub blocked: bool,
    /// Bodies squeezed between the mover and something else (ids, ascending).
    pub crushed: Vec<u32>,
    /// For each crushed body, the contact that stopped it (`crushed` set, `t` the fraction of
    /// the motion it could take).
    pub crush_contacts: Vec<(u32, CollisionResult)>,
    /// Bodies that moved with the mover (ids, ascending).
    pub carried: Vec<u32>,
}

/// Moves mover `index` of `movers` by `disp`, carrying and pushing `bodies`.
pub fn push_mover(
    world: &super::octree::PhysicsOctree,
    movers: &mut [MoverShape],
    index: usize,
    disp: DVec3,
    bodies: &mut [MovableBody],
    skin: f64,
    scratch: &mut QueryScratch,
) -> MoverStep {
    let mut step = MoverStep {
        fraction: 1.0,
        ..Default::default()
    };
    if !disp.is_finite() || disp == DVec3::ZERO {
        step.fraction = 0.0;
        return step;
    }
    let id = movers[index].id;
    let before = movers[index].world_bounds();
    let margin = DVec3::splat(0.05);
    let swept = Aabb::new(
        before.min.min(before.min + disp) - margin,
        before.max.max(before.max + disp) + margin,
    );

    // Which bodies move with it.
    let mut affected: Vec<usize> = Vec::new();
    for (i, b) in bodies.iter().enumerate() {
        let rider = b.state.ground == Some(Obstacle::Mover(id));
        let boxed = Aabb::new(b.state.position - b.radii, b.state.position + b.radii);
        if !rider && !boxed.overlaps(&swept) {
            continue;
        }
        let pushed = rider || {
            // Relative motion: the body sweeping by −disp against this mover alone.
            let only = std::slice::from_ref(&movers[index]);
            let scene = CollisionScene {
                world,
                movers: only,
                bodies: &[],
                ignore_body: None,
                ignore_mover: None,
            };
            scene
                .sweep(b.state.position, b.radii, -disp, scratch)
                .is_some_and(|c| matches!(c.obstacle, Obstacle::Mover(_)))
        };
        if pushed {
            affected.push(i);
        }
    }

    // How far each can go along disp against the world and the other movers.
    let mut limits: Vec<(usize, f64, Option<CollisionResult>)> = Vec::with_capacity(affected.len());
    for &i in &affected {
        let b = &bodies[i];
        let scene = CollisionScene {
            world,
            movers,
            bodies: &[],
            ignore_body: Some(b.id),
            ignore_mover: Some(id),
        };
        let contact = scene.sweep(b.state.position, b.radii, disp, scratch);
        let f = match contact {
            None => 1.0,
            Some(c) if c.hit.embedded => 0.0,
            Some(c) => {
                let approach = -(disp / b.radii).dot(c.hit.normal_e);
                if approach > 0.0 {
                    (c.hit.t - skin / approach).max(0.0)
                } else {
                    c.hit.t
                }
            }
        };
        let result = contact.map(|c| {
            let mut r = CollisionResult::new(b.state.position, disp);
            r.occurred = true;
            r.t = f;
            r.normal = c.hit.normal;
            r.point = b.state.position + c.hit.point;
            r.feature = Some(c.hit.feature);
            r.crushed = true;
            r.depth = if c.hit.embedded { c.hit.depth } else { 0.0 };
            for axis in 0..3 {
                r.bounded[axis] = c.hit.normal[axis].abs() > 0.5;
            }
            r
        });
        limits.push((i, f, result));
        step.fraction = step.fraction.min(f);
    }
    let fraction = step.fraction;
    step.blocked = fraction < 1.0;
    for &(i, f, result) in &limits {
        if f < 1.0 && f <= fraction + 1e-12 {
            step.crushed.push(bodies[i].id);
            if let Some(r) = result {
                step.crush_contacts.push((bodies[i].id, r));
            }
        }
        bodies[i].state.position += disp * fraction;
        step.carried.push(bodies[i].id);
    }
    movers[index].offset += disp * fraction;
    step.crushed.sort_unstable();
    step.crush_contacts.sort_by_key(|c| c.0);
    step.carried.sort_unstable();
    step
}
