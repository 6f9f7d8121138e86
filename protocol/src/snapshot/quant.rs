//! Quantisation of replicated entity state: the grid both sides agree on. Positions are cells of
//! 1/256 m inside the map bounds (padded), headings are 1/8192 of a turn, general rotations use
//! the smallest-three quaternion with 12 bits per component, velocities are multiples of one
//! position cell per 1/60 s. Everything the codec compares or predicts is done on these
//! integers, so the server's record of what a client holds and the client's decoded state are
//! bit-identical.

use glam::{Quat, Vec3};

use super::EntityState;

/// Position cell: 1/256 m, so the rounding error is at most 1.95 mm per axis.
pub const POSITION_STEP: f32 = 1.0 / 256.0;
/// Bounds are padded by this much on every side (bodies jumping above the roof, falling below
/// the floor); positions beyond are clamped to the edge.
pub const BOUNDS_MARGIN: f32 = 16.0;
/// Most bits an axis may use (a 64 km map); larger bounds are rejected.
pub const MAX_AXIS_BITS: u32 = 24;
/// Heading resolution: 13 bits per turn (0.044° per step, error ≤ 0.022°).
pub const YAW_BITS: u32 = 13;
/// Smallest-three component resolution (error ≤ 0.035° on the rotation).
pub const ROT_BITS: u32 = 12;
/// Velocity unit: one position cell per 1/60 s (0.234 m/s).
pub const VELOCITY_STEP: f32 = POSITION_STEP * 60.0;
/// Velocity components are clamped to ± this many units (≈ 7.7 km/s).
pub const MAX_VELOCITY_UNITS: i32 = 1 << 15;
/// Animation indices must fit this many bits.
pub const ANIMATION_BITS: u32 = 4;

const YAW_STEPS: u32 = 1 << YAW_BITS;
const ROT_MAX: u32 = (1 << ROT_BITS) - 1;
const ROT_RANGE: f32 = std::f32::consts::FRAC_1_SQRT_2;

/// Rounds half away from zero, like `f32::round`, without the libm call (`as` saturates and
/// maps NaN to 0; callers clamp afterwards).
#[inline]
fn round_i64(x: f32) -> i64 {
    if x >= 0.0 {
        (x + 0.5) as i64
    } else {
        -((-x + 0.5) as i64)
    }
}

/// `atan(x)` for |x| ≤ 1, Abramowitz & Stegun 4.4.49 (error ≤ 1e-5 rad): far below the heading
/// grid's half step (3.8e-4 rad), so headings quantise as with the exact function except within
/// 1e-5 of a rounding boundary, and dequantised headings always re-quantise to themselves.
#[inline]
fn atan_unit(x: f32) -> f32 {
    let x2 = x * x;
    x * (0.999_866 + x2 * (-0.330_299_5 + x2 * (0.180_141 + x2 * (-0.085_133 + x2 * 0.020_835_1))))
}

#[inline]
fn fast_atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    if x == 0.0 && y == 0.0 {
        return 0.0;
    }
    if x.abs() >= y.abs() {
        let a = atan_unit(y / x);
        if x >= 0.0 {
            a
        } else if y >= 0.0 {
            a + PI
        } else {
            a - PI
        }
    } else {
        let a = atan_unit(x / y);
        if y >= 0.0 {
            FRAC_PI_2 - a
        } else {
            -FRAC_PI_2 - a
        }
    }
}

/// Quantised rotation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum QRot {
    /// Pure rotation about +Y, in 1/8192 turns.
    Yaw(u16),
    /// Smallest three: index of the dropped (largest, made positive) component, then the other
    /// three in x, y, z, w order.
    General { largest: u8, rest: [u16; 3] },
}

impl Default for QRot {
    fn default() -> Self {
        QRot::Yaw(0)
    }
}

/// One entity's state on the grid.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct QState {
    pub position: [u32; 3],
    pub rotation: QRot,
    pub velocity: [i32; 3],
    pub animation: u8,
    pub animation_start: u32,
}

/// Invalid codec settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("map bounds are not finite or empty: min {min:?}, max {max:?}")]
    BadBounds { min: Vec3, max: Vec3 },
    #[error("map extent {extent} m on an axis needs more than {MAX_AXIS_BITS} bits per position")]
    TooLarge { extent: f32 },
    #[error("tick rate {0} is outside 1..=1000")]
    BadTickRate(u32),
}

/// Quantisation and prediction settings both sides derive from the map bounds and the tick rate
/// (the server announces both in its welcome message).
#[derive(Debug, Clone, PartialEq)]
pub struct CodecConfig {
    min: Vec3,
    axis_bits: [u32; 3],
    axis_max: [u32; 3],
    tick_rate: u32,
    /// `60 / tick_rate` when exact: cells one velocity unit moves in one tick.
    cells_per_unit_tick: Option<i64>,
}

impl CodecConfig {
    /// Settings for a map with these bounds. Never panics: bad bounds fall back to a ±1 km cube
    /// and a bad tick rate to 60 Hz (use [`CodecConfig::try_new`] to get the error instead).
    pub fn new(bounds_min: Vec3, bounds_max: Vec3, tick_rate: u32) -> Self {
        Self::try_new(bounds_min, bounds_max, tick_rate).unwrap_or_else(|_| {
            let rate = if (1..=1000).contains(&tick_rate) {
                tick_rate
            } else {
                60
            };
            Self::try_new(Vec3::splat(-1000.0), Vec3::splat(1000.0), rate)
                .expect("the fallback settings are valid")
        })
    }

    pub fn try_new(
        bounds_min: Vec3,
        bounds_max: Vec3,
        tick_rate: u32,
    ) -> Result<Self, ConfigError> {
        if !(1..=1000).contains(&tick_rate) {
            return Err(ConfigError::BadTickRate(tick_rate));
        }
        if !bounds_min.is_finite() || !bounds_max.is_finite() || bounds_min.cmpgt(bounds_max).any()
        {
            return Err(ConfigError::BadBounds {
                min: bounds_min,
                max: bounds_max,
            });
        }
        let min = bounds_min - Vec3::splat(BOUNDS_MARGIN);
        let extent = bounds_max - bounds_min + Vec3::splat(2.0 * BOUNDS_MARGIN);
        let mut axis_bits = [0; 3];
        let mut axis_max = [0; 3];
        for axis in 0..3 {
            // Grid steps across the axis; checked as a float first, because finite bounds far
            // apart overflow the extent to infinity (found by fuzzing a peer's `Welcome`).
            let steps = (f64::from(extent[axis]) / f64::from(POSITION_STEP)).ceil();
            if !steps.is_finite() || steps >= f64::from(1u32 << MAX_AXIS_BITS) {
                return Err(ConfigError::TooLarge {
                    extent: extent[axis],
                });
            }
            let bits = 64 - (steps as u64).leading_zeros();
            axis_bits[axis] = bits.max(1);
            axis_max[axis] = ((1u64 << axis_bits[axis]) - 1) as u32;
        }
        Ok(Self {
            min,
            axis_bits,
            axis_max,
            tick_rate,
            cells_per_unit_tick: (60 % tick_rate == 0).then(|| i64::from(60 / tick_rate)),
        })
    }

    pub fn tick_rate(&self) -> u32 {
        self.tick_rate
    }

    /// Bits per position axis (x, y, z).
    pub fn axis_bits(&self) -> [u32; 3] {
        self.axis_bits
    }

    pub(crate) fn axis_max(&self) -> [u32; 3] {
        self.axis_max
    }

    /// The state exactly as a client decodes it.
    pub fn quantize(&self, s: &EntityState) -> EntityState {
        let q = self.to_grid(s);
        self.from_grid(s.id, &q)
    }

    /// Puts a state on the grid. Non-finite values become the bounds' minimum corner (position),
    /// the identity (rotation) or zero (velocity); they never reach the wire.
    #[inline]
    pub fn to_grid(&self, s: &EntityState) -> QState {
        let mut position = [0; 3];
        for (axis, cell) in position.iter_mut().enumerate() {
            let p = s.position[axis];
            let c = if p.is_finite() {
                round_i64((p - self.min[axis]) * (1.0 / POSITION_STEP))
            } else {
                0
            };
            *cell = c.clamp(0, i64::from(self.axis_max[axis])) as u32;
        }
        let mut velocity = [0; 3];
        for (axis, v) in velocity.iter_mut().enumerate() {
            let x = s.velocity[axis];
            let units = if x.is_finite() {
                round_i64(x * (1.0 / VELOCITY_STEP))
            } else {
                0
            };
            let max = i64::from(MAX_VELOCITY_UNITS);
            *v = units.clamp(-max, max) as i32;
        }
        QState {
            position,
            rotation: quantize_rotation(s.rotation),
            velocity,
            animation: s.animation.min((1 << ANIMATION_BITS) - 1),
            animation_start: s.animation_start,
        }
    }

    /// The world-space state a grid state stands for.
    pub fn from_grid(&self, id: crate::EntityId, q: &QState) -> EntityState {
        let position = Vec3::new(
            self.min.x + q.position[0] as f32 * POSITION_STEP,
            self.min.y + q.position[1] as f32 * POSITION_STEP,
            self.min.z + q.position[2] as f32 * POSITION_STEP,
        );
        let velocity = Vec3::new(
            q.velocity[0] as f32 * VELOCITY_STEP,
            q.velocity[1] as f32 * VELOCITY_STEP,
            q.velocity[2] as f32 * VELOCITY_STEP,
        );
        EntityState {
            id,
            position,
            rotation: dequantize_rotation(q.rotation),
            velocity,
            animation: q.animation,
            animation_start: q.animation_start,
        }
    }

    /// Where dead reckoning puts a grid position `ticks` after a state with velocity `velocity`.
    /// Integer arithmetic, identical on both sides.
    #[inline]
    pub(crate) fn predict(&self, position: [u32; 3], velocity: [i32; 3], ticks: u32) -> [i64; 3] {
        let mut out = [0; 3];
        let rate = i64::from(self.tick_rate);
        let scale = 60 * i64::from(ticks);
        // Tick rates dividing 60 (60, 30, 20, …) need no division.
        let exact = match self.cells_per_unit_tick {
            Some(k) => Some(k * i64::from(ticks)),
            None => (scale % rate == 0).then(|| scale / rate),
        };
        for axis in 0..3 {
            let step = match exact {
                Some(k) => i64::from(velocity[axis]) * k,
                None => {
                    let num = i64::from(velocity[axis]) * scale;
                    // Round half away from zero.
                    if num >= 0 {
                        (num + rate / 2) / rate
                    } else {
                        -((-num + rate / 2) / rate)
                    }
                }
            };
            out[axis] = (i64::from(position[axis]) + step).clamp(0, i64::from(self.axis_max[axis]));
        }
        out
    }
}

/// Puts a rotation on the grid; a pure heading (rotation about +Y) takes the short form.
#[inline]
pub fn quantize_rotation(rotation: Quat) -> QRot {
    let length_squared = rotation.length_squared();
    let r = if rotation.is_finite() && length_squared > 1e-12 {
        if (length_squared - 1.0).abs() > 1e-6 {
            rotation.normalize()
        } else {
            rotation
        }
    } else {
        Quat::IDENTITY
    };
    if r.x.abs() <= 1e-5 && r.z.abs() <= 1e-5 {
        let turns = 2.0 * fast_atan2(r.y, r.w) * (1.0 / std::f32::consts::TAU);
        let steps = round_i64(turns * YAW_STEPS as f32);
        return QRot::Yaw(steps.rem_euclid(i64::from(YAW_STEPS)) as u16);
    }
    let c = r.to_array();
    let mut largest = 0;
    for i in 1..4 {
        if c[i].abs() > c[largest].abs() {
            largest = i;
        }
    }
    let sign = if c[largest] < 0.0 { -1.0 } else { 1.0 };
    let mut rest = [0u16; 3];
    let mut k = 0;
    for (i, &value) in c.iter().enumerate() {
        if i == largest {
            continue;
        }
        let unit = ((value * sign) / ROT_RANGE).clamp(-1.0, 1.0);
        rest[k] = round_i64((unit + 1.0) * 0.5 * ROT_MAX as f32) as u16;
        k += 1;
    }
    QRot::General {
        largest: largest as u8,
        rest,
    }
}

/// The rotation a grid rotation stands for (unit length).
pub fn dequantize_rotation(q: QRot) -> Quat {
    match q {
        QRot::Yaw(steps) => {
            let angle =
                f32::from(steps % YAW_STEPS as u16) * std::f32::consts::TAU / YAW_STEPS as f32;
            Quat::from_rotation_y(angle)
        }
        QRot::General { largest, rest } => {
            let largest = usize::from(largest.min(3));
            let mut c = [0.0f32; 4];
            let mut k = 0;
            let mut sum = 0.0;
            for (i, slot) in c.iter_mut().enumerate() {
                if i == largest {
                    continue;
                }
                let unit = f32::from(rest[k].min(ROT_MAX as u16)) / ROT_MAX as f32 * 2.0 - 1.0;
                *slot = unit * ROT_RANGE;
                sum += *slot * *slot;
                k += 1;
            }
            c[largest] = (1.0 - sum).max(0.0).sqrt();
            let q = Quat::from_array(c);
            if q.length_squared() > 1e-12 {
                q.normalize()
            } else {
                Quat::IDENTITY
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EntityId;

    fn state(position: Vec3, rotation: Quat, velocity: Vec3) -> EntityState {
        EntityState {
            id: EntityId::new(1, 0),
            position,
            rotation,
            velocity,
            animation: 2,
            animation_start: 77,
        }
    }

    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f32 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 40) as f32 / (1u64 << 24) as f32
        }
    }

    #[test]
    fn position_error_is_within_two_millimetres_and_grid_is_stable() {
        let cfg = CodecConfig::new(
            Vec3::new(-40.0, -0.5, -40.0),
            Vec3::new(40.0, 11.5, 40.0),
            60,
        );
        assert_eq!(cfg.axis_bits(), [15, 14, 15]);
        let mut rng = Lcg(7);
        for _ in 0..20_000 {
            let p = Vec3::new(
                rng.next() * 112.0 - 56.0,
                rng.next() * 44.0 - 16.5,
                rng.next() * 112.0 - 56.0,
            );
            let s = state(p, Quat::IDENTITY, Vec3::ZERO);
            let d = cfg.quantize(&s);
            assert!(
                (d.position - p).abs().max_element() <= 0.002,
                "{p} -> {}",
                d.position
            );
            assert_eq!(cfg.to_grid(&d), cfg.to_grid(&s), "re-quantising moved {p}");
        }
    }

    #[test]
    fn rotation_error_is_within_a_tenth_of_a_degree() {
        let mut rng = Lcg(11);
        let mut worst: f32 = 0.0;
        for i in 0..20_000 {
            let q = if i % 2 == 0 {
                Quat::from_rotation_y(rng.next() * 20.0 - 10.0)
            } else {
                let axis = Vec3::new(rng.next() - 0.5, rng.next() - 0.5, rng.next() - 0.5);
                Quat::from_axis_angle(axis.normalize_or(Vec3::X), rng.next() * 7.0)
            };
            let g = quantize_rotation(q);
            assert_eq!(matches!(g, QRot::Yaw(_)), i % 2 == 0);
            let d = dequantize_rotation(g);
            worst = worst.max(d.angle_between(q).to_degrees());
            assert_eq!(quantize_rotation(d), g, "grid not stable for {q}");
        }
        assert!(worst <= 0.1, "worst rotation error {worst}°");
    }

    #[test]
    fn bounds_too_far_apart_for_f32_are_an_error_not_an_overflow() {
        // Fuzzing regression (server_msg target): a `Welcome` with finite bounds whose extent
        // overflows f32 overflowed the cell count (a panic with overflow checks).
        let (min, max) = (Vec3::new(-3e38, 0.0, 0.0), Vec3::new(3e38, 1.0, 1.0));
        let r = CodecConfig::try_new(min, max, 60);
        assert!(matches!(r, Err(ConfigError::TooLarge { .. })), "{r:?}");
        let fallback = CodecConfig::new(Vec3::splat(-1000.0), Vec3::splat(1000.0), 60);
        assert_eq!(CodecConfig::new(min, max, 60), fallback);
        // The largest extent the grid holds still works, one step more does not.
        let limit = ((1u32 << MAX_AXIS_BITS) - 1) as f32 * POSITION_STEP - 2.0 * BOUNDS_MARGIN;
        let ok = CodecConfig::try_new(Vec3::ZERO, Vec3::new(limit, 1.0, 1.0), 60);
        assert_eq!(ok.map(|c| c.axis_bits()[0]), Ok(MAX_AXIS_BITS));
        let over = CodecConfig::try_new(Vec3::ZERO, Vec3::new(limit + 1.0, 1.0, 1.0), 60);
        assert!(
            matches!(over, Err(ConfigError::TooLarge { .. })),
            "{over:?}"
        );
    }

    #[test]
    fn non_finite_and_out_of_bounds_values_are_clamped() {
        let cfg = CodecConfig::new(Vec3::splat(-10.0), Vec3::splat(10.0), 60);
        let s = state(
            Vec3::new(f32::NAN, 1e9, -1e9),
            Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0),
            Vec3::new(f32::INFINITY, 1e12, -3.0),
        );
        let g = cfg.to_grid(&s);
        assert_eq!(g.position[0], 0);
        assert_eq!(g.position[1], cfg.axis_max()[1]);
        assert_eq!(g.position[2], 0);
        assert_eq!(g.rotation, QRot::Yaw(0));
        assert_eq!(
            g.velocity,
            [0, MAX_VELOCITY_UNITS, (-3.0 / VELOCITY_STEP).round() as i32]
        );
        assert!(cfg.from_grid(s.id, &g).position.is_finite());
    }

    #[test]
    fn bad_settings_are_errors() {
        assert!(matches!(
            CodecConfig::try_new(Vec3::ONE, Vec3::ZERO, 60),
            Err(ConfigError::BadBounds { .. })
        ));
        assert!(matches!(
            CodecConfig::try_new(Vec3::ZERO, Vec3::splat(f32::NAN), 60),
            Err(ConfigError::BadBounds { .. })
        ));
        assert!(matches!(
            CodecConfig::try_new(Vec3::ZERO, Vec3::splat(1e6), 60),
            Err(ConfigError::TooLarge { .. })
        ));
        assert_eq!(
            CodecConfig::try_new(Vec3::ZERO, Vec3::ONE, 0),
            Err(ConfigError::BadTickRate(0))
        );
        assert_eq!(CodecConfig::new(Vec3::ONE, Vec3::ZERO, 0).tick_rate(), 60);
    }

    #[test]
    fn prediction_follows_velocity() {
        let cfg = CodecConfig::new(Vec3::splat(-100.0), Vec3::splat(100.0), 30);
        // 10 units = 2.34 m/s; 3 ticks at 30 Hz = 0.1 s → 0.234 m = 60 cells.
        let p = cfg.predict([1000, 1000, 1000], [10, -10, 0], 3);
        assert_eq!(p, [1060, 940, 1000]);
        assert_eq!(
            cfg.predict([5, 5, 5], [-1000, 0, 0], 30)[0],
            0,
            "clamped to the grid"
        );
    }
}
