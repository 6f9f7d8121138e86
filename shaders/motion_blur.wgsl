// motion_blur.wgsl — per-pixel velocity-direction blur (thesis §7.8 upgraded, SPEC §5;
// client/src/render/passes/motion_blur.rs). The G-buffer velocity is the screen-uv motion since
// the previous frame; scaled by the shutter fraction and clamped to a maximum length, the
// frame is averaged along it, centred on the pixel. The tap count follows the blur length (one
// tap per ~2 px, at most MAX_TAPS), so still pixels (under half a pixel of blur) cost one load.
// Taps are plain loads of the nearest texel to points evenly spread along the blur (on
// lavapipe a filtered tap of the HDR frame costs several loads; along a line ~2 px apart the
// nearest texels average to the same smear). Sky pixels carry the camera-rotation velocity the
// skybox pass writes (zero when the skybox is off).
//
// group 0: Frame
// group 1: G-buffer (common_gbuffer.wgsl)
// group 2: binding 0 MotionParams, binding 1 HDR frame (unfilterable, read with textureLoad)

struct MotionParams {
    // shutter fraction, max blur length (px), 0, 0
    a: vec4<f32>,
};

@group(2) @binding(0) var<uniform> params: MotionParams;
@group(2) @binding(1) var hdr: texture_2d<f32>;

const MAX_TAPS: i32 = 8;

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> FullscreenOut {
    return fullscreen(vi);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4<f32> {
    let coord = vec2<i32>(in.position.xy);
    let v = textureLoad(g_velocity, coord, 0).rg;
    // Blur vector in pixels, clamped.
    var px = v * params.a.x * frame.screen.xy;
    let len = length(px);
    let max_len = params.a.y;
    if !(len > 0.5) {
        return textureLoad(hdr, coord, 0);
    }
    if len > max_len {
        px = px * (max_len / len);
    }
    let taps = clamp(i32(ceil(min(len, max_len) * 0.5)) + 1, 2, MAX_TAPS);
    let step = px / f32(taps - 1);
    // Pixel-space tap points (texel centres are at +0.5), floored to the texel they fall in.
    let start = in.position.xy - step * (0.5 * f32(taps - 1));
    let last = vec2<f32>(frame.screen.xy) - vec2<f32>(1.0);
    var sum = vec4<f32>(0.0);
    for (var i = 0; i < taps; i = i + 1) {
        let t = clamp(floor(start + step * f32(i)), vec2<f32>(0.0), last);
        sum = sum + textureLoad(hdr, vec2<i32>(t), 0);
    }
    return sum / f32(taps);
}
