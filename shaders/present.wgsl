// present.wgsl — the finished frame onto the window (client/src/render/passes/present.rs): a
// pixel-exact copy of the sRGB output frame (HUD included) into the swapchain image, whose
// format the platform picks (BGRA or RGBA). The swapchain is viewed through its sRGB format, so
// the value read (decoded to linear) is encoded again on write: the window shows exactly the
// bytes a screenshot reads back.
//
// group 0: binding 0 the output frame (unfilterable, read with textureLoad)
// output: the swapchain's sRGB view

@group(0) @binding(0) var frame_image: texture_2d<f32>;

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> FullscreenOut {
    return fullscreen(vi);
}

@fragment
fn fs_main(in: FullscreenOut) -> @location(0) vec4<f32> {
    return vec4<f32>(textureLoad(frame_image, vec2<i32>(in.position.xy), 0).rgb, 1.0);
}
