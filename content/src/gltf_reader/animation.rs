//! Skins and keyframe animations (glTF 2.0 §3.7–3.8): read and validated into plain data, and
//! sampled into a pose and its joint matrices.
//!
//! - [`Skeleton`]: every node's parent and rest transform (translation, rotation, scale), with
//!   an order that visits parents before children. A node with two parents or in a cycle is an
//!   error.
//! - [`Skin`]: its joints (node indices, at most [`MAX_JOINTS`]) and their inverse bind matrices
//!   (identity when the file has none; finite, one per joint at least).
//! - [`Clip`]: one glTF animation's translation, rotation and scale channels, each with its
//!   key times (finite, not decreasing) and values (finite; three per key for CUBICSPLINE: in
//!   tangent, value, out tangent), sampled STEP, LINEAR (rotations by shortest-path slerp) or
//!   CUBICSPLINE (Hermite, tangents scaled by the key interval). Morph-target weight channels
//!   are counted and skipped: morph targets are not drawn.
//! - [`Skeleton::pose`] samples a clip at a time (clamped to its keys) over the rest pose;
//!   [`blend`] mixes two poses; [`Skeleton::joint_matrices`] turns a pose into the matrices a
//!   skinned vertex shader takes: `world(joint) · inverse_bind(joint)`, in the file's scene
//!   space.
//!
//! A broken skin or animation is an error naming the skin, animation, channel or node, never a
//! panic.

use glam::{Mat4, Quat, Vec3, Vec4};
use gltf::accessor::{DataType, Dimensions};
use gltf::animation::{Interpolation, Property};

use super::accessors::accessor_bytes;

/// The most joints one skin may have (what a vertex shader's joint palette holds).
pub const MAX_JOINTS: usize = 256;
/// The most keys one animation channel may have.
pub const MAX_KEYS: usize = 1 << 20;

/// A node transform as translation, rotation, scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trs {
    pub translation: Vec3,
    pub rotation: Quat,
    pub scale: Vec3,
}

impl Trs {
    pub const IDENTITY: Trs = Trs {
        translation: Vec3::ZERO,
        rotation: Quat::IDENTITY,
        scale: Vec3::ONE,
    };

    pub fn matrix(&self) -> Mat4 {
        Mat4::from_scale_rotation_translation(self.scale, self.rotation, self.translation)
    }
}

/// Every node's parent and rest transform, and an order with parents first.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    pub parents: Vec<Option<usize>>,
    pub rest: Vec<Trs>,
    order: Vec<usize>,
}

/// A skin: joints (node indices) and their inverse bind matrices.
#[derive(Debug, Clone, PartialEq)]
pub struct Skin {
    pub name: String,
    pub joints: Vec<usize>,
    pub inverse_bind: Vec<Mat4>,
}

/// Which part of a node's transform a channel drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    Translation,
    Rotation,
    Scale,
}

/// How a channel's values are interpolated between keys.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interp {
    Step,
    Linear,
    CubicSpline,
}

/// One animated property of one node.
#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub node: usize,
    pub target: Target,
    pub interp: Interp,
    pub times: Vec<f32>,
    /// xyz (w unused) for translation and scale, xyzw for rotation; three per key for
    /// [`Interp::CubicSpline`].
    pub values: Vec<Vec4>,
}

/// One glTF animation.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    pub name: String,
    pub channels: Vec<Channel>,
    /// The last key time of any channel (seconds).
    pub duration: f32,
    /// Morph-target weight channels, not read.
    pub skipped_weight_channels: usize,
}

impl Skeleton {
    /// The hierarchy of every node of `doc`.
    pub fn new(doc: &gltf::Document) -> Result<Self, String> {
        let n = doc.nodes().len();
        let mut parents = vec![None; n];
        for node in doc.nodes() {
            for child in node.children() {
                let c = child.index();
                if c == node.index() {
                    return Err(format!("node {c} is its own child"));
                }
                if let Some(p) = parents[c] {
                    return Err(format!(
                        "node {c} has two parents (nodes {p} and {})",
                        node.index()
                    ));
                }
                parents[c] = Some(node.index());
            }
        }
        let mut children = vec![Vec::new(); n];
        for (c, p) in parents.iter().enumerate() {
            if let Some(p) = *p {
                children[p].push(c);
            }
        }
        let mut order = Vec::with_capacity(n);
        let mut stack: Vec<usize> = (0..n).filter(|&i| parents[i].is_none()).rev().collect();
        while let Some(i) = stack.pop() {
            order.push(i);
            stack.extend(children[i].iter().rev());
        }
        if order.len() != n {
            let lost = (0..n).find(|i| !order.contains(i)).unwrap_or(0);
            return Err(format!("node {lost} is in a cycle of parents"));
        }
        let rest = doc
            .nodes()
            .map(|node| {
                let (t, r, s) = node.transform().decomposed();
                let trs = Trs {
                    translation: Vec3::from(t),
                    rotation: Quat::from_array(r),
                    scale: Vec3::from(s),
                };
                let finite = trs.translation.is_finite()
                    && trs.rotation.is_finite()
                    && trs.scale.is_finite();
                if finite {
                    Ok(trs)
                } else {
                    Err(format!("node {} has a non-finite transform", node.index()))
                }
            })
            .collect::<Result<Vec<_>, String>>()?;
        Ok(Self {
            parents,
            rest,
            order,
        })
    }

    /// The rest pose with `clip` applied at `time` (clamped to each channel's keys).
    pub fn pose(&self, clip: Option<&Clip>, time: f32) -> Vec<Trs> {
        let mut pose = self.rest.clone();
        if let Some(clip) = clip {
            for ch in &clip.channels {
                if let Some(trs) = pose.get_mut(ch.node) {
                    let v = ch.sample(time);
                    match ch.target {
                        Target::Translation => trs.translation = v.truncate(),
                        Target::Scale => trs.scale = v.truncate(),
                        Target::Rotation => trs.rotation = Quat::from_vec4(v).normalize(),
                    }
                }
            }
        }
        pose
    }

    /// Every node's scene-space matrix for `pose`.
    pub fn world(&self, pose: &[Trs]) -> Vec<Mat4> {
        let mut world = vec![Mat4::IDENTITY; self.rest.len()];
        for &i in &self.order {
            let local = pose.get(i).unwrap_or(&self.rest[i]).matrix();
            world[i] = match self.parents[i] {
                Some(p) => world[p] * local,
                None => local,
            };
        }
        world
    }

    /// `world(joint) · inverse_bind(joint)` for each of `skin`'s joints.
    pub fn joint_matrices(&self, skin: &Skin, pose: &[Trs]) -> Vec<Mat4> {
        let world = self.world(pose);
        skin.joints
            .iter()
            .zip(&skin.inverse_bind)
            .map(|(&j, ibm)| world[j] * *ibm)
            .collect()
    }
}

/// `a` moved toward `b` by `w` (0..=1): translations and scales linearly, rotations by
/// shortest-path slerp.
pub fn blend(a: &[Trs], b: &[Trs], w: f32) -> Vec<Trs> {
    let w = w.clamp(0.0, 1.0);
    a.iter()
        .zip(b)
        .map(|(a, b)| Trs {
            translation: a.translation.lerp(b.translation, w),
            rotation: slerp(a.rotation, b.rotation, w),
            scale: a.scale.lerp(b.scale, w),
        })
        .collect()
}

fn slerp(a: Quat, b: Quat, w: f32) -> Quat {
    let b = if a.dot(b) < 0.0 { -b } else { b };
    a.slerp(b, w).normalize()
}

impl Channel {
    /// The channel's value at `time`, clamped to its first and last key.
    pub fn sample(&self, time: f32) -> Vec4 {
        let keys = self.times.len();
        let value = |k: usize| match self.interp {
            Interp::CubicSpline => self.values[3 * k + 1],
            _ => self.values[k],
        };
        let t = if time.is_finite() { time } else { 0.0 };
        let next = self.times.partition_point(|&k| k <= t);
        if next == 0 {
            return value(0);
        }
        if next >= keys {
            return value(keys - 1);
        }
        let (k0, k1) = (next - 1, next);
        let dt = self.times[k1] - self.times[k0];
        if dt <= 0.0 {
            return value(k1);
        }
        let u = ((t - self.times[k0]) / dt).clamp(0.0, 1.0);
        match self.interp {
            Interp::Step => value(k0),
            Interp::Linear => match self.target {
                Target::Rotation => {
                    let a = Quat::from_vec4(value(k0));
                    let b = Quat::from_vec4(value(k1));
                    Vec4::from(slerp(a, b, u))
                }
                _ => value(k0).lerp(value(k1), u),
            },
            Interp::CubicSpline => {
                let p0 = self.values[3 * k0 + 1];
                let m0 = self.values[3 * k0 + 2] * dt;
                let p1 = self.values[3 * k1 + 1];
                let m1 = self.values[3 * k1] * dt;
                let (u2, u3) = (u * u, u * u * u);
                let v = p0 * (2.0 * u3 - 3.0 * u2 + 1.0)
                    + m0 * (u3 - 2.0 * u2 + u)
                    + p1 * (-2.0 * u3 + 3.0 * u2)
                    + m1 * (u3 - u2);
                match self.target {
                    Target::Rotation => Vec4::from(Quat::from_vec4(v).normalize()),
                    _ => v,
                }
            }
        }
    }
}

/// `n`-component elements of an accessor whose dimensions are `dims`: FLOAT, or normalised
/// (unsigned or signed) byte and short components where `normalized_ok`.
fn read_components<B: AsRef<[u8]>>(
    buffers: &[B],
    acc: &gltf::Accessor<'_>,
    dims: Dimensions,
    normalized_ok: bool,
) -> Result<Vec<Vec<f32>>, String> {
    let dt = acc.data_type();
    let type_ok = dt == DataType::F32
        || (normalized_ok
            && acc.normalized()
            && matches!(
                dt,
                DataType::U8 | DataType::U16 | DataType::I8 | DataType::I16
            ));
    if acc.dimensions() != dims || !type_ok {
        return Err(format!(
            "accessor {} is {:?} of {dt:?}, expected {dims:?} of FLOAT{}",
            acc.index(),
            acc.dimensions(),
            if normalized_ok {
                " or normalized integers"
            } else {
                ""
            }
        ));
    }
    if acc.count() > MAX_KEYS {
        return Err(format!(
            "accessor {} has {} elements (at most {MAX_KEYS})",
            acc.index(),
            acc.count()
        ));
    }
    let n = dims.multiplicity();
    let Some((bytes, stride)) = accessor_bytes(buffers, acc)? else {
        return Ok(vec![vec![0.0; n]; acc.count()]);
    };
    Ok((0..acc.count())
        .map(|i| {
            let b = &bytes[i * stride..];
            (0..n)
                .map(|c| match dt {
                    DataType::U8 => f32::from(b[c]) / 255.0,
                    DataType::I8 => (f32::from(b[c] as i8) / 127.0).max(-1.0),
                    DataType::U16 => {
                        f32::from(u16::from_le_bytes([b[2 * c], b[2 * c + 1]])) / 65535.0
                    }
                    DataType::I16 => (f32::from(i16::from_le_bytes([b[2 * c], b[2 * c + 1]]))
                        / 32767.0)
                        .max(-1.0),
                    _ => f32::from_le_bytes([b[4 * c], b[4 * c + 1], b[4 * c + 2], b[4 * c + 3]]),
                })
                .collect()
        })
        .collect())
}

/// Every skin of `doc`.
pub fn read_skins<B: AsRef<[u8]>>(
    doc: &gltf::Document,
    buffers: &[B],
) -> Result<Vec<Skin>, String> {
    doc.skins()
        .map(|skin| {
            let name = skin
                .name()
                .map_or_else(|| format!("skin {}", skin.index()), str::to_owned);
            let joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
            if joints.is_empty() || joints.len() > MAX_JOINTS {
                return Err(format!(
                    "{name}: {} joints (1..={MAX_JOINTS} supported)",
                    joints.len()
                ));
            }
            let inverse_bind = match skin.inverse_bind_matrices() {
                None => vec![Mat4::IDENTITY; joints.len()],
                Some(acc) => {
                    let m = read_components(buffers, &acc, Dimensions::Mat4, false)
                        .map_err(|e| format!("{name}: inverse bind matrices: {e}"))?;
                    if m.len() < joints.len() {
                        return Err(format!(
                            "{name}: {} inverse bind matrices for {} joints",
                            m.len(),
                            joints.len()
                        ));
                    }
                    let m: Vec<Mat4> = m
                        .iter()
                        .take(joints.len())
                        .map(|c| Mat4::from_cols_slice(c))
                        .collect();
                    if let Some(bad) = m.iter().position(|m| !m.is_finite()) {
                        return Err(format!("{name}: inverse bind matrix {bad} is not finite"));
                    }
                    m
                }
            };
            Ok(Skin {
                name,
                joints,
                inverse_bind,
            })
        })
        .collect()
}

/// Every animation of `doc`.
pub fn read_animations<B: AsRef<[u8]>>(
    doc: &gltf::Document,
    buffers: &[B],
) -> Result<Vec<Clip>, String> {
    let nodes = doc.nodes().len();
    doc.animations()
        .map(|anim| {
            let name = anim
                .name()
                .map_or_else(|| format!("animation {}", anim.index()), str::to_owned);
            let mut channels = Vec::new();
            let mut skipped = 0;
            for (c, ch) in anim.channels().enumerate() {
                let what = format!("{name}, channel {c}");
                let target = match ch.target().property() {
                    Property::Translation => Target::Translation,
                    Property::Rotation => Target::Rotation,
                    Property::Scale => Target::Scale,
                    Property::MorphTargetWeights => {
                        skipped += 1;
                        continue;
                    }
                };
                let node = ch.target().node().index();
                if node >= nodes {
                    return Err(format!("{what}: node {node} does not exist"));
                }
                let sampler = ch.sampler();
                let interp = match sampler.interpolation() {
                    Interpolation::Step => Interp::Step,
                    Interpolation::Linear => Interp::Linear,
                    Interpolation::CubicSpline => Interp::CubicSpline,
                };
                let times: Vec<f32> =
                    read_components(buffers, &sampler.input(), Dimensions::Scalar, false)
                        .map_err(|e| format!("{what}: key times: {e}"))?
                        .into_iter()
                        .map(|v| v[0])
                        .collect();
                if times.is_empty() {
                    return Err(format!("{what}: no keys"));
                }
                if let Some(k) = times.iter().position(|t| !t.is_finite()) {
                    return Err(format!("{what}: key time {k} is not finite"));
                }
                if let Some(k) = times.windows(2).position(|w| w[1] < w[0]) {
                    return Err(format!(
                        "{what}: key times decrease at key {} ({} after {})",
                        k + 1,
                        times[k + 1],
                        times[k]
                    ));
                }
                let (dims, normalized_ok) = match target {
                    Target::Rotation => (Dimensions::Vec4, true),
                    _ => (Dimensions::Vec3, false),
                };
                let raw = read_components(buffers, &sampler.output(), dims, normalized_ok)
                    .map_err(|e| format!("{what}: values: {e}"))?;
                let per_key = if interp == Interp::CubicSpline { 3 } else { 1 };
                if raw.len() != times.len() * per_key {
                    return Err(format!(
                        "{what}: {} values for {} keys ({per_key} per key expected)",
                        raw.len(),
                        times.len()
                    ));
                }
                let values: Vec<Vec4> = raw
                    .iter()
                    .map(|v| Vec4::new(v[0], v[1], v[2], v.get(3).copied().unwrap_or(0.0)))
                    .collect();
                if let Some(k) = values.iter().position(|v| !v.is_finite()) {
                    return Err(format!("{what}: value {k} is not finite"));
                }
                if target == Target::Rotation
                    && let Some(k) = values
                        .iter()
                        .enumerate()
                        .position(|(i, v)| (per_key == 1 || i % 3 == 1) && v.length() < 1e-6)
                {
                    return Err(format!("{what}: rotation {k} is a zero quaternion"));
                }
                channels.push(Channel {
                    node,
                    target,
                    interp,
                    times,
                    values,
                });
            }
            let duration = channels
                .iter()
                .filter_map(|c| c.times.last().copied())
                .fold(0.0, f32::max);
            Ok(Clip {
                name,
                channels,
                duration,
                skipped_weight_channels: skipped,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use base64::Engine as _;
    use serde_json::{Value, json};

    use super::*;
    use crate::gltf_reader::open_gltf_bytes;

    /// A two-joint arm: `root` at the origin, `elbow` 1 m up +Y; a skin over both; animation
    /// `bend` turns the elbow 90° about Z over one second with `interp` (for CUBICSPLINE with
    /// zero tangents), and moves the root to x = 2 by t = 1.
    fn arm(
        interp: &str,
        times: &[f32],
        edit: impl FnOnce(&mut Value),
    ) -> Result<(Skeleton, Vec<Skin>, Vec<Clip>), String> {
        let q90 = [
            0.0,
            0.0,
            std::f32::consts::FRAC_1_SQRT_2,
            std::f32::consts::FRAC_1_SQRT_2,
        ];
        let cubic = interp == "CUBICSPLINE";
        let key = |v: &[f32]| -> Vec<f32> {
            if cubic {
                let zero = vec![0.0; v.len()];
                [zero.clone(), v.to_vec(), zero].concat()
            } else {
                v.to_vec()
            }
        };
        let rot: Vec<f32> = [key(&[0.0, 0.0, 0.0, 1.0]), key(&q90)].concat();
        let pos: Vec<f32> = [key(&[0.0, 0.0, 0.0]), key(&[2.0, 0.0, 0.0])].concat();
        let mut ibm = Mat4::IDENTITY.to_cols_array().to_vec();
        ibm.extend(Mat4::from_translation(Vec3::new(0.0, -1.0, 0.0)).to_cols_array());
        let mut bin = Vec::new();
        let mut views = Vec::new();
        for part in [times.to_vec(), rot, pos, ibm] {
            views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": part.len() * 4}));
            bin.extend(part.iter().flat_map(|x| x.to_le_bytes()));
        }
        let per_key = if cubic { 3 } else { 1 };
        let mut doc = json!({
            "asset": {"version": "2.0"},
            "scenes": [{"nodes": [0]}],
            "nodes": [
                {"name": "root", "children": [1]},
                {"name": "elbow", "translation": [0.0, 1.0, 0.0]}
            ],
            "skins": [{"name": "arm", "joints": [0, 1], "inverseBindMatrices": 3}],
            "animations": [{"name": "bend", "channels": [
                {"sampler": 0, "target": {"node": 1, "path": "rotation"}},
                {"sampler": 1, "target": {"node": 0, "path": "translation"}}
            ], "samplers": [
                {"input": 0, "output": 1, "interpolation": interp},
                {"input": 0, "output": 2, "interpolation": interp}
            ]}],
            "accessors": [
                {"bufferView": 0, "componentType": 5126, "count": times.len(), "type": "SCALAR",
                 "min": [times[0]], "max": [times[times.len() - 1]]},
                {"bufferView": 1, "componentType": 5126, "count": 2 * per_key, "type": "VEC4"},
                {"bufferView": 2, "componentType": 5126, "count": 2 * per_key, "type": "VEC3"},
                {"bufferView": 3, "componentType": 5126, "count": 2, "type": "MAT4"}
            ],
            "bufferViews": views,
            "buffers": [{"byteLength": bin.len(), "uri": format!(
                "data:application/octet-stream;base64,{}",
                base64::engine::general_purpose::STANDARD.encode(&bin)
            )}]
        });
        edit(&mut doc);
        let file = open_gltf_bytes("arm.gltf", &serde_json::to_vec(&doc).unwrap())
            .map_err(|e| e.to_string())?;
        let skeleton = Skeleton::new(&file.document)?;
        let skins = read_skins(&file.document, &file.buffers)?;
        let clips = read_animations(&file.document, &file.buffers)?;
        Ok((skeleton, skins, clips))
    }

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).length() < 1e-4
    }

    #[test]
    fn a_linear_clip_bends_the_joint_and_moves_the_root() {
        let (sk, skins, clips) = arm("LINEAR", &[0.0, 1.0], |_| {}).unwrap();
        let (skin, clip) = (&skins[0], &clips[0]);
        assert_eq!(clip.name, "bend");
        assert_eq!(clip.duration, 1.0);
        // At rest the joint matrices are identity (the bind pose is the rest pose).
        for m in sk.joint_matrices(skin, &sk.pose(None, 0.0)) {
            assert!(m.abs_diff_eq(Mat4::IDENTITY, 1e-5), "{m}");
        }
        // Half way: the root at x = 1, the elbow turned 45°. A vertex 1 m above the elbow
        // (bound to it) swings to the left of it.
        let pose = sk.pose(Some(clip), 0.5);
        let m = sk.joint_matrices(skin, &pose);
        let tip = m[1].transform_point3(Vec3::new(0.0, 2.0, 0.0));
        let h = std::f32::consts::FRAC_1_SQRT_2;
        assert!(close(tip, Vec3::new(1.0 - h, 1.0 + h, 0.0)), "{tip}");
        // The end: 90°, x = 2; past the end it holds.
        for t in [1.0, 7.0] {
            let m = sk.joint_matrices(skin, &sk.pose(Some(clip), t));
            let tip = m[1].transform_point3(Vec3::new(0.0, 2.0, 0.0));
            assert!(close(tip, Vec3::new(1.0, 1.0, 0.0)), "t {t}: {tip}");
        }
    }

    #[test]
    fn step_holds_and_cubic_eases() {
        let (sk, _, clips) = arm("STEP", &[0.0, 1.0], |_| {}).unwrap();
        let pose = sk.pose(Some(&clips[0]), 0.99);
        assert!(close(pose[0].translation, Vec3::ZERO));
        let pose = sk.pose(Some(&clips[0]), 1.0);
        assert!(close(pose[0].translation, Vec3::new(2.0, 0.0, 0.0)));
        // Zero tangents: the Hermite curve is smoothstep, 0.5 at the middle, 0.15625·2 at 1/4.
        let (sk, _, clips) = arm("CUBICSPLINE", &[0.0, 1.0], |_| {}).unwrap();
        let x = |t| sk.pose(Some(&clips[0]), t)[0].translation.x;
        assert!((x(0.5) - 1.0).abs() < 1e-5, "{}", x(0.5));
        assert!((x(0.25) - 2.0 * 0.15625).abs() < 1e-5, "{}", x(0.25));
        let r = sk.pose(Some(&clips[0]), 0.5)[1].rotation;
        assert!((r.length() - 1.0).abs() < 1e-5);
    }

    #[test]
    fn poses_blend_between_clips() {
        let (sk, _, clips) = arm("LINEAR", &[0.0, 1.0], |_| {}).unwrap();
        let a = sk.pose(None, 0.0);
        let b = sk.pose(Some(&clips[0]), 1.0);
        let mid = blend(&a, &b, 0.5);
        assert!(close(mid[0].translation, Vec3::new(1.0, 0.0, 0.0)));
        let angle = mid[1].rotation.angle_between(Quat::IDENTITY);
        assert!(
            (angle - std::f32::consts::FRAC_PI_4).abs() < 1e-4,
            "{angle}"
        );
    }

    #[test]
    fn broken_skins_and_animations_are_errors_naming_what() {
        let err = |interp: &str, times: &[f32], edit: fn(&mut Value)| {
            arm(interp, times, edit).expect_err("must be refused")
        };
        let e = err("LINEAR", &[1.0, 0.0], |_| {});
        assert!(
            e.contains("bend, channel 0") && e.contains("decrease"),
            "{e}"
        );
        let e = err("LINEAR", &[0.0, f32::NAN], |_| {});
        assert!(
            e.contains("not finite") || e.contains("min") || e.contains("max"),
            "{e}"
        );
        let e = err("LINEAR", &[0.0, 1.0], |d| {
            d["accessors"][1]["count"] = json!(1)
        });
        assert!(e.contains("1 values for 2 keys"), "{e}");
        let e = err("LINEAR", &[0.0, 1.0], |d| {
            d["accessors"][2]["type"] = json!("VEC2")
        });
        assert!(e.contains("channel 1") && e.contains("Vec3"), "{e}");
        let e = err("LINEAR", &[0.0, 1.0], |d| {
            d["accessors"][3]["count"] = json!(1)
        });
        assert!(
            e.contains("arm") && e.contains("1 inverse bind matrices for 2 joints"),
            "{e}"
        );
        let e = err("LINEAR", &[0.0, 1.0], |d| {
            d["nodes"][1]["children"] = json!([0]);
        });
        assert!(!e.is_empty(), "{e}");
        let e = err("LINEAR", &[0.0, 1.0], |d| {
            d["skins"][0]["joints"] = json!((0..300).map(|_| 0).collect::<Vec<_>>());
        });
        assert!(e.contains("300 joints"), "{e}");
    }

    #[test]
    fn a_misspelt_target_path_or_a_missing_target_node_is_a_document_error() {
        // Found by the gltf_render fuzz target: gltf-json leaves both unvalidated, and the
        // gltf crate's accessors panic on them.
        let e = arm("LINEAR", &[0.0, 1.0], |d| {
            d["animations"][0]["channels"][1]["target"]["path"] = json!("tranclation");
        })
        .expect_err("a misspelt path");
        assert!(
            e.contains("animations[0].channels[1].target.path") && e.contains("not one of"),
            "{e}"
        );
        let e = arm("LINEAR", &[0.0, 1.0], |d| {
            d["animations"][0]["channels"][0]["target"]["node"] = json!(9);
        })
        .expect_err("a missing node");
        assert!(
            e.contains("target.node: node 9 does not exist (2 nodes)"),
            "{e}"
        );
    }

    #[test]
    fn weight_channels_are_skipped_and_counted() {
        let (_, _, clips) = arm("LINEAR", &[0.0, 1.0], |d| {
            d["animations"][0]["channels"][1]["target"]["path"] = json!("weights");
        })
        .unwrap();
        assert_eq!(clips[0].channels.len(), 1);
        assert_eq!(clips[0].skipped_weight_channels, 1);
    }
}
