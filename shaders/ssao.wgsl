// ssao.wgsl — screen-space ambient occlusion (thesis §7.6, client/src/render/passes/ssao.rs),
// at half resolution, then a separable bilateral filter.
//
// fs_ao: for each half-resolution pixel, the view-space position (from depth) and plane
// normal; N rays from a fixed kernel reflected about a per-pixel random vector; a ray pointing
// into the surface is flipped (sign(dot(ray, normal))); the ray end is projected and the depth
// buffer sampled there; when the sampled surface is in front of the ray end by more than the
// threshold (and the sampled surface rises above the fragment's tangent plane, which removes
// grazing-angle self-occlusion), occlusion += (1 + depthWeight)·(1 − smoothstep(minDist,
// maxDist, diff²)). Rays
// leaving the screen are ignored and the others weigh more (divided by the rays inside);
// ao = max(0, 1 − borderAdjust·|occ|^strength). Output rg = (ao, view z).
// fs_blur_h / fs_blur_v: bilateral filter: Gaussian spatial weights times 1/(1 + diff) of the
// normalised depth difference, 0 past 0.5. h writes (ao, z), v writes the final AO (r).
//
// group 0: Frame
// group 1: G-buffer (common_gbuffer.wgsl)
// group 2: binding 0 SsaoParams; binding 1 the (ao, z) texture being filtered (unfilterable)

struct SsaoParams {
    // radius (m), min_dist (m²), max_dist (m²), threshold (m)
    a: vec4<f32>,
    // depth_weight, depth_weight_distance (m), border_adjust, strength
    b: vec4<f32>,
    // sample count, filter radius (texels), filter depth sensitivity, 0
    c: vec4<f32>,
};

@group(2) @binding(0) var<uniform> params: SsaoParams;
@group(2) @binding(1) var ao_input: texture_2d<f32>;

const K0: vec3<f32> = vec3<f32>(0.0534, 0.1437, 0.0000);
const K1: vec3<f32> = vec3<f32>(0.3928, -0.0262, 0.1434);
const K2: vec3<f32> = vec3<f32>(-0.2063, 0.1019, -0.0365);
const K3: vec3<f32> = vec3<f32>(-0.5087, -0.4000, -0.2948);
const K4: vec3<f32> = vec3<f32>(0.0114, 0.1237, -0.1301);
const K5: vec3<f32> = vec3<f32>(0.2221, -0.1724, -0.4747);
const K6: vec3<f32> = vec3<f32>(-0.0797, 0.0586, 0.2966);
const K7: vec3<f32> = vec3<f32>(-0.3008, -0.7289, 0.4278);
const K8: vec3<f32> = vec3<f32>(-0.0702, 0.1327, 0.0643);
const K9: vec3<f32> = vec3<f32>(-0.4377, -0.0904, 0.1807);
const K10: vec3<f32> = vec3<f32>(0.2160, 0.0842, -0.1374);
const K11: vec3<f32> = vec3<f32>(0.5680, -0.5505, -0.1249);
const K12: vec3<f32> = vec3<f32>(0.1022, 0.1143, 0.1333);
const K13: vec3<f32> = vec3<f32>(0.1690, -0.2748, 0.5389);
const K14: vec3<f32> = vec3<f32>(-0.1668, 0.0227, -0.3211);
const K15: vec3<f32> = vec3<f32>(-0.0447, -0.9375, -0.3451);

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> FullscreenOut {
    return fullscreen(vi);
}

// A unit vector the kernel is reflected about, from a 4×4 tiled integer hash of the pixel
// (interleaved rotation: the filter removes the pattern).
fn rotation(px: vec2<u32>) -> vec3<f32> {
    let i = (px.x & 3u) | ((px.y & 3u) << 2u);
    var h = (i + 1u) * 2654435769u;
    h = (h ^ (h >> 15u)) * 2246822519u;
    h = h ^ (h >> 13u);
    let v = vec3<f32>(f32(h & 255u), f32((h >> 8u) & 255u), f32((h >> 16u) & 255u)) / 127.5 - 1.0;
    return v * inverseSqrt(max(dot(v, v), 1e-4));
}

// Rays per fragment: 8, 12 or 16, fixed per pipeline (the rays are unrolled below).
override SAMPLES: u32 = 8u;

// One ray of the kernel: (1 when it lands on the screen, its occlusion weight without the
// depth weight, which is common to all rays of a fragment).
fn ray(p: vec3<f32>, n: vec3<f32>, rvec: vec3<f32>, k: vec3<f32>) -> vec2<f32> {
    var r = reflect(k, rvec) * params.a.x;
    // Rays into the surface are flipped out of it.
    r = r * select(-1.0, 1.0, dot(r, n) >= 0.0);
    let q = p + r;
    // Perspective projection of q (symmetric frustum): ndc = q.xy / (-q.z · (1/P00, 1/P11)).
    let inv_w = 1.0 / max(-q.z, 1e-3);
    let suv = q.xy * inv_w * (vec2<f32>(0.5, -0.5) / frame.proj_params.xy) + vec2<f32>(0.5);
    // Rays leaving the screen are ignored (branch-free: they weigh 0).
    let valid = f32(all(suv >= vec2<f32>(0.0)) && all(suv < vec2<f32>(1.0)) && -q.z > 1e-3);
    let size = vec2<i32>(frame.screen.xy);
    let spx = clamp(vec2<i32>(suv * frame.screen.xy), vec2<i32>(0), size - vec2<i32>(1));
    let sz = view_z_from_depth(textureLoad(g_depth, spx, 0).r);
    let diff = sz - q.z;
    // The sampled surface (on q's view ray at depth sz) must also rise above the fragment's
    // tangent plane: on a flat surface seen at a grazing angle the depth difference alone is
    // pixel-footprint noise.
    let rise = dot(q * (-sz * inv_w) - p, n);
    let occluded = f32(diff > params.a.w && rise > params.a.w - 0.004 * q.z);
    // 1 − smoothstep(min, max, diff²), written out.
    let t = clamp((diff * diff - params.a.y) / max(params.a.z - params.a.y, 1e-6), 0.0, 1.0);
    return vec2<f32>(valid, valid * occluded * (1.0 - t * t * (3.0 - 2.0 * t)));
}

@fragment
fn fs_ao(in: FullscreenOut) -> @location(0) vec4<f32> {
    let half_px = vec2<u32>(in.position.xy);
    let size = vec2<i32>(frame.screen.xy);
    let coord = min(vec2<i32>(half_px) * 2, size - vec2<i32>(1));
    let d = textureLoad(g_depth, coord, 0).r;
    if d >= 1.0 {
        return vec4<f32>(1.0, -frame.params.y, 0.0, 1.0);
    }
    let uv = (vec2<f32>(coord) + vec2<f32>(0.5)) * frame.screen.zw;
    let p = view_pos_from_depth(uv, d);
    let n = oct_decode(textureLoad(g_normals, coord, 0).ba);
    let rvec = rotation(half_px);
    var acc = vec2<f32>(0.0);
    acc = acc + ray(p, n, rvec, K0) + ray(p, n, rvec, K1) + ray(p, n, rvec, K2) + ray(p, n, rvec, K3);
    acc = acc + ray(p, n, rvec, K4) + ray(p, n, rvec, K5) + ray(p, n, rvec, K6) + ray(p, n, rvec, K7);
    if SAMPLES >= 12u {
        acc = acc + ray(p, n, rvec, K8) + ray(p, n, rvec, K9) + ray(p, n, rvec, K10) + ray(p, n, rvec, K11);
    }
    if SAMPLES >= 16u {
        acc = acc + ray(p, n, rvec, K12) + ray(p, n, rvec, K13) + ray(p, n, rvec, K14) + ray(p, n, rvec, K15);
    }
    let depth_weight = params.b.x * clamp(-p.z / max(params.b.y, 1e-3), 0.0, 1.0);
    let occlusion = (1.0 + depth_weight) * acc.y / max(acc.x, 1.0);
    let ao = max(0.0, 1.0 - params.b.z * pow(abs(occlusion), params.b.w));
    return vec4<f32>(ao, p.z, 0.0, 1.0);
}

fn bilateral(center_px: vec2<i32>, step: vec2<i32>) -> vec2<f32> {
    let size = vec2<i32>(textureDimensions(ao_input));
    let c = textureLoad(ao_input, center_px, 0).rg;
    let radius = i32(clamp(params.c.y, 0.0, 6.0));
    let sensitivity = params.c.z / max(abs(c.y), 1.0);
    var sum = c.x;
    var weight = 1.0;
    let sigma2 = 2.0 * max(f32(radius) * 0.6, 0.5) * max(f32(radius) * 0.6, 0.5);
    for (var k = 1; k <= radius; k = k + 1) {
        let g = exp(-f32(k * k) / sigma2);
        for (var s = -1; s <= 1; s = s + 2) {
            let px = clamp(center_px + step * k * s, vec2<i32>(0), size - vec2<i32>(1));
            let v = textureLoad(ao_input, px, 0).rg;
            let diff = abs(v.y - c.y) * sensitivity;
            let w = select(g / (1.0 + diff), 0.0, diff > 0.5);
            sum = sum + v.x * w;
            weight = weight + w;
        }
    }
    return vec2<f32>(sum / weight, c.y);
}

@fragment
fn fs_blur_h(in: FullscreenOut) -> @location(0) vec4<f32> {
    return vec4<f32>(bilateral(vec2<i32>(in.position.xy), vec2<i32>(1, 0)), 0.0, 1.0);
}

@fragment
fn fs_blur_v(in: FullscreenOut) -> @location(0) vec4<f32> {
    return vec4<f32>(bilateral(vec2<i32>(in.position.xy), vec2<i32>(0, 1)).x, 0.0, 0.0, 1.0);
}
