// common_gbuffer.wgsl — the G-buffer read bindings, the prelude of every pass that reads the
// G-buffer (compiled after common.wgsl; see client/src/render/framework/shader.rs). Group 1,
// exactly as `SharedLayouts::gbuffer` (client/src/render/targets.rs):
//   binding 0 albedo_emissive  texture_2d<f32>   (rgb albedo, a emissive)
//   binding 1 normals          texture_2d<f32>   (rg oct shading normal, ba oct plane normal; view space)
//   binding 2 velocity         texture_2d<f32>   (rg screen-uv motion since the previous frame)
//   binding 3 material         texture_2d<f32>   (r phong packed: 6 bits specular, 2 bits exponent)
//   binding 4 depth            texture_2d<f32>   (r: the depth buffer, bound as unfilterable float)
// All are read with textureLoad (no filtering). Depth is a float texture, not texture_depth_2d,
// because GLSL has no texelFetch on depth samplers: one binding works on every backend.

@group(1) @binding(0) var g_albedo: texture_2d<f32>;
@group(1) @binding(1) var g_normals: texture_2d<f32>;
@group(1) @binding(2) var g_velocity: texture_2d<f32>;
@group(1) @binding(3) var g_material: texture_2d<f32>;
@group(1) @binding(4) var g_depth: texture_2d<f32>;
