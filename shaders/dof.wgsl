// dof.wgsl — depth of field from a blurred frame (SPEC §5; client/src/render/passes/dof.rs).
//
// fs_down: the HDR frame at quarter resolution (four bilinear taps = the 4×4 mean).
// fs_blur_h / fs_blur_v: 7-tap Gaussian at quarter resolution (taps half a texel apart): the
//   blurred frame.
// fs_main: per full-resolution pixel, the circle of confusion from the view distance:
//   coc = max_blur · smoothstep(0, 1, (|d − focus| − band) / transition)
// where focus is the set distance, or (auto focus) the distance at the centre of the screen;
// out = mix(sharp, blurred, coc), done by the blend unit in place on the HDR frame (the
// shader returns (blurred, coc); pixels in focus are discarded, so they cost one depth read).
// Sky pixels count as infinitely far.
//
// group 0: Frame
// group 1: G-buffer (common_gbuffer.wgsl)
// group 2: binding 0 DofParams, binding 1 source (filterable: the HDR frame for fs_down, the
//          previous blur step for the blurs, the blurred frame for fs_main), binding 2 linear
//          clamp

struct DofParams {
    // focus distance (m, < 0 = auto focus), in-focus half band (m), transition (m), max blur
    a: vec4<f32>,
};

@group(2) @binding(0) var<uniform> params: DofParams;
@group(2) @binding(1) var src: texture_2d<f32>;
@group(2) @binding(2) var linear_clamp: sampler;

struct DofVsOut {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
    // The focus distance (m), the same for every pixel: the set one, or (auto focus) what is
    // at the centre of the screen, read once per vertex instead of once per pixel.
    @location(1) @interpolate(flat) focus: f32,
};

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> DofVsOut {
    let f = fullscreen(vi);
    var out: DofVsOut;
    out.position = f.position;
    out.uv = f.uv;
    out.focus = params.a.x;
    if out.focus < 0.0 {
        out.focus = min(view_distance(vec2<i32>(frame.screen.xy * 0.5)), frame.params.y);
    }
    return out;
}

@fragment
fn fs_down(in: DofVsOut) -> @location(0) vec4<f32> {
    let texel = 1.0 / vec2<f32>(textureDimensions(src));
    // This quarter-resolution texel's 4×4 block: one bilinear tap at the shared corner of each
    // of its 2×2 sub-blocks.
    let o = floor(in.position.xy) * 4.0;
    return (textureSampleLevel(src, linear_clamp, (o + vec2<f32>(1.0, 1.0)) * texel, 0.0)
        + textureSampleLevel(src, linear_clamp, (o + vec2<f32>(3.0, 1.0)) * texel, 0.0)
        + textureSampleLevel(src, linear_clamp, (o + vec2<f32>(1.0, 3.0)) * texel, 0.0)
        + textureSampleLevel(src, linear_clamp, (o + vec2<f32>(3.0, 3.0)) * texel, 0.0)) * 0.25;
}

// Tap spacing in quarter-resolution texels: half a texel keeps the blur's width what it was at
// half resolution (σ ≈ 3 full-resolution pixels on top of the 4×4 mean).
const BLUR_STEP: f32 = 0.5;

fn blur7(uv: vec2<f32>, step: vec2<f32>) -> vec4<f32> {
    // Gaussian σ ≈ 1.5 texels folded into 4 bilinear taps plus the centre.
    var c = textureSampleLevel(src, linear_clamp, uv, 0.0) * 0.2270;
    c = c + (textureSampleLevel(src, linear_clamp, uv + step * 1.3846, 0.0)
        + textureSampleLevel(src, linear_clamp, uv - step * 1.3846, 0.0)) * 0.3162;
    c = c + (textureSampleLevel(src, linear_clamp, uv + step * 3.2308, 0.0)
        + textureSampleLevel(src, linear_clamp, uv - step * 3.2308, 0.0)) * 0.0703;
    return c;
}

@fragment
fn fs_blur_h(in: DofVsOut) -> @location(0) vec4<f32> {
    let texel = 1.0 / vec2<f32>(textureDimensions(src));
    return blur7(in.position.xy * texel, vec2<f32>(BLUR_STEP * texel.x, 0.0));
}

@fragment
fn fs_blur_v(in: DofVsOut) -> @location(0) vec4<f32> {
    let texel = 1.0 / vec2<f32>(textureDimensions(src));
    return blur7(in.position.xy * texel, vec2<f32>(0.0, BLUR_STEP * texel.y));
}

fn view_distance(coord: vec2<i32>) -> f32 {
    let d = textureLoad(g_depth, coord, 0).r;
    if d >= 1.0 {
        return 1e9;
    }
    return -view_z_from_depth(d);
}

@fragment
fn fs_main(in: DofVsOut) -> @location(0) vec4<f32> {
    let coord = vec2<i32>(in.position.xy);
    let dist = min(view_distance(coord), frame.params.y);
    let t = (abs(dist - in.focus) - params.a.y) / max(params.a.z, 1e-3);
    let coc = params.a.w * smoothstep(0.0, 1.0, t);
    if coc <= 0.0 {
        discard;
    }
    return vec4<f32>(textureSampleLevel(src, linear_clamp, in.uv, 0.0).rgb, coc);
}
