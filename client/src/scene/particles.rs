//! The CPU particle system: bursts (impacts, muzzle sparks) and continuous emitters spawn
//! particles that move under gravity and drag, fade and shrink over their lifetime. Fully
//! deterministic: time is passed in (`update(dt)`) and randomness is a seeded xorshift, so the
//! same calls give the same particles. The particles pass draws [`ParticleInstance`]s.

use glam::Vec3;

/// One particle as the GPU draws it: a camera-facing quad (instance data, 48 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ParticleInstance {
    /// World position of the quad centre.
    pub position: [f32; 3],
    /// Half the quad's edge, metres.
    pub size: f32,
    /// Linear RGB (HDR: may exceed 1) and alpha.
    pub color: [f32; 4],
    /// 0 = additive (sparks, glow), 1 = alpha blended (smoke); values between mix the two.
    pub blend: f32,
    pub _pad: [f32; 3],
}

impl ParticleInstance {
    /// Shader locations 0 (position + size), 1 (colour) and 2 (blend), per instance.
    pub const ATTRIBUTES: [wgpu::VertexAttribute; 3] =
        wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x4, 2 => Float32];

    pub fn layout() -> wgpu::VertexBufferLayout<'static> {
        wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Self>() as wgpu::BufferAddress,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &Self::ATTRIBUTES,
        }
    }
}

/// How a kind of particle looks and moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParticleDesc {
    /// Initial speed range, m/s.
    pub speed: (f32, f32),
    /// Half-angle (radians) of the cone around the emit direction.
    pub spread: f32,
    /// Lifetime range, seconds.
    pub lifetime: (f32, f32),
    /// Acceleration, m/s² (gravity).
    pub acceleration: Vec3,
    /// Linear drag per second (velocity *= exp(-drag·dt)).
    pub drag: f32,
    pub size_start: f32,
    pub size_end: f32,
    /// Linear RGBA at birth and death (interpolated).
    pub color_start: [f32; 4],
    pub color_end: [f32; 4],
    /// Additive (light-emitting) rather than alpha blended.
    pub additive: bool,
}

impl ParticleDesc {
    /// Sparks and dust where a bullet hits a surface (emit along the surface normal).
    pub const IMPACT: Self = Self {
        speed: (1.5, 5.0),
        spread: 1.1,
        lifetime: (0.25, 0.6),
        acceleration: Vec3::new(0.0, -9.81, 0.0),
        drag: 2.0,
        size_start: 0.05,
        size_end: 0.015,
        color_start: [6.0, 3.6, 1.2, 1.0],
        color_end: [0.6, 0.25, 0.05, 0.0],
        additive: true,
    };

    /// A short cone of bright sparks from a muzzle (emit along the barrel).
    pub const MUZZLE_SPARK: Self = Self {
        speed: (6.0, 14.0),
        spread: 0.25,
        lifetime: (0.05, 0.15),
        acceleration: Vec3::ZERO,
        drag: 6.0,
        size_start: 0.06,
        size_end: 0.02,
        color_start: [8.0, 6.0, 2.5, 1.0],
        color_end: [2.0, 0.8, 0.1, 0.0],
        additive: true,
    };

    /// Slow grey smoke (emit upward).
    pub const SMOKE: Self = Self {
        speed: (0.3, 0.8),
        spread: 0.5,
        lifetime: (1.5, 2.5),
        acceleration: Vec3::new(0.0, 0.4, 0.0),
        drag: 0.8,
        size_start: 0.15,
        size_end: 0.6,
        color_start: [0.35, 0.35, 0.35, 0.5],
        color_end: [0.2, 0.2, 0.2, 0.0],
        additive: false,
    };
}

/// A live particle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particle {
    pub position: Vec3,
    pub velocity: Vec3,
    pub age: f32,
    pub lifetime: f32,
    pub desc: ParticleDesc,
}

impl Particle {
    /// 0 at birth, 1 at death.
    pub fn progress(&self) -> f32 {
        (self.age / self.lifetime).clamp(0.0, 1.0)
    }

    pub fn instance(&self) -> ParticleInstance {
        let t = self.progress();
        let d = &self.desc;
        let lerp = |a: f32, b: f32| a + (b - a) * t;
        ParticleInstance {
            position: self.position.to_array(),
            size: lerp(d.size_start, d.size_end),
            color: std::array::from_fn(|c| lerp(d.color_start[c], d.color_end[c])),
            blend: if d.additive { 0.0 } else { 1.0 },
            _pad: [0.0; 3],
        }
    }
}

/// Handle of a continuous emitter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct EmitterId(u32);

/// A continuous source of particles.
#[derive(Debug, Clone, PartialEq)]
pub struct Emitter {
    pub id: EmitterId,
    pub position: Vec3,
    pub direction: Vec3,
    /// Particles per second.
    pub rate: f32,
    pub desc: ParticleDesc,
    /// Fractional particles owed from previous updates.
    carry: f32,
}

/// Particles and emitters, bounded by a particle budget (new particles beyond it are dropped
/// and counted).
#[derive(Debug, Clone)]
pub struct ParticleSystem {
    particles: Vec<Particle>,
    emitters: Vec<Emitter>,
    max_particles: usize,
    rng: u64,
    next_emitter: u32,
    dropped: u64,
}

impl ParticleSystem {
    /// An empty system holding at most `max_particles`, its randomness seeded by `seed`.
    pub fn new(max_particles: usize, seed: u64) -> Self {
        Self {
            particles: Vec::new(),
            emitters: Vec::new(),
            max_particles,
            // xorshift must not start at 0.
            rng: seed ^ 0x9E37_79B9_7F4A_7C15 | 1,
            next_emitter: 0,
            dropped: 0,
        }
    }

    pub fn particles(&self) -> &[Particle] {
        &self.particles
    }

    pub fn emitters(&self) -> &[Emitter] {
        &self.emitters
    }

    /// Particles not spawned because the budget was full.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    fn next_f32(&mut self) -> f32 {
        let mut x = self.rng;
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        self.rng = x;
        (x >> 40) as f32 / (1u64 << 24) as f32
    }

    fn range(&mut self, (lo, hi): (f32, f32)) -> f32 {
        lo + (hi - lo) * self.next_f32()
    }

    /// A unit vector within `spread` radians of `dir` (uniform in solid angle).
    fn cone(&mut self, dir: Vec3, spread: f32) -> Vec3 {
        let dir = dir.try_normalize().unwrap_or(Vec3::Y);
        let cos_max = spread.clamp(0.0, std::f32::consts::PI).cos();
        let cos_t = 1.0 - self.next_f32() * (1.0 - cos_max);
        let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
        let phi = self.next_f32() * std::f32::consts::TAU;
        let (u, v) = dir.any_orthonormal_pair();
        (dir * cos_t + (u * phi.cos() + v * phi.sin()) * sin_t).normalize()
    }

    fn spawn(&mut self, desc: &ParticleDesc, position: Vec3, direction: Vec3) {
        if self.particles.len() >= self.max_particles {
            self.dropped += 1;
            return;
        }
        let dir = self.cone(direction, desc.spread);
        let speed = self.range(desc.speed);
        let lifetime = self.range(desc.lifetime).max(1e-3);
        self.particles.push(Particle {
            position,
            velocity: dir * speed,
            age: 0.0,
            lifetime,
            desc: *desc,
        });
    }

    /// Spawns `count` particles at once (an impact, a muzzle flash). Non-finite positions or
    /// directions are ignored.
    pub fn burst(&mut self, desc: &ParticleDesc, position: Vec3, direction: Vec3, count: u32) {
        if !position.is_finite() || !direction.is_finite() {
            return;
        }
        for _ in 0..count {
            self.spawn(desc, position, direction);
        }
    }

    /// Adds a continuous emitter of `rate` particles per second.
    pub fn add_emitter(
        &mut self,
        desc: ParticleDesc,
        position: Vec3,
        direction: Vec3,
        rate: f32,
    ) -> EmitterId {
        let id = EmitterId(self.next_emitter);
        self.next_emitter += 1;
        self.emitters.push(Emitter {
            id,
            position,
            direction,
            rate: if rate.is_finite() { rate.max(0.0) } else { 0.0 },
            desc,
            carry: 0.0,
        });
        id
    }

    /// Moves an emitter (e.g. with the entity carrying it). False if it does not exist.
    pub fn move_emitter(&mut self, id: EmitterId, position: Vec3, direction: Vec3) -> bool {
        match self.emitters.iter_mut().find(|e| e.id == id) {
            Some(e) if position.is_finite() && direction.is_finite() => {
                e.position = position;
                e.direction = direction;
                true
            }
            _ => false,
        }
    }

    /// Removes an emitter; its particles live on. False if it did not exist.
    pub fn remove_emitter(&mut self, id: EmitterId) -> bool {
        let before = self.emitters.len();
        self.emitters.retain(|e| e.id != id);
        self.emitters.len() != before
    }

    /// Advances by `dt` seconds: emitters spawn, particles age, move and die. A non-finite or
    /// negative `dt` does nothing.
    pub fn update(&mut self, dt: f32) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        for p in &mut self.particles {
            p.age += dt;
            p.velocity += p.desc.acceleration * dt;
            p.velocity *= (-p.desc.drag * dt).exp();
            p.position += p.velocity * dt;
        }
        self.particles.retain(|p| p.age < p.lifetime);
        for i in 0..self.emitters.len() {
            let owed = self.emitters[i].carry + self.emitters[i].rate * dt;
            let n = owed.floor();
            self.emitters[i].carry = owed - n;
            let (desc, pos, dir) = {
                let e = &self.emitters[i];
                (e.desc, e.position, e.direction)
            };
            for _ in 0..n as u32 {
                self.spawn(&desc, pos, dir);
            }
        }
    }

    /// The GPU instances, sorted back to front from `eye` (needed for alpha-blended smoke;
    /// harmless for additive sparks).
    pub fn instances(&self, eye: Vec3, out: &mut Vec<ParticleInstance>) {
        let start = out.len();
        out.extend(self.particles.iter().map(Particle::instance));
        out[start..].sort_by(|a, b| {
            let da = Vec3::from(a.position).distance_squared(eye);
            let db = Vec3::from(b.position).distance_squared(eye);
            db.total_cmp(&da)
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_calls_same_particles() {
        let run = || {
            let mut s = ParticleSystem::new(1000, 7);
            s.burst(&ParticleDesc::IMPACT, Vec3::ZERO, Vec3::Y, 20);
            s.add_emitter(ParticleDesc::SMOKE, Vec3::X, Vec3::Y, 30.0);
            for _ in 0..20 {
                s.update(1.0 / 60.0);
            }
            s.particles().to_vec()
        };
        let a = run();
        assert_eq!(a, run());
        assert!(!a.is_empty());
    }

    #[test]
    fn particles_fall_age_and_die() {
        let mut s = ParticleSystem::new(100, 1);
        s.burst(&ParticleDesc::IMPACT, Vec3::ZERO, Vec3::Y, 10);
        assert_eq!(s.particles().len(), 10);
        for p in s.particles() {
            // Within the cone around +Y.
            assert!(
                p.velocity.normalize().dot(Vec3::Y) >= ParticleDesc::IMPACT.spread.cos() - 1e-4
            );
        }
        s.update(0.2);
        assert!(s.particles().iter().all(|p| p.velocity.y < 5.0));
        s.update(1.0);
        assert!(s.particles().is_empty(), "lifetimes are at most 0.6 s");
    }

    #[test]
    fn emitter_rate_and_budget() {
        let mut s = ParticleSystem::new(25, 3);
        let id = s.add_emitter(ParticleDesc::SMOKE, Vec3::ZERO, Vec3::Y, 10.0);
        for _ in 0..10 {
            s.update(0.1);
        }
        // 10/s for 1 s, smoke lives ≥ 1.5 s: all alive.
        assert_eq!(s.particles().len(), 10);
        assert_eq!(s.dropped(), 0);
        // 3 s later the first 10 are dead (lifetime ≤ 2.5 s) and 30 were owed: 25 fit.
        s.update(3.0);
        assert_eq!(s.particles().len(), 25);
        assert_eq!(s.dropped(), 5);
        assert!(s.remove_emitter(id));
        assert!(!s.remove_emitter(id));
        s.update(f32::NAN);
        let mut inst = Vec::new();
        s.instances(Vec3::ZERO, &mut inst);
        assert_eq!(inst.len(), s.particles().len());
        let d: Vec<f32> = inst
            .iter()
            .map(|i| Vec3::from(i.position).length())
            .collect();
        assert!(d.windows(2).all(|w| w[0] >= w[1]), "back to front");
    }
}
