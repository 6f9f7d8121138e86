// common_objects.wgsl — the drawn objects, the prelude of every pass that draws the scene's
// meshes (gbuffer.wgsl, forward.wgsl with common_mesh.wgsl after it, shadow.wgsl; compiled
// after common.wgsl, see client/src/render/framework/shader.rs):
// group 1: binding 0 objects: array<Object> (model and previous-frame model, joint palette),
//          indexed by instance_index (the draw's first instance); binding 1 joints: the frame's
//          joint palettes (each skinned object's matrices, then as many of last frame's)
// skinned meshes: vertex buffer 1, scene::SkinVertex (joints, weights), read with the rest of
//          the vertex as VsSkinIn by the `vs_skinned` entry points

struct Object {
    model: mat4x4<f32>,
    prev_model: mat4x4<f32>,
    // first joint palette entry, joint count (0: rigid), 0, 0
    skin: vec4<u32>,
};

@group(1) @binding(0) var<storage, read> objects: array<Object>;
@group(1) @binding(1) var<storage, read> joints: array<mat4x4<f32>>;

struct VsSkinIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) tangent: vec4<f32>,
    @location(3) uv: vec2<f32>,
    @location(4) joint: vec4<u32>,
    @location(5) weight: vec4<f32>,
    @builtin(instance_index) instance: u32,
};

// The skinning matrix of a vertex of `object` (this frame's palette, or last frame's when
// `previous`): its joints' matrices blended by its weights; the weights' shortfall from 1 stays
// rigid (a vertex no joint moves has weights 0 and keeps its bind position).
fn skin_matrix(object: Object, joint: vec4<u32>, weight: vec4<f32>, previous: bool) -> mat4x4<f32> {
    let count = object.skin.y;
    let last = max(count, 1u) - 1u;
    let base = object.skin.x + select(0u, count, previous);
    let rest = 1.0 - (weight.x + weight.y + weight.z + weight.w);
    let identity = mat4x4<f32>(
        vec4<f32>(1.0, 0.0, 0.0, 0.0),
        vec4<f32>(0.0, 1.0, 0.0, 0.0),
        vec4<f32>(0.0, 0.0, 1.0, 0.0),
        vec4<f32>(0.0, 0.0, 0.0, 1.0),
    );
    if count == 0u {
        return identity;
    }
    // Joints with no weight are not read: most vertices of a character have one or two, and a
    // palette read costs more than the arithmetic (on a CPU rasteriser, several times more).
    var m = identity * rest;
    if weight.x > 0.0 {
        m += joints[base + min(joint.x, last)] * weight.x;
    }
    if weight.y > 0.0 {
        m += joints[base + min(joint.y, last)] * weight.y;
    }
    if weight.z > 0.0 {
        m += joints[base + min(joint.z, last)] * weight.z;
    }
    if weight.w > 0.0 {
        m += joints[base + min(joint.w, last)] * weight.w;
    }
    return m;
}
