//! Pickup: health, ammunition or armour lying on the map. The first living body in its volume
//! that can use it takes it — when several touch it in one tick, the one nearest its centre, then
//! the lowest entity id — and it comes back `respawn_ticks` later. A body that is full (health at
//! its maximum, a full magazine) leaves it for someone else, as in Quake III. Clients are told
//! through the render socket: `Hidden` from the tick it was taken, `Idle` from the tick it is
//! back.

use engine_protocol::EntityId;
use engine_protocol::messages::AnimationKind;
use serde::{Deserialize, Serialize};

use super::{
    Behaviour, Descriptor, Effect, LocalContext, LogicContext, LogicSocket, PickupItem, SceneView,
};
use crate::physics_socket::Body;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PickupLogic {
    pub item: PickupItem,
    pub amount: f32,
    pub respawn_ticks: u64,
    /// First tick it can be taken again (0: there from the start).
    pub available_at: u64,
}

impl PickupLogic {
    pub fn available(&self, tick: u64) -> bool {
        tick >= self.available_at
    }
}

/// Whether `who` (alive) has room for `item`: health or armour below its maximum, a weapon
/// short of a full magazine.
pub fn wants(scene: &dyn SceneView, who: EntityId, item: PickupItem) -> bool {
    let (vitals, weapon) = match scene.logic(who) {
        Some(LogicSocket::Player(p)) => (&p.vitals, p.weapon),
        Some(LogicSocket::Soldier(s)) => (&s.vitals, s.weapon),
        _ => return false,
    };
    if !vitals.alive {
        return false;
    }
    match item {
        PickupItem::Health | PickupItem::Armour => vitals.room_for(item) > 0.0,
        PickupItem::Ammo => matches!(
            weapon.and_then(|w| scene.logic(w)),
            Some(LogicSocket::Weapon(w)) if w.ammo < w.max_ammo
        ),
    }
}

impl Behaviour for PickupLogic {
    const DESCRIPTOR: Descriptor = Descriptor {
        name: "pickup",
        replicated: Some(engine_protocol::messages::EntityKind::Pickup),
        model: Some(engine_protocol::messages::ModelKind::PickupHealth),
        character: false,
        updates: true,
        local: true,
        usable: false,
    };

    fn update_local(&mut self, ctx: &mut LocalContext<'_>) {
        if self.available(ctx.tick)
            && let Some(r) = ctx.render.as_deref_mut()
        {
            r.play(AnimationKind::Idle, self.available_at);
        }
    }

    fn touch(&mut self, _entered: &[EntityId], ctx: &mut LogicContext<'_>) {
        if !self.available(ctx.tick) {
            return;
        }
        let Some(Body::Trigger { inside, centre, .. }) = ctx.physics.as_deref().map(|p| &p.body)
        else {
            return;
        };
        let taker = inside
            .iter()
            .copied()
            .filter(|&who| wants(ctx.scene, who, self.item))
            .filter_map(|who| {
                let d = ctx.scene.physics(who)?.position().distance_squared(*centre);
                Some((d, who))
            })
            .min_by(|a, b| {
                a.0.total_cmp(&b.0)
                    .then(a.1.index.cmp(&b.1.index))
                    .then(a.1.generation.cmp(&b.1.generation))
            });
        let Some((_, target)) = taker else {
            return;
        };
        ctx.effects.push(Effect::Give {
            target,
            item: self.item,
            amount: self.amount,
            pickup: ctx.me,
        });
        self.available_at = ctx.tick + self.respawn_ticks.max(1);
        if let Some(r) = ctx.render.as_deref_mut() {
            r.play(AnimationKind::Hidden, ctx.tick);
        }
    }
}
