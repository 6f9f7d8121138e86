//! The physics module's per-tick update over everything that moves: movers first (carrying and
//! pushing characters), then characters against the world, the movers and each other.
//!
//! Owns `PhysicsWorld`: the static octree built from a map, the movers, the characters and the
//! broadphase that finds which characters can touch. Deterministic: characters are updated in id
//! order and every query result is ordered. No clock: `dt` is passed in.

use engine_content::{EntityKind, MapData};
use glam::{DQuat, DVec3};
use thiserror::Error;

use super::broadphase::Broadphase;
use super::character::{CharacterConfig, CharacterState, MoveError, move_character};
use super::movers::{MovableBody, push_mover};
use super::octree::{OctreeConfig, OctreeError, PhysicsOctree};
use super::scene::{BodyObstacle, BodyShape, CollisionScene, MoverShape, QueryScratch};
use super::triangle::Triangle;

#[derive(Debug, Error)]
pub enum WorldError {
    #[error("map {map}: {source}")]
    Octree { map: String, source: OctreeError },
    #[error("map {map}: elevator '{name}' has no mesh (expected a platform mesh on the node)")]
    MoverWithoutMesh { map: String, name: String },
}

/// A character body in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Character {
    pub id: u32,
    pub config: CharacterConfig,
    pub state: CharacterState,
}

/// What one physics update did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PhysicsReport {
    /// `(mover id, character id)` for every character a mover squeezed this tick.
    pub crushed: Vec<(u32, u32)>,
    /// Movers that could not complete their motion.
    pub blocked_movers: Vec<u32>,
    /// Characters whose move was rejected (non-finite state), with the reason.
    pub rejected: Vec<(u32, MoveError)>,
    /// Total slide contacts.
    pub contacts: u32,
}

#[derive(Debug)]
pub struct PhysicsWorld {
    pub octree: PhysicsOctree,
    pub movers: Vec<MoverShape>,
    pub characters: Vec<Character>,
    pub gravity: f64,
    broadphase: Broadphase,
    scratch: QueryScratch,
    spheres: Vec<(DVec3, f64)>,
    neighbours: Vec<u32>,
    obstacles: Vec<BodyObstacle>,
    carried: Vec<MovableBody>,
}

impl PhysicsWorld {
    pub fn new(octree: PhysicsOctree) -> Self {
        Self {
            octree,
            movers: Vec::new(),
            characters: Vec::new(),
            gravity: 9.81,
            broadphase: Broadphase::new(),
            scratch: QueryScratch::default(),
            spheres: Vec::new(),
            neighbours: Vec::new(),
            obstacles: Vec::new(),
            carried: Vec::new(),
        }
    }

    /// The map's static world in an octree, and one mover per elevator marker (ids from 0).
    pub fn from_map(map: &MapData, config: OctreeConfig) -> Result<Self, WorldError> {
        let octree = PhysicsOctree::build(&map.world.positions, &map.world.indices, config)
            .map_err(|source| WorldError::Octree {
                map: map.source.clone(),
                source,
            })?;
        let mut world = Self::new(octree);
        for e in &map.entities {
            if let EntityKind::Elevator { .. } = e.kind {
                let mesh = e
                    .mesh
                    .as_ref()
                    .ok_or_else(|| WorldError::MoverWithoutMesh {
                        map: map.source.clone(),
                        name: e.name.clone(),
                    })?;
                let rot = DQuat::from_array(e.transform.rotation.map(f64::from));
                let scale = DVec3::from(e.transform.scale.map(f64::from));
                let tris = mesh
                    .indices
                    .iter()
                    .map(|t| {
                        let [a, b, c] = t.map(|i| {
                            rot * (DVec3::from(mesh.positions[i as usize].map(f64::from)) * scale)
                        });
                        Triangle::new(a, b, c)
                    })
                    .collect();
                let id = world.movers.len() as u32;
                let offset = DVec3::from(e.transform.translation.map(f64::from));
                world.movers.push(MoverShape::new(id, tris, offset));
            }
        }
        Ok(world)
    }

    /// Adds a character standing with its feet at `feet`; returns its index.
    pub fn add_character(&mut self, id: u32, feet: DVec3, config: CharacterConfig) -> usize {
        let centre = feet + DVec3::new(0.0, config.radii.y * (1.0 + config.skin) + 1e-3, 0.0);
        self.characters.push(Character {
            id,
            config,
            state: CharacterState::new(centre),
        });
        self.characters.sort_by_key(|c| c.id);
        self.characters.iter().position(|c| c.id == id).unwrap_or(0)
    }

    /// One physics update of `dt` seconds.
    pub fn step(&mut self, dt: f64) -> PhysicsReport {
        let mut report = PhysicsReport::default();
        // Movers, carrying and pushing characters.
        let skin = self.characters.first().map_or(1e-3, |c| c.config.skin);
        for m in 0..self.movers.len() {
            let disp = self.movers[m].velocity * dt;
            if disp == DVec3::ZERO || !disp.is_finite() {
                continue;
            }
            self.carried.clear();
            self.carried
                .extend(self.characters.iter().map(|c| MovableBody {
                    id: c.id,
                    radii: c.config.radii,
                    state: c.state,
                }));
            let step = push_mover(
                &self.octree,
                &mut self.movers,
                m,
                disp,
                &mut self.carried,
                skin,
                &mut self.scratch,
            );
            for (c, b) in self.characters.iter_mut().zip(&self.carried) {
                c.state.position = b.state.position;
            }
            let id = self.movers[m].id;
            if step.blocked {
                report.blocked_movers.push(id);
            }
            report.crushed.extend(step.crushed.iter().map(|&c| (id, c)));
        }

        // Characters, against the world, the movers and their broadphase neighbours.
        self.spheres.clear();
        self.spheres.extend(self.characters.iter().map(|c| {
            let reach = c.config.radii.max_element() + c.state.velocity.length() * dt;
            (c.state.position, reach)
        }));
        self.broadphase.build(&self.spheres, 2.0);
        for i in 0..self.characters.len() {
            let (centre, reach) = self.spheres[i];
            self.broadphase
                .query_sphere(centre, reach, &mut self.neighbours);
            self.obstacles.clear();
            for &j in &self.neighbours {
                if j as usize != i {
                    let o = &self.characters[j as usize];
                    self.obstacles.push(BodyObstacle {
                        id: o.id,
                        shape: BodyShape::Ellipsoid {
                            radii: o.config.radii,
                        },
                        centre: o.state.position,
                    });
                }
            }
            let c = &mut self.characters[i];
            let scene = CollisionScene {
                world: &self.octree,
                movers: &self.movers,
                bodies: &self.obstacles,
                ignore_body: Some(c.id),
                ignore_mover: None,
            };
            match move_character(
                &scene,
                &c.config,
                &mut c.state,
                dt,
                self.gravity,
                &mut self.scratch,
            ) {
                Ok(r) => report.contacts += r.contacts,
                Err(e) => report.rejected.push((c.id, e)),
            }
        }
        report
    }
}
