// gbuffer.wgsl — the G-buffer pass (client/src/render/passes/gbuffer.rs): every visible opaque
// surface once, no lighting. Normal + parallax mapping, and the detail map at UV × detail_scale
// perturbing diffuse, normal and gloss. MASK materials are alpha-tested (discarded below the
// cutoff); BLEND materials never come here (the forward pass draws them).
//
// group 0: Frame (common.wgsl)
// groups 1 and 2, vertex buffer 0: the objects, the material and scene::Vertex
//          (common_mesh.wgsl)
// entry points: vs_main (rigid), vs_skinned (vertex buffer 1 and the object's joint palette);
//              fs_main (OPAQUE: no discard anywhere, so the rasteriser can depth-test before
//               shading) and fs_masked (MASK: the alpha test's discard)
// targets: 0 albedo+emissive (Rgba8Unorm), 1 normals (Rgba16Float: oct shading, oct plane; view
//          space), 2 velocity (Rg16Float, screen uv), 3 phong packed (R8Unorm)

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) view_pos: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) tangent: vec4<f32>,
    @location(3) uv: vec2<f32>,
    @location(4) cur_clip: vec4<f32>,
    @location(5) prev_clip: vec4<f32>,
};

// One vertex through `model` (and last frame's `prev_model`, for its velocity).
fn vertex(model: mat4x4<f32>, prev_model: mat4x4<f32>, v: VsIn) -> VsOut {
    let world = model * vec4<f32>(v.position, 1.0);
    let prev_world = prev_model * vec4<f32>(v.position, 1.0);
    let view_pos = frame.view * world;
    var out: VsOut;
    out.clip = frame.proj * view_pos;
    out.view_pos = view_pos.xyz;
    out.normal = (frame.view * (model * vec4<f32>(v.normal, 0.0))).xyz;
    out.tangent = vec4<f32>((frame.view * (model * vec4<f32>(v.tangent.xyz, 0.0))).xyz, v.tangent.w);
    out.uv = v.uv;
    out.cur_clip = out.clip;
    out.prev_clip = frame.prev_view_proj * prev_world;
    return out;
}

@vertex
fn vs_main(v: VsIn) -> VsOut {
    let object = objects[v.instance];
    return vertex(object.model, object.prev_model, v);
}

// Skinned meshes: the object's model times the vertex's skinning matrix, this frame's and last
// frame's, so the velocity buffer holds the skinned motion too.
@vertex
fn vs_skinned(s: VsSkinIn) -> VsOut {
    let object = objects[s.instance];
    let v = VsIn(s.position, s.normal, s.tangent, s.uv, s.instance);
    let skin = skin_matrix(object, s.joint, s.weight, false);
    let prev_skin = skin_matrix(object, s.joint, s.weight, true);
    return vertex(object.model * skin, object.prev_model * prev_skin, v);
}

struct GbufferOut {
    @location(0) albedo: vec4<f32>,
    @location(1) normals: vec4<f32>,
    @location(2) velocity: vec2<f32>,
    @location(3) material: f32,
};

// One G-buffer surface and its opacity (for the alpha test). Every map is sampled; the material
// block's flags select the neutral value where a material has no such map: without a height
// map there is no parallax shift, without a detail map no perturbation.
struct Shaded {
    out: GbufferOut,
    opacity: f32,
};

fn shade(in: VsOut, front: bool) -> Shaded {
    var n = normalize(in.normal);
    if !front {
        n = -n;
    }
    var t = in.tangent.xyz - n * dot(n, in.tangent.xyz);
    t = t / max(length(t), 1e-8);
    let b = cross(n, t) * select(-1.0, 1.0, in.tangent.w >= 0.0);

    // Parallax mapping with offset limiting: the relief height at the surface point shifts
    // the lookup away from the eye (u runs along t, v along -b). UV units per metre on this
    // surface come from the screen-space derivatives (the relief depth is in metres).
    //
    // No `if` here depends on the material block alone: on lavapipe such branches made this
    // pass cost about twice as much (measured 20 → 9 ms at 640×360 for the arena, whose
    // materials alternate every frame; likely its uniform inlining re-specialising the shader
    // per bound material). So every map is sampled (absent maps are bound as neutral 1×1
    // textures) and the material's flags pick the results with `select`.
    let height_scale = material.params.z;
    let dpx = dpdx(in.view_pos);
    let dpy = dpdy(in.view_pos);
    let dux = dpdx(in.uv);
    let duy = dpdy(in.uv);
    let area_world = length(cross(dpx, dpy));
    let area_uv = abs(dux.x * duy.y - dux.y * duy.x);
    let uv_per_metre = sqrt(area_uv / max(area_world, 1e-20));
    let v = normalize(-in.view_pos);
    let v_ts = vec3<f32>(dot(v, t), dot(v, b), dot(v, n));
    let dir_uv = vec2<f32>(-v_ts.x, v_ts.y) / max(v_ts.z, 0.35) * uv_per_metre * height_scale;
    let h = textureSample(normal_map, material_sampler, in.uv).a;
    let uv_p = select(in.uv, in.uv + dir_uv * (1.0 - h), height_scale > 0.0);

    let diffuse = textureSample(diffuse_map, material_sampler, uv_p);
    let nmap = textureSample(normal_map, material_sampler, uv_p).xyz * 2.0 - 1.0;
    let n_ts = select(
        vec3<f32>(0.0, 0.0, 1.0),
        vec3<f32>(nmap.xy * material.params.w, nmap.z),
        material.params.w != 0.0,
    );
    // The detail map's neutral value: flat normal, modulation 1.
    let detail = select(
        vec4<f32>(0.5, 0.5, 1.0, 0.5),
        textureSample(detail_map, material_sampler, uv_p * material.detail.x),
        material.detail.z > 0.0,
    );
    let emissive_tex = select(
        vec3<f32>(1.0),
        textureSample(emissive_map, material_sampler, uv_p).rgb,
        material.detail.w > 0.5,
    );

    // Tangent-space normal, perturbed by the detail normal (whiteout blend).
    let d_raw = detail.xyz * 2.0 - 1.0;
    let d_ts = vec3<f32>(d_raw.xy * material.detail.z, d_raw.z);
    let blended = normalize(vec3<f32>(n_ts.xy + d_ts.xy, n_ts.z * max(d_ts.z, 1e-3)));
    let shading_n = normalize(t * blended.x + b * blended.y + n * blended.z);

    // Detail alpha modulates diffuse and gloss around 1 (2·a); the gloss G defaults to 0.5.
    let detail_mod = 2.0 * detail.a;
    let albedo = clamp(diffuse.rgb * material.diffuse_color.rgb * detail_mod, vec3<f32>(0.0), vec3<f32>(1.0));
    let gloss = clamp(0.5 * detail_mod, 0.0, 1.0);
    let emissive = clamp(diffuse.a * material.emissive.w + luminance(material.emissive.rgb * emissive_tex), 0.0, 1.0);

    let cur = in.cur_clip.xy / in.cur_clip.w;
    let prev = in.prev_clip.xy / max(in.prev_clip.w, 1e-6);
    var s: Shaded;
    s.out.albedo = vec4<f32>(albedo, emissive);
    s.out.normals = vec4<f32>(oct_encode(shading_n), oct_encode(n));
    s.out.velocity = (cur - prev) * vec2<f32>(0.5, -0.5);
    s.out.material = pack_phong(material.params.x * gloss, u32(material.params.y));
    s.opacity = material.diffuse_color.a * select(1.0, diffuse.a, material.alpha.y > 0.5);
    return s;
}

@fragment
fn fs_main(in: VsOut, @builtin(front_facing) front: bool) -> GbufferOut {
    return shade(in, front).out;
}

// glTF MASK: fragments less opaque than the cutoff are not surfaces.
@fragment
fn fs_masked(in: VsOut, @builtin(front_facing) front: bool) -> GbufferOut {
    let s = shade(in, front);
    if s.opacity < material.alpha.x {
        discard;
    }
    return s.out;
}
