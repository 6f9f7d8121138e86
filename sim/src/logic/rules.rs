//! Game rule logic: ends the match at the frag limit or the time limit, announces the result and
//! restarts after a pause.

use engine_protocol::EntityId;
use serde::{Deserialize, Serialize};

use super::{Behaviour, Descriptor, Effect, LogicContext, LogicSocket, Query, Value};
use crate::events::Event;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum MatchState {
    Playing,
    /// Over; restarts at the given tick.
    Over {
        restart_at: u64,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GameRuleLogic {
    pub frag_limit: u32,
    pub time_limit_ticks: u64,
    pub restart_delay_ticks: u64,
    pub started_at: u64,
    pub state: MatchState,
    pub winner: Option<EntityId>,
}

impl GameRuleLogic {
    pub fn new(frag_limit: u32, time_limit_ticks: u64, restart_delay_ticks: u64) -> Self {
        Self {
            frag_limit,
            time_limit_ticks,
            restart_delay_ticks,
            started_at: 0,
            state: MatchState::Playing,
            winner: None,
        }
    }
}

impl Behaviour for GameRuleLogic {
    const DESCRIPTOR: Descriptor = Descriptor {
        name: "game_rule",
        replicated: None,
        model: None,
        character: false,
        updates: true,
        local: false,
        usable: false,
    };

    fn get_value(&self, q: Query, _index: usize) -> Value {
        match q {
            Query::MatchState => Value::Match(self.state),
            Query::Frags => Value::Int(self.frag_limit as i64),
            _ => Value::None,
        }
    }

    fn set_value(&mut self, q: Query, v: Value, _index: usize) -> bool {
        match (q, v.as_f64()) {
            (Query::Frags, Some(f)) if f >= 1.0 && f.is_finite() => {
                self.frag_limit = f as u32;
                true
            }
            _ => false,
        }
    }

    fn update(&mut self, ctx: &mut LogicContext<'_>) {
        match self.state {
            MatchState::Playing => {
                // Leader: most frags, ties to the lowest id (deterministic).
                let mut leader: Option<(u32, EntityId)> = None;
                ctx.scene.each_logic(&mut |id, logic| {
                    if let LogicSocket::Player(p) = logic
                        && leader.is_none_or(|l| p.frags > l.0 || (p.frags == l.0 && id < l.1))
                    {
                        leader = Some((p.frags, id));
                    }
                });
                let frags = leader.map_or(0, |l| l.0);
                let by_frags = frags >= self.frag_limit;
                let by_time = self.time_limit_ticks > 0
                    && ctx.tick >= self.started_at + self.time_limit_ticks;
                if by_frags || by_time {
                    self.winner = leader.filter(|l| l.0 > 0).map(|l| l.1);
                    self.state = MatchState::Over {
                        restart_at: ctx.tick + self.restart_delay_ticks,
                    };
                    ctx.events.push(Event::MatchOver {
                        winner: self.winner,
                        frags,
                    });
                }
            }
            MatchState::Over { restart_at } if ctx.tick >= restart_at => {
                self.state = MatchState::Playing;
                self.started_at = ctx.tick;
                self.winner = None;
                ctx.effects.push(Effect::RestartMatch);
            }
            MatchState::Over { .. } => {}
        }
    }
}
