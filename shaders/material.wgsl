// material.wgsl — the material pass (client/src/render/passes/material.rs): combines the
// G-buffer albedo and emissive with the light buffer, the ambient light and the SSAO term with
// the thesis's weighting (§7.6):
//   directAtt = (7·ao + 3)·0.1
//   frag = albedo·(light·directAtt + ambient·ao + emissive·2) + specular·directAtt
// Sky pixels (depth = 1) are left black for the skybox pass.
//
// group 0: Frame
// group 1: G-buffer (common_gbuffer.wgsl)
// group 2: binding 0 light buffer (unfilterable), 1 ssao (half resolution, filterable),
//          2 linear clamp sampler
// output: the HDR frame (Rgba16Float)

@group(2) @binding(0) var light_buffer: texture_2d<f32>;
@group(2) @binding(1) var ssao_map: texture_2d<f32>;
@group(2) @binding(2) var linear_clamp: sampler;

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> FullscreenOut {
    return fullscreen(vi);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4<f32> {
    let coord = vec2<i32>(in.position.xy);
    let ao = textureSampleLevel(ssao_map, linear_clamp, in.uv, 0.0).r;
    let depth = textureLoad(g_depth, coord, 0).r;
    if depth >= 1.0 {
        return vec4<f32>(0.0, 0.0, 0.0, 1.0);
    }
    let ae = textureLoad(g_albedo, coord, 0);
    let light = textureLoad(light_buffer, coord, 0);
    let direct_att = (7.0 * ao + 3.0) * 0.1;
    let n = oct_decode(textureLoad(g_normals, coord, 0).rg);
    let color = ae.rgb * (light.rgb * direct_att + hemisphere_ambient(n) * ao + vec3<f32>(ae.a * 2.0))
        + vec3<f32>(light.a * direct_att);
    return vec4<f32>(color, 1.0);
}
