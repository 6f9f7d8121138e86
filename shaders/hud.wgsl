// hud.wgsl — the HUD overlay (client/src/render/passes/hud.rs): instanced parallelograms in
// pixel coordinates, textured from the built-in font atlas (glyphs) or its solid cell (shapes),
// alpha-blended over the final frame.
//
// group 0: Frame (screen size)
// group 1: binding 0 font atlas (R8Unorm, filterable), 1 nearest sampler
// vertex buffer 0 (per instance): origin, axis_x, axis_y (pixels), uv_min, uv_max (0..1), colour

@group(1) @binding(0) var font_atlas: texture_2d<f32>;
@group(1) @binding(1) var font_sampler: sampler;

struct Quad {
    @location(0) origin: vec2<f32>,
    @location(1) axis_x: vec2<f32>,
    @location(2) axis_y: vec2<f32>,
    @location(3) uv_min: vec2<f32>,
    @location(4) uv_max: vec2<f32>,
    @location(5) color: vec4<f32>,
};

struct HudOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) color: vec4<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) vi: u32, q: Quad) -> HudOut {
    // Two triangles: (0,0) (1,0) (0,1) / (0,1) (1,0) (1,1).
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(0.0, 1.0),
        vec2<f32>(0.0, 1.0), vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0),
    );
    let c = corners[vi];
    let p = q.origin + q.axis_x * c.x + q.axis_y * c.y;
    var out: HudOut;
    out.position = vec4<f32>(p.x * frame.screen.z * 2.0 - 1.0, 1.0 - p.y * frame.screen.w * 2.0, 0.0, 1.0);
    out.uv = mix(q.uv_min, q.uv_max, c);
    out.color = q.color;
    return out;
}

@fragment
fn fs_main(in: HudOut) -> @location(0) vec4<f32> {
    let coverage = textureSampleLevel(font_atlas, font_sampler, in.uv, 0.0).r;
    return vec4<f32>(in.color.rgb, in.color.a * coverage);
}
