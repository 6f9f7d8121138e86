// common.wgsl — the prelude every pass's WGSL is appended to (see client/src/render/framework/shader.rs):
// the per-frame uniform block at group 0 / binding 0, position reconstruction from depth,
// octahedral normals, the phong-packed specular byte, the fullscreen triangle, the filmic
// display transform, and the light
// model shared by the deferred light pass and the forward pass (the `Light` record, the thesis
// falloff, the spot cone and Blinn-Phong).
//
// Passes that read the G-buffer get `common_gbuffer.wgsl` after this file; the scene's mesh
// passes (gbuffer, forward) get `common_mesh.wgsl`.

struct Frame {
    view: mat4x4<f32>,
    proj: mat4x4<f32>,
    view_proj: mat4x4<f32>,
    inv_view: mat4x4<f32>,
    inv_proj: mat4x4<f32>,
    prev_view_proj: mat4x4<f32>,
    // (1/P00, 1/P11, P22, P32)
    proj_params: vec4<f32>,
    // (width, height, 1/width, 1/height)
    screen: vec4<f32>,
    // world camera position, time (s)
    camera_time: vec4<f32>,
    // ambient rgb, frame index
    ambient: vec4<f32>,
    // near, far, exposure, debug scale
    params: vec4<f32>,
    // hemisphere ambient from below (rgb); `ambient` is the colour from above. Equal: flat.
    ambient_ground: vec4<f32>,
};

// The hemisphere ambient for a view-space normal: the sky colour facing up, the ground colour
// facing down, blended between (exactly `frame.ambient` when the two are equal).
fn hemisphere_ambient(n_view: vec3<f32>) -> vec3<f32> {
    let up = (frame.inv_view * vec4<f32>(n_view, 0.0)).y;
    let t = clamp(up * 0.5 + 0.5, 0.0, 1.0);
    let ground = frame.ambient_ground.rgb;
    return ground + (frame.ambient.rgb - ground) * t;
}

@group(0) @binding(0) var<uniform> frame: Frame;

// View-space z (negative in front of the camera) of a depth-buffer value.
fn view_z_from_depth(d: f32) -> f32 {
    return -frame.proj_params.w / (d + frame.proj_params.z);
}

// View-space position of screen uv (0..1, y down) at depth-buffer value d (thesis §7.3).
fn view_pos_from_depth(uv: vec2<f32>, d: f32) -> vec3<f32> {
    let z = view_z_from_depth(d);
    let ndc = vec2<f32>(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0);
    return vec3<f32>(ndc.x * -z * frame.proj_params.x, ndc.y * -z * frame.proj_params.y, z);
}

fn sign_not_zero(v: vec2<f32>) -> vec2<f32> {
    return select(vec2<f32>(-1.0), vec2<f32>(1.0), v >= vec2<f32>(0.0));
}

fn oct_encode(n_in: vec3<f32>) -> vec2<f32> {
    let n = n_in / (abs(n_in.x) + abs(n_in.y) + abs(n_in.z));
    if n.z >= 0.0 {
        return n.xy;
    }
    return (vec2<f32>(1.0) - abs(n.yx)) * sign_not_zero(n.xy);
}

fn oct_decode(e: vec2<f32>) -> vec3<f32> {
    var n = vec3<f32>(e.x, e.y, 1.0 - abs(e.x) - abs(e.y));
    let t = max(-n.z, 0.0);
    n.x = n.x + select(t, -t, n.x >= 0.0);
    n.y = n.y + select(t, -t, n.y >= 0.0);
    return normalize(n);
}

// 6 bits of specular intensity, 2 bits of exponent index, as an R8Unorm value.
fn pack_phong(specular: f32, exponent_index: u32) -> f32 {
    let s = u32(round(clamp(specular, 0.0, 1.0) * 63.0));
    return f32((s << 2u) | min(exponent_index, 3u)) / 255.0;
}

fn phong_byte(v: f32) -> u32 {
    return u32(round(clamp(v, 0.0, 1.0) * 255.0));
}

fn phong_specular(v: f32) -> f32 {
    return f32(phong_byte(v) >> 2u) / 63.0;
}

fn phong_exponent(v: f32) -> f32 {
    switch phong_byte(v) & 3u {
        case 0u: { return 30.0; }
        case 1u: { return 60.0; }
        case 2u: { return 120.0; }
        default: { return 250.0; }
    }
}

struct FullscreenOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

// One triangle covering the screen: draw(0..3, 0..1).
fn fullscreen(vi: u32) -> FullscreenOut {
    let x = f32((vi << 1u) & 2u);
    let y = f32(vi & 2u);
    var out: FullscreenOut;
    out.position = vec4<f32>(x * 2.0 - 1.0, 1.0 - y * 2.0, 0.0, 1.0);
    out.uv = vec2<f32>(x, y);
    return out;
}

// The display transform (tonemap pass, and edge AA, which tonemaps as it reads): exposure
// (frame.params.z), then a filmic curve (a rational fit of the ACES reference rendering
// transform) into 0..1 linear; NaN and negative input count as black.
fn filmic_tonemap(hdr: vec3<f32>) -> vec3<f32> {
    let safe = select(hdr, vec3<f32>(0.0), hdr != hdr);
    let x = max(safe, vec3<f32>(0.0)) * frame.params.z;
    let a = 2.51;
    let b = 0.03;
    let c = 2.43;
    let d = 0.59;
    let e = 0.14;
    return clamp((x * (a * x + b)) / (x * (c * x + d) + e), vec3<f32>(0.0), vec3<f32>(1.0));
}

fn luminance(c: vec3<f32>) -> f32 {
    return dot(c, vec3<f32>(0.2126, 0.7152, 0.0722));
}

// One light as `render::lights::GpuLight` uploads it (64 bytes).
struct Light {
    // view-space position, radius
    position: vec4<f32>,
    // colour × intensity, kc
    color: vec4<f32>,
    // view-space direction of travel, kq
    direction: vec4<f32>,
    // cos inner, cos outer, kl, shadow layer (< 0: none)
    cone: vec4<f32>,
};

// The thesis's modified falloff: ((w − d²)/w) / (kc + kl·d + kq·d²), w = radius².
fn light_falloff(l: Light, d: f32) -> f32 {
    let w = l.position.w * l.position.w;
    return max((w - d * d) / w, 0.0) / (l.color.w + l.cone.z * d + l.direction.w * d * d);
}

// The spot cone for unit `dir` from the surface to the light: smoothstep from the outer to the
// inner cone.
fn spot_cone(l: Light, dir: vec3<f32>) -> f32 {
    let t = clamp((dot(-dir, l.direction.xyz) - l.cone.y) / max(l.cone.x - l.cone.y, 1e-4), 0.0, 1.0);
    return t * t * (3.0 - 2.0 * t);
}

// Blinn-Phong for unit normal n, unit view vector v and unit light vector l of colour c:
// (C·max(N·L,0), lum(C)·S·max(N·H,0)^m), zero when N·L ≤ 0.
fn blinn_phong_terms(n: vec3<f32>, v: vec3<f32>, l: vec3<f32>, c: vec3<f32>, specular: f32, exponent: f32) -> vec4<f32> {
    let ndl = dot(n, l);
    if ndl <= 0.0 {
        return vec4<f32>(0.0);
    }
    let h = normalize(l + v);
    let spec = pow(max(dot(n, h), 0.0), exponent) * specular;
    return vec4<f32>(c * ndl, spec * luminance(c));
}
