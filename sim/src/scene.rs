//! The scene database: entities with generational ids, a name, a type, an optional parent and up
//! to three sockets (render, physics, logic).
//!
//! Owns `Scene` and `Entity`. Slots are reused last-freed-first and iteration is in slot order, so
//! the same sequence of spawns and despawns always gives the same ids and the same update order.
//! A stale id (its slot reused) never reaches the new entity.

use engine_protocol::EntityId;
use serde::{Deserialize, Serialize};

use super::logic::{Behaviour, EntityType, LogicSocket, SceneView};
use super::physics_socket::{Body, PhysicsSocket};
use super::render_socket::RenderSocket;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entity {
    pub id: EntityId,
    pub name: String,
    pub kind: EntityType,
    /// Children move with their parent (a weapon in a soldier's hands).
    pub parent: Option<EntityId>,
    pub render: Option<RenderSocket>,
    pub physics: Option<PhysicsSocket>,
    pub logic: Option<LogicSocket>,
}

impl Entity {
    /// An entity of the behaviour's type, named `name`, drawn with its descriptor's model (if
    /// any), without physics or parent.
    pub fn new<B: Behaviour>(id: EntityId, name: impl Into<String>, logic: B) -> Self {
        let logic: LogicSocket = logic.into();
        Self {
            id,
            name: name.into(),
            kind: logic.entity_type(),
            parent: None,
            render: B::DESCRIPTOR.model.map(RenderSocket::new),
            physics: None,
            logic: Some(logic),
        }
    }

    pub fn with_physics(mut self, physics: PhysicsSocket) -> Self {
        self.physics = Some(physics);
        self
    }

    /// Moves with `parent` (a weapon in its holder's hands).
    pub fn with_parent(mut self, parent: EntityId) -> Self {
        self.parent = Some(parent);
        self
    }
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
struct Slot {
    generation: u32,
    entity: Option<Entity>,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    slots: Vec<Slot>,
    free: Vec<u32>,
}

impl Scene {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds an entity built by `make` from its new id; returns the id.
    pub fn spawn(&mut self, make: impl FnOnce(EntityId) -> Entity) -> EntityId {
        let index = match self.free.pop() {
            Some(i) => i,
            None => {
                self.slots.push(Slot::default());
                (self.slots.len() - 1) as u32
            }
        };
        let slot = &mut self.slots[index as usize];
        let id = EntityId::new(index, slot.generation);
        let mut e = make(id);
        e.id = id;
        slot.entity = Some(e);
        id
    }

    /// Removes the entity and its children (recursively). Returns the removed ids, parents first.
    pub fn despawn(&mut self, id: EntityId) -> Vec<EntityId> {
        let mut removed = Vec::new();
        if self.get(id).is_none() {
            return removed;
        }
        let mut queue = vec![id];
        while let Some(next) = queue.pop() {
            queue.extend(self.children_of(next));
            let slot = &mut self.slots[next.index as usize];
            if slot.entity.take().is_some() {
                slot.generation = slot.generation.wrapping_add(1);
                self.free.push(next.index);
                removed.push(next);
            }
        }
        removed
    }

    pub fn get(&self, id: EntityId) -> Option<&Entity> {
        let slot = self.slots.get(id.index as usize)?;
        (slot.generation == id.generation).then_some(())?;
        slot.entity.as_ref()
    }

    pub fn get_mut(&mut self, id: EntityId) -> Option<&mut Entity> {
        let slot = self.slots.get_mut(id.index as usize)?;
        (slot.generation == id.generation).then_some(())?;
        slot.entity.as_mut()
    }

    pub fn contains(&self, id: EntityId) -> bool {
        self.get(id).is_some()
    }

    /// Live entities in slot order.
    pub fn iter(&self) -> impl Iterator<Item = &Entity> {
        self.slots.iter().filter_map(|s| s.entity.as_ref())
    }

    /// The characters (players, soldiers) with their bodies, in slot order (what `CharacterIndex` indexes).
    pub fn characters(&self) -> impl Iterator<Item = (EntityId, &Body)> {
        self.iter().filter_map(|e| match &e.physics {
            Some(p) if e.kind.descriptor().character => Some((e.id, &p.body)),
            _ => None,
        })
    }

    pub fn iter_mut(&mut self) -> impl Iterator<Item = &mut Entity> {
        self.slots.iter_mut().filter_map(|s| s.entity.as_mut())
    }

    /// [`Self::iter_mut`] on the caller's rayon pool: the same entities, each to one task;
    /// what is collected comes back in slot order.
    pub fn par_iter_mut(&mut self) -> impl rayon::iter::ParallelIterator<Item = &mut Entity> {
        use rayon::prelude::*;
        self.slots
            .par_iter_mut()
            .with_min_len(256)
            .filter_map(|s| s.entity.as_mut())
    }

    /// The entities `ids` (in ascending slot order), each mutably and once, in that order (what
    /// a pool can hand out to its threads); `None` for one that is gone or out of order.
    pub fn get_each_mut(&mut self, ids: &[EntityId]) -> Vec<Option<&mut Entity>> {
        let mut out = Vec::with_capacity(ids.len());
        let (mut rest, mut base): (&mut [Slot], usize) = (&mut self.slots, 0);
        for id in ids {
            let i = id.index as usize;
            if i < base || i - base >= rest.len() {
                out.push(None);
                continue;
            }
            let (slot, after) = std::mem::take(&mut rest)[i - base..]
                .split_first_mut()
                .unwrap_or_else(|| unreachable!("checked above"));
            (rest, base) = (after, i + 1);
            out.push(
                (slot.generation == id.generation)
                    .then_some(slot.entity.as_mut())
                    .flatten(),
            );
        }
        out
    }

    /// Ids of live entities in slot order (a snapshot, so the scene can be mutated while walking).
    pub fn ids(&self) -> Vec<EntityId> {
        self.iter().map(|e| e.id).collect()
    }

    pub fn children_of(&self, parent: EntityId) -> Vec<EntityId> {
        self.iter()
            .filter(|e| e.parent == Some(parent))
            .map(|e| e.id)
            .collect()
    }

    pub fn find_by_name(&self, name: &str) -> Option<EntityId> {
        self.iter().find(|e| e.name == name).map(|e| e.id)
    }

    pub fn len(&self) -> usize {
        self.iter().count()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl SceneView for Scene {
    fn logic(&self, id: EntityId) -> Option<&LogicSocket> {
        self.get(id)?.logic.as_ref()
    }

    fn physics(&self, id: EntityId) -> Option<&PhysicsSocket> {
        self.get(id)?.physics.as_ref()
    }

    fn each_logic(&self, f: &mut dyn FnMut(EntityId, &LogicSocket)) {
        for e in self.iter() {
            if let Some(l) = &e.logic {
                f(e.id, l);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bare(kind: EntityType) -> impl FnOnce(EntityId) -> Entity {
        move |id| Entity {
            id,
            name: format!("{kind:?}"),
            kind,
            parent: None,
            render: None,
            physics: None,
            logic: None,
        }
    }

    #[test]
    fn each_of_many_ids_is_handed_out_once() {
        let mut s = Scene::new();
        let ids: Vec<EntityId> = (0..6).map(|_| s.spawn(bare(EntityType::Player))).collect();
        let gone = ids[4];
        s.despawn(gone);
        let stale = EntityId {
            index: ids[2].index,
            generation: ids[2].generation + 1,
        };
        let past = EntityId {
            index: 99,
            generation: 0,
        };
        // In order, a stale generation, a gone entity, one out of order, one past the end.
        let ask = [ids[0], stale, ids[3], gone, ids[1], ids[5], past];
        let got: Vec<Option<EntityId>> = s
            .get_each_mut(&ask)
            .into_iter()
            .map(|e| {
                e.map(|e| {
                    e.name.push('!');
                    e.id
                })
            })
            .collect();
        assert_eq!(
            got,
            vec![
                Some(ids[0]),
                None,
                Some(ids[3]),
                None,
                None,
                Some(ids[5]),
                None
            ]
        );
        let marked: Vec<EntityId> = s
            .iter()
            .filter(|e| e.name.ends_with('!'))
            .map(|e| e.id)
            .collect();
        assert_eq!(marked, vec![ids[0], ids[3], ids[5]]);
    }

    #[test]
    fn stale_ids_do_not_reach_reused_slots() {
        let mut s = Scene::new();
        let a = s.spawn(bare(EntityType::Player));
        assert_eq!(s.despawn(a), vec![a]);
        let b = s.spawn(bare(EntityType::Soldier));
        assert_eq!(a.index, b.index);
        assert_ne!(a, b);
        assert!(s.get(a).is_none());
        assert_eq!(s.get(b).unwrap().kind, EntityType::Soldier);
    }

    #[test]
    fn despawning_a_parent_removes_its_children() {
        let mut s = Scene::new();
        let p = s.spawn(bare(EntityType::Soldier));
        let w = s.spawn(|id| Entity {
            parent: Some(p),
            ..bare(EntityType::Weapon)(id)
        });
        let other = s.spawn(bare(EntityType::Player));
        let removed = s.despawn(p);
        assert_eq!(removed, vec![p, w]);
        assert_eq!(s.ids(), vec![other]);
    }
}
