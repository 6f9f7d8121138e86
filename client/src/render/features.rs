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
