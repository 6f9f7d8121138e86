// skybox.wgsl — the sky where nothing was drawn (SPEC §5; client/src/render/passes/skybox.rs).
// A fullscreen triangle at the far plane, depth-tested (less-equal, no writes) against the
// G-buffer depth, so it shades exactly the pixels whose depth is still 1. The sky is analytic:
// a zenith-to-horizon gradient, a darker ground below the horizon, and the sun's disc and glow
// toward the directional light. HDR linear output into the frame, and the sky's screen
// velocity into the G-buffer velocity target (which the G-buffer pass cleared to zero there):
// the far-plane direction seen through this frame's and the previous frame's view-projection,
// so a turning camera motion-blurs the sky as it does the geometry (translation moves nothing
// at infinity).
//
// group 0: Frame
// group 1: binding 0 SkyParams

struct SkyParams {
    // direction toward the sun (xyz, unit), sun disc intensity
    sun_dir: vec4<f32>,
    // sun colour (rgb), cos of the disc's angular radius
    sun_color: vec4<f32>,
    zenith: vec4<f32>,
    horizon: vec4<f32>,
    ground: vec4<f32>,
};

@group(1) @binding(0) var<uniform> sky: SkyParams;

// The view ray through a pixel and the previous frame's clip position of its direction are
// both linear in ndc, so the vertex shader computes them at the fullscreen triangle's corners
// and the rasteriser interpolates them exactly (w = 1 everywhere); a pixel only normalises.
struct SkyVsOut {
    @builtin(position) position: vec4<f32>,
    // world direction through the pixel (unnormalised)
    @location(0) dir: vec3<f32>,
    // the same direction through the previous view-projection (clip space, w unnormalised)
    @location(1) prev_clip: vec4<f32>,
    @location(2) ndc: vec2<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> SkyVsOut {
    let f = fullscreen(vi);
    var out: SkyVsOut;
    out.position = vec4<f32>(f.position.xy, 1.0, 1.0);
    out.ndc = f.position.xy;
    let ray = vec3<f32>(f.position.x * frame.proj_params.x, f.position.y * frame.proj_params.y, -1.0);
    out.dir = (frame.inv_view * vec4<f32>(ray, 0.0)).xyz;
    out.prev_clip = frame.prev_view_proj * vec4<f32>(out.dir, 0.0);
    return out;
}

struct SkyOut {
    @location(0) color: vec4<f32>,
    // screen-uv motion since the previous frame (the G-buffer convention)
    @location(1) velocity: vec2<f32>,
};

// Screen-uv motion of the sky at this pixel (ndc): where the previous view-projection put the
// same direction (`prev`, its clip position). Zero when it was behind the previous camera (a
// turn of 90° or more in one frame has no meaningful blur direction).
fn sky_velocity(prev: vec4<f32>, ndc: vec2<f32>) -> vec2<f32> {
    if prev.w <= 1e-6 {
        return vec2<f32>(0.0);
    }
    return (ndc - prev.xy / prev.w) * vec2<f32>(0.5, -0.5);
}

@fragment
fn fs_main(in: SkyVsOut) -> SkyOut {
    let dir = normalize(in.dir);
    let up = dir.y;
    var c: vec3<f32>;
    if up >= 0.0 {
        c = mix(sky.horizon.rgb, sky.zenith.rgb, pow(up, 0.45));
    } else {
        c = mix(sky.horizon.rgb, sky.ground.rgb, sqrt(min(-up * 4.0, 1.0)));
    }
    // The glow's powers by squaring: s⁸ and s⁶⁴.
    let s = max(dot(dir, sky.sun_dir.xyz), 0.0);
    let s2 = s * s;
    let s4 = s2 * s2;
    let s8 = s4 * s4;
    let s16 = s8 * s8;
    let s32 = s16 * s16;
    let glow = s32 * s32 * 0.6 + s8 * 0.15;
    let cos_sun = dot(dir, sky.sun_dir.xyz);
    let disc = smoothstep(sky.sun_color.w - 0.0004, sky.sun_color.w, cos_sun) * sky.sun_dir.w;
    c = c + sky.sun_color.rgb * (glow + disc) * step(-0.02, up);
    var out: SkyOut;
    out.color = vec4<f32>(c, 1.0);
    out.velocity = sky_velocity(in.prev_clip, in.ndc);
    return out;
}
