// particles.wgsl — camera-facing particle quads drawn forward into the HDR frame after the
// material pass (client/src/render/passes/particles.rs), with soft depth fade: each fragment
// reads the G-buffer depth and fades out as the particle nears the surface behind it (and is
// hidden behind it). Premultiplied output, so alpha 0 is additive (sparks) and alpha 1
// blends over (smoke): blend (One, OneMinusSrcAlpha).
//
// group 0: Frame
// group 1: G-buffer (common_gbuffer.wgsl)
// group 2: binding 0 ParticleParams
// vertex buffer 0 (per instance): location 0 position.xyz + half size, 1 colour, 2 blend

struct ParticleParams {
    // soft fade distance (m), 0, 0, 0
    a: vec4<f32>,
};

@group(2) @binding(0) var<uniform> params: ParticleParams;

struct Instance {
    @location(0) position_size: vec4<f32>,
    @location(1) color: vec4<f32>,
    @location(2) blend: f32,
};

struct VsOut {
    @builtin(position) position: vec4<f32>,
    @location(0) corner: vec2<f32>,
    @location(1) color: vec4<f32>,
    @location(2) view_z: f32,
    @location(3) blend: f32,
};

@vertex
fn vs_main(@builtin(vertex_index) vi: u32, inst: Instance) -> VsOut {
    // Triangle strip: (-1,-1) (1,-1) (-1,1) (1,1).
    let corner = vec2<f32>(f32(vi & 1u) * 2.0 - 1.0, f32((vi >> 1u) & 1u) * 2.0 - 1.0);
    let centre = frame.view * vec4<f32>(inst.position_size.xyz, 1.0);
    let p = centre + vec4<f32>(corner * inst.position_size.w, 0.0, 0.0);
    var out: VsOut;
    out.position = frame.proj * p;
    out.corner = corner;
    out.color = inst.color;
    out.view_z = centre.z;
    out.blend = inst.blend;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let r2 = dot(in.corner, in.corner);
    if r2 >= 1.0 {
        discard;
    }
    let shape = (1.0 - r2) * (1.0 - r2);
    let d = textureLoad(g_depth, vec2<i32>(in.position.xy), 0).r;
    var fade = 1.0;
    if d < 1.0 {
        // Positive while the particle is in front of the surface.
        let gap = in.view_z - view_z_from_depth(d);
        fade = clamp(gap / max(params.a.x, 1e-3), 0.0, 1.0);
    }
    let a = clamp(in.color.a, 0.0, 1.0) * shape * fade;
    if a <= 0.0 {
        discard;
    }
    return vec4<f32>(max(in.color.rgb, vec3<f32>(0.0)) * a, a * clamp(in.blend, 0.0, 1.0));
}
