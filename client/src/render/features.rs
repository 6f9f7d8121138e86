//! What a frame runs: the feature switches ([`Features`], one set for the frame and its post
//! effects) and the debug view shown instead of the final frame. Plain data; no GPU.

/// Feature switches of a frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Features {
    pub shadows: bool,
    pub ssao: bool,
    pub bloom: bool,
    pub motion_blur: bool,
    pub dof: bool,
    pub skybox: bool,
    pub particles: bool,
    pub edge_aa: bool,
}

impl Default for Features {
    fn default() -> Self {
        Self {
            shadows: true,
            ssao: true,
            bloom: true,
            motion_blur: true,
            dof: true,
            skybox: true,
            particles: true,
            edge_aa: true,
        }
    }
}

/// A G-buffer or support buffer shown instead of the final frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DebugView {
    Albedo,
    Normals,
    Depth,
    Velocity,
    Light,
    Ssao,
    Bloom,
}

impl DebugView {
    pub const ALL: [Self; 7] = [
        Self::Albedo,
        Self::Normals,
        Self::Depth,
        Self::Velocity,
        Self::Light,
        Self::Ssao,
        Self::Bloom,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::Albedo => "albedo",
            Self::Normals => "normals",
            Self::Depth => "depth",
            Self::Velocity => "velocity",
            Self::Light => "light",
            Self::Ssao => "ssao",
            Self::Bloom => "bloom",
        }
    }

    /// Parses a name as printed by [`DebugView::name`].
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|v| v.name() == s)
    }
}

/// A graphics preset for slow and fast adapters (`[graphics] quality` in `client.toml`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Quality {
    /// No SSAO, depth of field or motion blur, and the frame rendered at half width and half
    /// height (a quarter of the pixels), scaled up to the window.
    Low,
    /// Everything but depth of field and motion blur, at full size.
    Medium,
    /// Every pass at full size.
    #[default]
    High,
}

impl Quality {
    pub const ALL: [Quality; 3] = [Quality::Low, Quality::Medium, Quality::High];

    pub fn name(self) -> &'static str {
        match self {
            Quality::Low => "low",
            Quality::Medium => "medium",
            Quality::High => "high",
        }
    }

    pub fn parse(s: &str) -> Option<Quality> {
        Quality::ALL.into_iter().find(|q| q.name() == s)
    }

    /// The passes this preset runs.
    pub fn features(self) -> Features {
        let all = Features::default();
        match self {
            Quality::High => all,
            Quality::Medium => Features {
                dof: false,
                motion_blur: false,
                ..all
            },
            Quality::Low => Features {
                ssao: false,
                dof: false,
                motion_blur: false,
                ..all
            },
        }
    }

    /// The frame's size as a share of the window's, per side.
    pub fn render_scale(self) -> f32 {
        match self {
            Quality::Low => 0.5,
            Quality::Medium | Quality::High => 1.0,
        }
    }

    /// The frame size for a window of `width × height` (at least 1×1).
    pub fn frame_size(self, width: u32, height: u32) -> (u32, u32) {
        let s = self.render_scale();
        let side = |v: u32| ((v as f32 * s).round() as u32).max(1);
        (side(width), side(height))
    }
}

#[cfg(test)]
mod quality_tests {
    use super::*;

    #[test]
    fn presets_drop_passes_and_pixels_in_order() {
        let on = |f: Features| {
            [f.ssao, f.dof, f.motion_blur]
                .iter()
                .filter(|b| **b)
                .count()
        };
        assert_eq!(on(Quality::High.features()), 3);
        assert_eq!(on(Quality::Medium.features()), 1);
        assert_eq!(on(Quality::Low.features()), 0);
        assert_eq!(Quality::Low.frame_size(1280, 720), (640, 360));
        assert_eq!(Quality::High.frame_size(1280, 720), (1280, 720));
        assert_eq!(Quality::Low.frame_size(1, 1), (1, 1));
        for q in Quality::ALL {
            assert_eq!(Quality::parse(q.name()), Some(q));
        }
        assert_eq!(Quality::parse("ultra"), None);
    }
}
