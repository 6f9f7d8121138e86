// light.wgsl — the light pass (client/src/render/passes/light.rs): instanced light volumes,
// additive into the HDR light buffer. Point lights draw a sphere, spot lights a cone (back faces,
// depth test GreaterEqual against the scene depth), directional lights one fullscreen triangle
// per light on the far plane (depth test Greater: sky pixels are never shaded). Per fragment:
// the range-limit test, the modified falloff reaching zero at the radius, the spot cone, the
// spot's shadow map (3×3 PCF, filtered by hand) and Blinn-Phong.
//
// group 0: Frame
// group 1: G-buffer (common_gbuffer.wgsl)
// group 2: binding 0 lights: array<Light> (points, then spots, then directionals; instance_index)
//          binding 1 shadow_mats: array<mat4x4<f32>> (view space → shadow clip, per layer)
//          binding 2 shadow_maps: texture_depth_2d_array
//          binding 3 shadow_sampler: linear comparison sampler (less-equal, clamp)
// vertex buffer 0 (volumes): unit mesh positions (vec3)
// output: rgb Σ C·max(N·L,0)·H, a Σ lum(C)·S·G·max(N·H,0)^m·H

// struct Light, light_falloff, spot_cone and blinn_phong_terms: common.wgsl.

@group(2) @binding(0) var<storage, read> lights: array<Light>;
@group(2) @binding(1) var<storage, read> shadow_mats: array<mat4x4<f32>>;
@group(2) @binding(2) var shadow_maps: texture_depth_2d_array;
@group(2) @binding(3) var shadow_sampler: sampler_comparison;

struct VolumeOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) index: u32,
};

@vertex
fn vs_point(@location(0) p: vec3<f32>, @builtin(instance_index) i: u32) -> VolumeOut {
    let l = lights[i];
    let v = l.position.xyz + p * l.position.w;
    var out: VolumeOut;
    out.clip = frame.proj * vec4<f32>(v, 1.0);
    out.index = i;
    return out;
}

// The unit cone has its apex at the origin and its base at z = 1 with radius 1.
@vertex
fn vs_spot(@location(0) p: vec3<f32>, @builtin(instance_index) i: u32) -> VolumeOut {
    let l = lights[i];
    let axis = l.direction.xyz;
    let helper = select(vec3<f32>(0.0, 1.0, 0.0), vec3<f32>(1.0, 0.0, 0.0), abs(axis.y) > 0.9);
    let bx = normalize(cross(axis, helper));
    let by = cross(axis, bx);
    let cos_o = max(l.cone.y, 0.01);
    let tan_o = sqrt(max(1.0 - cos_o * cos_o, 0.0)) / cos_o;
    let v = l.position.xyz + (axis * p.z + (bx * p.x + by * p.y) * tan_o) * l.position.w;
    var out: VolumeOut;
    out.clip = frame.proj * vec4<f32>(v, 1.0);
    out.index = i;
    return out;
}

@vertex
fn vs_directional(@builtin(vertex_index) vi: u32, @builtin(instance_index) i: u32) -> VolumeOut {
    let f = fullscreen(vi);
    var out: VolumeOut;
    // On the far plane: the depth test (greater) passes only where geometry was drawn.
    out.clip = vec4<f32>(f.position.xy, 1.0, 1.0);
    out.index = i;
    return out;
}

struct Surface {
    p: vec3<f32>,
    n: vec3<f32>,
    specular: f32,
    exponent: f32,
};

// The view-space position of a pixel, or None (w = 0) for sky.
fn load_position(pixel: vec2<f32>) -> vec4<f32> {
    let depth = textureLoad(g_depth, vec2<i32>(pixel), 0).r;
    return vec4<f32>(view_pos_from_depth(pixel * frame.screen.zw, depth), select(0.0, 1.0, depth < 1.0));
}

// The rest of the surface, read only for pixels the light reaches.
fn load_surface(pixel: vec2<f32>, p: vec3<f32>) -> Surface {
    var s: Surface;
    let coord = vec2<i32>(pixel);
    s.p = p;
    s.n = oct_decode(textureLoad(g_normals, coord, 0).xy);
    let m = textureLoad(g_material, coord, 0).r;
    s.specular = phong_specular(m);
    s.exponent = phong_exponent(m);
    return s;
}

// Blinn-Phong for unit l at a G-buffer surface.
fn blinn_phong(s: Surface, l: vec3<f32>, c: vec3<f32>) -> vec4<f32> {
    return blinn_phong_terms(s.n, normalize(-s.p), l, c, s.specular, s.exponent);
}

fn shadow_factor(layer: i32, p: vec3<f32>) -> f32 {
    let clip = shadow_mats[layer] * vec4<f32>(p, 1.0);
    if clip.w <= 0.0 {
        return 0.0;
    }
    let ndc = clip.xyz / clip.w;
    let uv = vec2<f32>(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5);
    if any(uv < vec2<f32>(0.0)) || any(uv > vec2<f32>(1.0)) {
        return 0.0;
    }
    let size = vec2<f32>(textureDimensions(shadow_maps));
    let tc = uv * size - 0.5;
    let base = floor(tc);
    let f = tc - base;
    let reference = ndc.z - 0.0004;
    // The box filter's texel weights per axis over texels base-1 .. base+2 are
    // (1-f, 1, 1, f). Two bilinear taps reproduce them exactly: one between texels base-1
    // and base with weight 2-f at fraction 1/(2-f), one between base+1 and base+2 with
    // weight 1+f at fraction f/(1+f). The comparison sampler filters the 0/1 results.
    let w0 = 2.0 - f;
    let w1 = 1.0 + f;
    let t0 = base - 1.0 + 1.0 / w0 + 0.5;
    let t1 = base + 1.0 + f / w1 + 0.5;
    let inv = 1.0 / size;
    let s00 = textureSampleCompareLevel(shadow_maps, shadow_sampler, vec2<f32>(t0.x, t0.y) * inv, layer, reference);
    let s10 = textureSampleCompareLevel(shadow_maps, shadow_sampler, vec2<f32>(t1.x, t0.y) * inv, layer, reference);
    let s01 = textureSampleCompareLevel(shadow_maps, shadow_sampler, vec2<f32>(t0.x, t1.y) * inv, layer, reference);
    let s11 = textureSampleCompareLevel(shadow_maps, shadow_sampler, vec2<f32>(t1.x, t1.y) * inv, layer, reference);
    let sum = (s00 * w0.x + s10 * w1.x) * w0.y + (s01 * w0.x + s11 * w1.x) * w1.y;
    return sum / 9.0;
}

@fragment
fn fs_point(in: VolumeOut) -> @location(0) vec4<f32> {
    let pos = load_position(in.clip.xy);
    let l = lights[in.index];
    // Range limits: light_z ± radius.
    if pos.w == 0.0 || abs(pos.z - l.position.z) > l.position.w {
        return vec4<f32>(0.0);
    }
    let to = l.position.xyz - pos.xyz;
    let d = length(to);
    if d >= l.position.w {
        return vec4<f32>(0.0);
    }
    let s = load_surface(in.clip.xy, pos.xyz);
    return blinn_phong(s, to / max(d, 1e-6), l.color.rgb * light_falloff(l, d));
}

@fragment
fn fs_spot(in: VolumeOut) -> @location(0) vec4<f32> {
    let pos = load_position(in.clip.xy);
    let l = lights[in.index];
    if pos.w == 0.0 || abs(pos.z - l.position.z) > l.position.w {
        return vec4<f32>(0.0);
    }
    let to = l.position.xyz - pos.xyz;
    let d = length(to);
    if d >= l.position.w {
        return vec4<f32>(0.0);
    }
    let dir = to / max(d, 1e-6);
    let spot = spot_cone(l, dir);
    if spot <= 0.0 {
        return vec4<f32>(0.0);
    }
    var h = 1.0;
    if l.cone.w >= 0.0 {
        h = shadow_factor(i32(l.cone.w), pos.xyz);
    }
    let s = load_surface(in.clip.xy, pos.xyz);
    return blinn_phong(s, dir, l.color.rgb * (light_falloff(l, d) * spot * h));
}

@fragment
fn fs_directional(in: VolumeOut) -> @location(0) vec4<f32> {
    let pos = load_position(in.clip.xy);
    if pos.w == 0.0 {
        return vec4<f32>(0.0);
    }
    let l = lights[in.index];
    return blinn_phong(load_surface(in.clip.xy, pos.xyz), -l.direction.xyz, l.color.rgb);
}
