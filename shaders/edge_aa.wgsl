// edge_aa.wgsl — edge-detect anti-aliasing (thesis §7, SPEC §5; client/src/render/passes/
// edge_aa.rs): deferred shading cannot use hardware MSAA, so geometric edges are found in the
// G-buffer and only they are smoothed. An edge is a depth discontinuity (the relative view-depth
// difference to a 4-neighbour above a threshold) or a crease (a break in the depth slope: the
// second difference of the depth-buffer value, which is affine in screen space on any plane);
// its strength blends the pixel toward a small blur of its cross (the 3×3 tent without corners).
// Tonemapping is folded in: the pass reads the HDR frame and puts every texel it uses through
// the display transform (`filmic_tonemap`), so the frame is not written and read again as a
// separate tonemapped target; the blend happens in display-linear space as before, and the
// sRGB output target encodes. The whole test reads only the depth cross: five loads (no gather,
// which GLES 3.0 lacks).
//
// group 0: Frame
// group 1: G-buffer (common_gbuffer.wgsl)
// group 2: binding 0 EdgeParams, binding 1 HDR frame (unfilterable, read with textureLoad)
// output: Rgba8UnormSrgb

struct EdgeParams {
    // relative depth threshold, normal dot threshold, strength, 0
    a: vec4<f32>,
};

@group(2) @binding(0) var<uniform> params: EdgeParams;
@group(2) @binding(1) var hdr: texture_2d<f32>;

// The displayed (tonemapped, linear) colour of texel p.
fn display(p: vec2<i32>) -> vec4<f32> {
    return vec4<f32>(filmic_tonemap(textureLoad(hdr, p, 0).rgb), 1.0);
}

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> FullscreenOut {
    return fullscreen(vi);
}

// The 4-neighbourhood of pixel p: (+x, −x, +y, −y) in `n` and the centre in `centre`. Reads
// outside the frame repeat the border, which is never an edge.
struct Cross {
    n: vec4<f32>,
    centre: f32,
};

fn depth_at(p: vec2<i32>) -> f32 {
    let last = vec2<i32>(textureDimensions(g_depth)) - vec2<i32>(1);
    return textureLoad(g_depth, clamp(p, vec2<i32>(0), last), 0).r;
}

fn depth_cross(p: vec2<i32>) -> Cross {
    return Cross(
        vec4<f32>(
            depth_at(p + vec2<i32>(1, 0)),
            depth_at(p - vec2<i32>(1, 0)),
            depth_at(p + vec2<i32>(0, 1)),
            depth_at(p - vec2<i32>(0, 1)),
        ),
        depth_at(p),
    );
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4<f32> {
    let p = vec2<i32>(in.position.xy);
    let c = display(p);
    let d = depth_cross(p);
    let dc = d.centre;
    // Sky against geometry is an edge; sky against sky is not.
    let sky_q = d.n >= vec4<f32>(1.0);
    let sky_c = dc >= 1.0;
    let sky_edge = vec4<f32>(sky_q != vec4<bool>(sky_c));
    // Relative view-depth difference without linearising each neighbour:
    // z = -P32 / (d + P22), so |zq − zc| / |zc| = |dc − dq| / |dq + P22|.
    let rel = abs(vec4<f32>(dc) - d.n) / max(abs(d.n + vec4<f32>(frame.proj_params.z)), vec4<f32>(1e-7));
    let depth_edge = step(vec4<f32>(params.a.x), rel);
    // Depth-buffer values are affine in screen space on a plane (1/z is), so a crease is a
    // break in the slope: the second difference z·Δ²(1/z) = Δ²d / (d + P22), per radian of
    // view angle the change of depth slope across the pixel, above the threshold (tan of the
    // crease angle), and a real one: the one-sided slopes differ by a good part of their size
    // (depth noise on a plane seen at a grazing angle does not). It marks both neighbours along
    // that axis; not at the border, where the clamped neighbour is the centre.
    let scale = max(abs(dc + frame.proj_params.z), 1e-7);
    let ahead = vec2<f32>(d.n.x, d.n.z) - vec2<f32>(dc);
    let behind = vec2<f32>(dc) - vec2<f32>(d.n.y, d.n.w);
    let bend = abs(ahead - behind);
    let pixel_angle = 2.0 * frame.proj_params.xy * frame.screen.zw;
    let sharp = step(vec2<f32>(params.a.y), bend / (scale * pixel_angle));
    let real = step(vec2<f32>(0.3), bend / max(abs(ahead) + abs(behind), vec2<f32>(1e-12)));
    let last = vec2<i32>(frame.screen.xy) - vec2<i32>(1);
    let inner = select(vec2<f32>(0.0), vec2<f32>(1.0), (p > vec2<i32>(0)) & (p < last));
    let crease = sharp * real * inner * 0.5;
    // A depth jump is an edge only where the depth does not just continue its slope (a plane
    // seen at a grazing angle changes depth by more than the threshold per pixel).
    let geometric = max(depth_edge * real.xxyy, crease.xxyy);
    let either_sky = select(sky_q, vec4<bool>(true), sky_c);
    let edges = select(geometric, sky_edge, either_sky);
    let edge = dot(edges, vec4<f32>(1.0));
    if edge <= 0.0 {
        return c;
    }
    let texel = frame.screen.zw;
    // The 3×3 tent without its corners (centre 2/6, each 4-neighbour 1/6), from plain loads
    // of the HDR frame, each tonemapped (only edge pixels get here).
    let size = vec2<i32>(frame.screen.xy) - vec2<i32>(1);
    let blur = (2.0 * c
        + display(min(p + vec2<i32>(1, 0), size))
        + display(max(p - vec2<i32>(1, 0), vec2<i32>(0)))
        + display(min(p + vec2<i32>(0, 1), size))
        + display(max(p - vec2<i32>(0, 1), vec2<i32>(0)))) / 6.0;
    let w = clamp(edge * 0.5, 0.0, 1.0) * params.a.z;
    return mix(c, blur, w);
}
