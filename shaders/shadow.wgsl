// shadow.wgsl — spot-light shadow maps (client/src/render/passes/shadow.rs): depth only, one
// array layer per shadowed spot light.
//
// group 0: Frame (unused here, bound by convention)
// group 1: binding 0 objects, binding 1 joints (common_mesh.wgsl)
// group 2: binding 0 ShadowView (the light's world → clip), dynamic offset per layer
// vertex buffer 0: scene::Vertex (only the position is read); skinned meshes add vertex
// buffer 1: scene::SkinVertex (vs_skinned)

struct ShadowView {
    view_proj: mat4x4<f32>,
};

@group(2) @binding(0) var<uniform> shadow_view: ShadowView;

@vertex
fn vs_main(@location(0) position: vec3<f32>, @builtin(instance_index) instance: u32) -> @builtin(position) vec4<f32> {
    let world = objects[instance].model * vec4<f32>(position, 1.0);
    return shadow_view.view_proj * world;
}

@vertex
fn vs_skinned(s: VsSkinIn) -> @builtin(position) vec4<f32> {
    let object = objects[s.instance];
    let skin = skin_matrix(object, s.joint, s.weight, false);
    return shadow_view.view_proj * (object.model * skin * vec4<f32>(s.position, 1.0));
}
