//! Golden images compared with NVIDIA FLIP, on each backend the CI renders with: Vulkan
//! (lavapipe) and GL (Mesa's llvmpipe through EGL, headless). Both compare against the same
//! golden under `tests/goldens/`, rendered on Vulkan; each backend has its own stated tolerance
//! ([`Tolerance::of`]). `UPDATE_GOLDENS=1` rewrites the goldens from the Vulkan render (the GL
//! tests then only compare). A failing comparison writes the rendered image and its FLIP error
//! map under the test's temporary directory and names them.
#![allow(dead_code)]

use std::path::PathBuf;

use engine_client::render::Backend;

/// How far a render may be from its golden: FLIP's mean and 99th percentile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerance {
    pub mean: f32,
    pub p99: f32,
}

impl Tolerance {
    /// Vulkan on lavapipe renders the goldens; its allowance covers other Mesa builds (a
    /// re-render on the same build reads exactly 0). GL on llvmpipe runs the same shaders
    /// translated to GLSL through the same rasteriser: against the Vulkan goldens at 320×180 its
    /// worst view read FLIP mean 0.00033 (the inside camera's final frame) and p99 0.0122 (the
    /// door camera's depth view, where GL's depth range rounds differently at silhouettes), so
    /// it is held to about three times that.
    pub fn of(backend: Backend) -> Self {
        match backend {
            Backend::Gl => Tolerance {
                mean: 0.001,
                p99: 0.03,
            },
            _ => Tolerance {
                mean: 0.002,
                p99: 0.05,
            },
        }
    }

    /// The loosest allowance of any backend (what a comparison must be able to exceed).
    pub fn loosest() -> Self {
        let all = [Tolerance::of(Backend::Vulkan), Tolerance::of(Backend::Gl)];
        Tolerance {
            mean: all.iter().map(|t| t.mean).fold(0.0, f32::max),
            p99: all.iter().map(|t| t.p99).fold(0.0, f32::max),
        }
    }
}

pub fn goldens_dir() -> PathBuf {
    // Run-time first: a binary built from another checkout sharing the target dir (CI) must
    // compare against this tree's goldens.
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")), PathBuf::from)
        .join("goldens")
}

/// Whether this run rewrites the goldens (`UPDATE_GOLDENS=1`).
pub fn updating() -> bool {
    std::env::var("UPDATE_GOLDENS").is_ok_and(|v| v == "1")
}

/// FLIP mean and 99th percentile of `test` against `reference`, and the error map.
pub fn flip(
    reference: &image::RgbImage,
    test: &image::RgbImage,
) -> (f32, f32, nv_flip::FlipImageFloat) {
    let r = nv_flip::FlipImageRgb8::with_data(reference.width(), reference.height(), reference);
    let t = nv_flip::FlipImageRgb8::with_data(test.width(), test.height(), test);
    let error = nv_flip::flip(r, t, nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    let mut pool = nv_flip::FlipPool::from_image(&error);
    (pool.mean(), pool.get_percentile(0.99, false), error)
}

/// Compares `image` rendered on `backend` with the golden `name.png`: `Ok` with FLIP's (mean,
/// p99) within [`Tolerance::of`], else the failure, its numbers and where the render went.
/// Updating, a Vulkan render (or `Auto`) rewrites the golden.
pub fn check(name: &str, image: &image::RgbImage, backend: Backend) -> Result<(f32, f32), String> {
    let file = goldens_dir().join(format!("{name}.png"));
    if updating() && backend != Backend::Gl {
        std::fs::create_dir_all(goldens_dir()).unwrap();
        image.save(&file).unwrap();
        return Ok((0.0, 0.0));
    }
    let reference = image::open(&file)
        .map_err(|e| format!("{}: {e} (UPDATE_GOLDENS=1 writes it)", file.display()))?
        .to_rgb8();
    if reference.dimensions() != image.dimensions() {
        return Err(format!(
            "{}: golden is {:?}, the render {:?}",
            file.display(),
            reference.dimensions(),
            image.dimensions()
        ));
    }
    let (mean, p99, error) = flip(&reference, image);
    let limit = Tolerance::of(backend);
    if mean <= limit.mean && p99 <= limit.p99 {
        return Ok((mean, p99));
    }
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("golden-{backend}"));
    std::fs::create_dir_all(&out).unwrap();
    image.save(out.join(format!("{name}.png"))).unwrap();
    let map = error.apply_color_lut(&nv_flip::magma_lut());
    let map = image::RgbImage::from_raw(map.width(), map.height(), map.to_vec()).unwrap();
    map.save(out.join(format!("{name}_flip.png"))).unwrap();
    Err(format!(
        "{name} on {backend}: FLIP mean {mean:.5} (≤ {}), p99 {p99:.5} (≤ {}); render and error \
         map in {}",
        limit.mean,
        limit.p99,
        out.display()
    ))
}
