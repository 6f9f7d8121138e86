// forward.wgsl — forward shading (client/src/render/passes/forward.rs). `fs_transparent`: the
// surfaces that cannot go through the G-buffer (glTF BLEND materials), drawn after the material
// pass back to front, alpha-blended into the HDR frame, lit by the frame's directional lights
// and the few point/spot lights nearest to the transparent draws (a bounded list), tested
// against the G-buffer depth without writing it and faded out where they meet the opaque
// surface behind them. `fs_opaque`: the opaque scene lit by every light per fragment, the naive
// forward baseline the render bench compares the deferred light pass with. Both use the same
// material sampling (normal + detail maps) as gbuffer.wgsl and the light model of common.wgsl
// (thesis falloff, spot cone, Blinn-Phong) that light.wgsl uses; no shadow maps.
//
// group 0: Frame
// groups 1 and 2, vertex buffer 0: the objects, the material and scene::Vertex
//          (common_mesh.wgsl)
// group 3, fs_opaque:      binding 0 every light: array<Light> (points, spots, directionals),
//                          binding 1 AllCounts
// group 3, fs_transparent: binding 2 NearLights (uniform), binding 3 the G-buffer depth
// output: the HDR frame; fs_transparent's alpha is the material opacity × the soft fade

struct AllCounts {
    points: u32,
    spots: u32,
    directionals: u32,
    _pad: u32,
};

// Must match `passes::forward::MAX_FORWARD_LIGHTS`.
const MAX_NEAR_LIGHTS: u32 = 12u;

struct NearLights {
    // points, spots, directionals (in that order in `lights`), 0
    counts: vec4<u32>,
    // soft fade distance (m), 0, 0, 0
    params: vec4<f32>,
    lights: array<Light, MAX_NEAR_LIGHTS>,
};

@group(3) @binding(0) var<storage, read> all_lights: array<Light>;
@group(3) @binding(1) var<uniform> all_counts: AllCounts;
@group(3) @binding(2) var<uniform> near: NearLights;
@group(3) @binding(3) var g_depth: texture_2d<f32>;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) view_pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) tangent: vec4<f32>,
    @location(3) uv: vec2<f32>,
};

@vertex
fn vs_main(v: VsIn) -> VsOut {
    let object = objects[v.instance];
    let view_pos = frame.view * (object.model * vec4<f32>(v.position, 1.0));
    var out: VsOut;
    out.clip = frame.proj * view_pos;
    out.view_pos = view_pos.xyz;
    out.normal = (frame.view * (object.model * vec4<f32>(v.normal, 0.0))).xyz;
    out.tangent = vec4<f32>((frame.view * (object.model * vec4<f32>(v.tangent.xyz, 0.0))).xyz, v.tangent.w);
    out.uv = v.uv;
    return out;
}

// A shaded point of a forward surface (view space).
struct ForwardSurface {
    p: vec3<f32>,
    n: vec3<f32>,
    v: vec3<f32>,
    albedo: vec3<f32>,
    emissive: f32,
    specular: f32,
    exponent: f32,
    opacity: f32,
};

fn sample_surface(in: VsOut, front: bool) -> ForwardSurface {
    var n = normalize(in.normal);
    if !front {
        n = -n;
    }
    var t = in.tangent.xyz - n * dot(n, in.tangent.xyz);
    t = t / max(length(t), 1e-8);
    let b = cross(n, t) * select(-1.0, 1.0, in.tangent.w >= 0.0);
    let diffuse = textureSample(diffuse_map, material_sampler, in.uv);
    let nmap = textureSample(normal_map, material_sampler, in.uv);
    let detail = textureSample(detail_map, material_sampler, in.uv * material.detail.x);
    var emissive_tex = vec3<f32>(1.0);
    if material.detail.w > 0.5 {
        emissive_tex = textureSample(emissive_map, material_sampler, in.uv).rgb;
    }
    var n_ts = nmap.xyz * 2.0 - 1.0;
    n_ts = vec3<f32>(n_ts.xy * material.params.w, n_ts.z);
    let d_raw = detail.xyz * 2.0 - 1.0;
    let blended = normalize(vec3<f32>(n_ts.xy + d_raw.xy * material.detail.z, n_ts.z * max(d_raw.z, 1e-3)));
    let detail_mod = 2.0 * detail.a;
    var s: ForwardSurface;
    s.p = in.view_pos;
    s.n = normalize(t * blended.x + b * blended.y + n * blended.z);
    s.v = normalize(-in.view_pos);
    s.albedo = clamp(diffuse.rgb * material.diffuse_color.rgb * detail_mod, vec3<f32>(0.0), vec3<f32>(1.0));
    s.emissive = clamp(diffuse.a * material.emissive.w + luminance(material.emissive.rgb * emissive_tex), 0.0, 1.0);
    s.specular = material.params.x * clamp(0.5 * detail_mod, 0.0, 1.0);
    // The G-buffer stores the exponent as its 2-bit index; decode it the same way.
    s.exponent = phong_exponent(pack_phong(0.0, u32(material.params.y)));
    s.opacity = clamp(material.diffuse_color.a * select(1.0, diffuse.a, material.alpha.y > 0.5), 0.0, 1.0);
    return s;
}

// (rgb diffuse, a specular) of a point (is_spot false) or spot light, zero out of range.
fn local_light(s: ForwardSurface, l: Light, is_spot: bool) -> vec4<f32> {
    let to = l.position.xyz - s.p;
    let d = length(to);
    if d >= l.position.w {
        return vec4<f32>(0.0);
    }
    let dir = to / max(d, 1e-6);
    var c = l.color.rgb * light_falloff(l, d);
    if is_spot {
        c = c * spot_cone(l, dir);
    }
    return blinn_phong_terms(s.n, s.v, dir, c, s.specular, s.exponent);
}

fn directional_light(s: ForwardSurface, l: Light) -> vec4<f32> {
    return blinn_phong_terms(s.n, s.v, -l.direction.xyz, l.color.rgb, s.specular, s.exponent);
}

// The material pass's composition with no ambient occlusion (ao = 1):
// albedo × (light + ambient + emissive · 2) + specular.
fn compose(s: ForwardSurface, sum: vec4<f32>) -> vec3<f32> {
    return s.albedo * (sum.rgb + hemisphere_ambient(s.n) + vec3<f32>(s.emissive * 2.0)) + vec3<f32>(sum.a);
}

@fragment
fn fs_transparent(in: VsOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    let s = sample_surface(in, front);
    var sum = vec4<f32>(0.0);
    let points = min(near.counts.x, MAX_NEAR_LIGHTS);
    let spots_end = min(points + near.counts.y, MAX_NEAR_LIGHTS);
    let dirs_end = min(spots_end + near.counts.z, MAX_NEAR_LIGHTS);
    for (var i = 0u; i < dirs_end; i = i + 1u) {
        let l = near.lights[i];
        if i < spots_end {
            sum = sum + local_light(s, l, i >= points);
        } else {
            sum = sum + directional_light(s, l);
        }
    }
    // The G-buffer depth behind this fragment: the depth test (also done by the read-only depth
    // attachment where the adapter has one) and the soft fade over the last `near.params.x`
    // metres before the opaque surface.
    let scene_depth = textureLoad(g_depth, vec2<i32>(in.clip.xy), 0).r;
    var fade = 1.0;
    if scene_depth < 1.0 {
        let gap = in.view_pos.z - view_z_from_depth(scene_depth);
        fade = clamp(gap / max(near.params.x, 1e-4), 0.0, 1.0);
    }
    if in.clip.z >= scene_depth {
        fade = 0.0;
    }
    let alpha = s.opacity * fade;
    if alpha <= 0.0 {
        discard;
    }
    return vec4<f32>(compose(s, sum), alpha);
}

@fragment
fn fs_opaque(in: VsOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    let s = sample_surface(in, front);
    var sum = vec4<f32>(0.0);
    let spots_end = all_counts.points + all_counts.spots;
    for (var i = 0u; i < all_counts.points; i = i + 1u) {
        sum = sum + local_light(s, all_lights[i], false);
    }
    for (var i = all_counts.points; i < spots_end; i = i + 1u) {
        sum = sum + local_light(s, all_lights[i], true);
    }
    for (var i = spots_end; i < spots_end + all_counts.directionals; i = i + 1u) {
        sum = sum + directional_light(s, all_lights[i]);
    }
    return vec4<f32>(compose(s, sum), 1.0);
}
