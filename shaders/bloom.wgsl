// bloom.wgsl — bloom (thesis §7.7, client/src/render/passes/bloom.rs).
//
// fs_bright: each quarter-resolution texel averages the 4×4 block of the HDR frame it covers
// (four bilinear taps, each the mean of 2×2 texels); luminance = dot(c, (0.3, 0.56, 0.2));
// weight = luminance − threshold; out = c · strength · weight where weight > 0, else 0.
// fs_blur_h / fs_blur_v: the 5×5 smoothing as two 5-tap binomial passes (1 4 6 4 1)/16.
// fs_add: the bloom buffer, bilinearly upsampled, added to the HDR frame (additive blend).
//
// group 0: Frame
// group 1: binding 0 BloomParams, binding 1 input texture (filterable), binding 2 linear clamp

struct BloomParams {
    // threshold, strength, 0, 0
    a: vec4<f32>,
};

@group(1) @binding(0) var<uniform> params: BloomParams;
@group(1) @binding(1) var src: texture_2d<f32>;
@group(1) @binding(2) var linear_clamp: sampler;

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> FullscreenOut {
    return fullscreen(vi);
}

// NaN and infinity become 0 so a single bad pixel cannot flood the bloom buffer.
fn sanitize(c: vec3<f32>) -> vec3<f32> {
    let ok = (c == c) & (abs(c) < vec3<f32>(65000.0));
    return select(vec3<f32>(0.0), c, ok);
}

@fragment
fn fs_bright(in: FullscreenOut) -> @location(0) vec4<f32> {
    let texel = 1.0 / vec2<f32>(textureDimensions(src));
    // Top-left full-resolution texel of this 4×4 block; taps at the centres of its 2×2 quads.
    let base = floor(in.position.xy) * 4.0;
    var c = vec3<f32>(0.0);
    c = c + textureSampleLevel(src, linear_clamp, (base + vec2<f32>(1.0, 1.0)) * texel, 0.0).rgb;
    c = c + textureSampleLevel(src, linear_clamp, (base + vec2<f32>(3.0, 1.0)) * texel, 0.0).rgb;
    c = c + textureSampleLevel(src, linear_clamp, (base + vec2<f32>(1.0, 3.0)) * texel, 0.0).rgb;
    c = c + textureSampleLevel(src, linear_clamp, (base + vec2<f32>(3.0, 3.0)) * texel, 0.0).rgb;
    c = sanitize(c * 0.25);
    let luminance = dot(c, vec3<f32>(0.3, 0.56, 0.2));
    let weight = luminance - params.a.x;
    if weight > 0.0 {
        return vec4<f32>(c * params.a.y * weight, 0.0);
    }
    return vec4<f32>(0.0);
}

fn blur5(uv: vec2<f32>, step: vec2<f32>) -> vec4<f32> {
    let c = textureSampleLevel(src, linear_clamp, uv, 0.0) * 6.0
        + (textureSampleLevel(src, linear_clamp, uv - step, 0.0)
            + textureSampleLevel(src, linear_clamp, uv + step, 0.0)) * 4.0
        + textureSampleLevel(src, linear_clamp, uv - 2.0 * step, 0.0)
        + textureSampleLevel(src, linear_clamp, uv + 2.0 * step, 0.0);
    return c * (1.0 / 16.0);
}

@fragment
fn fs_blur_h(in: FullscreenOut) -> @location(0) vec4<f32> {
    let texel = 1.0 / vec2<f32>(textureDimensions(src));
    return blur5(in.position.xy * texel, vec2<f32>(texel.x, 0.0));
}

@fragment
fn fs_blur_v(in: FullscreenOut) -> @location(0) vec4<f32> {
    let texel = 1.0 / vec2<f32>(textureDimensions(src));
    return blur5(in.position.xy * texel, vec2<f32>(0.0, texel.y));
}

@fragment
fn fs_add(in: FullscreenOut) -> @location(0) vec4<f32> {
    return vec4<f32>(textureSampleLevel(src, linear_clamp, in.uv, 0.0).rgb, 0.0);
}
