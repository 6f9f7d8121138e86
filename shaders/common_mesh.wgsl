// common_mesh.wgsl — the scene-mesh interface, the prelude of the passes that draw the scene's
// meshes with their materials (gbuffer.wgsl, forward.wgsl; compiled after common.wgsl and
// common_objects.wgsl, see client/src/render/framework/shader.rs):
// group 1: the objects (common_objects.wgsl)
// group 2: the material: binding 0 MaterialParams, 1 diffuse (rgb sRGB, a emissive), 2 normal
//          (xyz, a height), 3 detail (xyz normal, a diffuse/gloss modulation), 4 emissive (rgb
//          sRGB), 5 sampler
// vertex buffer 0: scene::Vertex (position, normal, tangent, uv) as VsIn; skinned meshes add
// vertex buffer 1 (common_objects.wgsl)

struct MaterialParams {
    diffuse_color: vec4<f32>,
    // rgb emissive factor, w = 1 when the diffuse alpha is emissive strength
    emissive: vec4<f32>,
    // specular, exponent index, height scale (m), normal scale
    params: vec4<f32>,
    // detail scale, detail height scale, detail normal strength (0 without a map),
    // 1 when there is an emissive map
    detail: vec4<f32>,
    // alpha-test cutoff (MASK; 0: none), 1 when the diffuse map's alpha is opacity
    alpha: vec4<f32>,
};

@group(2) @binding(0) var<uniform> material: MaterialParams;
@group(2) @binding(1) var diffuse_map: texture_2d<f32>;
@group(2) @binding(2) var normal_map: texture_2d<f32>;
@group(2) @binding(3) var detail_map: texture_2d<f32>;
@group(2) @binding(4) var emissive_map: texture_2d<f32>;
@group(2) @binding(5) var material_sampler: sampler;

struct VsIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) tangent: vec4<f32>,
    @location(3) uv: vec2<f32>,
    @builtin(instance_index) instance: u32,
};

