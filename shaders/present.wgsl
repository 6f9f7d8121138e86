// present.wgsl — the finished frame onto the window (client/src/render/passes/present.rs): a
// pixel-exact copy of the sRGB output frame (HUD included) into the swapchain image (scaled up,
// nearest texel, when the frame is smaller: the low graphics preset), whose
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
    let size = vec2<i32>(textureDimensions(frame_image));
    let texel = min(vec2<i32>(in.uv * vec2<f32>(size)), size - vec2<i32>(1));
    return vec4<f32>(textureLoad(frame_image, texel, 0).rgb, 1.0);
}
