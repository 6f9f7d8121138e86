// tonemap.wgsl — HDR → display (client/src/render/passes/tonemap.rs): exposure, then a filmic
// curve (`filmic_tonemap` in common.wgsl, a rational fit of the ACES reference rendering
// transform), written to an sRGB target (the hardware encodes). Used when edge AA is off; with
// edge AA on, that pass tonemaps as it reads the HDR frame.
//
// group 0: Frame (params.z = exposure)
// group 1: binding 0 the HDR frame (unfilterable, read with textureLoad)
// output: Rgba8UnormSrgb

@group(1) @binding(0) var hdr_frame: texture_2d<f32>;

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> FullscreenOut {
    return fullscreen(vi);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4<f32> {
    let hdr = textureLoad(hdr_frame, vec2<i32>(in.position.xy), 0).rgb;
    return vec4<f32>(filmic_tonemap(hdr), 1.0);
}
