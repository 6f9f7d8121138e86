// debug_view.wgsl — shows one G-buffer or support buffer in place of the final frame
// (client/src/render/passes/debug_view.rs).
//
// group 0: Frame
// group 1: G-buffer (common_gbuffer.wgsl)
// group 2: binding 0 light buffer (unfilterable), 1 ssao (filterable), 2 bloom (filterable),
//          3 linear clamp sampler, 4 DebugParams
// output: the final frame (Rgba8UnormSrgb; values below are display values, decoded to linear
//         before the sRGB store so the PNG holds them as written)

struct DebugParams {
    // 0 albedo, 1 normals, 2 depth, 3 velocity, 4 light, 5 ssao, 6 bloom
    mode: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
};

@group(2) @binding(0) var light_buffer: texture_2d<f32>;
@group(2) @binding(1) var ssao_map: texture_2d<f32>;
@group(2) @binding(2) var bloom_map: texture_2d<f32>;
@group(2) @binding(3) var linear_clamp: sampler;
@group(2) @binding(4) var<uniform> debug: DebugParams;

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> FullscreenOut {
    return fullscreen(vi);
}

fn srgb_to_linear(c: vec3<f32>) -> vec3<f32> {
    let lo = c / 12.92;
    let hi = pow((c + 0.055) / 1.055, vec3<f32>(2.4));
    return select(hi, lo, c <= vec3<f32>(0.04045));
}

fn display(c: vec3<f32>) -> vec3<f32> {
    return c / (vec3<f32>(1.0) + c);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4<f32> {
    let coord = vec2<i32>(in.position.xy);
    let depth = textureLoad(g_depth, coord, 0).r;
    var c = vec3<f32>(0.0);
    switch debug.mode {
        case 0u: {
            // Albedo is linear; the sRGB store turns it back into the texture's values.
            return vec4<f32>(textureLoad(g_albedo, coord, 0).rgb, 1.0);
        }
        case 1u: {
            if depth < 1.0 {
                c = oct_decode(textureLoad(g_normals, coord, 0).xy) * 0.5 + 0.5;
            }
        }
        case 2u: {
            if depth < 1.0 {
                let z = -view_z_from_depth(depth);
                c = vec3<f32>(1.0 - clamp(log2(z) / log2(frame.params.y), 0.0, 1.0));
            }
        }
        case 3u: {
            let v = textureLoad(g_velocity, coord, 0).xy;
            c = vec3<f32>(clamp(v * 20.0 + 0.5, vec2<f32>(0.0), vec2<f32>(1.0)), 0.5);
        }
        case 4u: {
            let l = textureLoad(light_buffer, coord, 0);
            c = display(l.rgb + vec3<f32>(l.a));
        }
        case 5u: {
            c = vec3<f32>(textureSampleLevel(ssao_map, linear_clamp, in.uv, 0.0).r);
        }
        default: {
            c = display(textureSampleLevel(bloom_map, linear_clamp, in.uv, 0.0).rgb);
        }
    }
    return vec4<f32>(srgb_to_linear(c), 1.0);
}
