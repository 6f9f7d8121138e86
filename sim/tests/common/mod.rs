//! Shared fixtures for the integration tests: a seeded RNG, the test meshes (the default arena and
//! the ~100k-triangle procedural terrain) and conversions for the parry3d oracle.
#![allow(dead_code)]

use engine_sim::physics::octree::{OctreeConfig, PhysicsOctree};
use engine_sim::physics::terrain::procedural_terrain;
use glam::DVec3;

/// The simulation's seeded RNG with the helpers the tests need.
pub struct Rng(engine_sim::rng::SimRng);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(engine_sim::rng::SimRng::new(seed))
    }

    pub fn f64(&mut self) -> f64 {
        self.0.f64()
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.f64()
    }
    pub fn unit_vector(&mut self) -> DVec3 {
        loop {
            let v = DVec3::new(
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
                self.range(-1.0, 1.0),
            );
            let l = v.length();
            if l > 1e-3 && l <= 1.0 {
                return v / l;
            }
        }
    }
    pub fn point_in(&mut self, lo: DVec3, hi: DVec3) -> DVec3 {
        DVec3::new(
            self.range(lo.x, hi.x),
            self.range(lo.y, hi.y),
            self.range(lo.z, hi.z),
        )
    }
}

/// A named test mesh with its octree.
pub struct Mesh {
    pub name: &'static str,
    pub positions: Vec<[f32; 3]>,
    pub indices: Vec<[u32; 3]>,
    pub octree: PhysicsOctree,
}

impl Mesh {
    pub fn new(name: &'static str, positions: Vec<[f32; 3]>, indices: Vec<[u32; 3]>) -> Self {
        let octree = PhysicsOctree::build(&positions, &indices, OctreeConfig::default())
            .expect("valid mesh");
        Self {
            name,
            positions,
            indices,
            octree,
        }
    }

    pub fn bounds(&self) -> (DVec3, DVec3) {
        self.positions.iter().fold(
            (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
            |(lo, hi), p| {
                let p = DVec3::from(p.map(f64::from));
                (lo.min(p), hi.max(p))
            },
        )
    }

    pub fn tri(&self, i: usize) -> [DVec3; 3] {
        self.indices[i].map(|k| DVec3::from(self.positions[k as usize].map(f64::from)))
    }
}

/// The embedded default map's static world.
pub fn arena() -> Mesh {
    let map = engine_content::default_map();
    Mesh::new(
        "arena",
        map.world.positions.clone(),
        map.world.indices.clone(),
    )
}

/// The default arena translated by `offset` (precision far from the origin).
pub fn arena_at(offset: DVec3) -> Mesh {
    let map = engine_content::default_map();
    let positions = map
        .world
        .positions
        .iter()
        .map(|p| {
            (DVec3::from(p.map(f64::from)) + offset)
                .as_vec3()
                .to_array()
        })
        .collect();
    Mesh::new("arena-far", positions, map.world.indices.clone())
}

/// 224 × 224 cells of 1 m: 100 352 triangles.
pub fn terrain() -> Mesh {
    let (p, i) = procedural_terrain(224, 1.0, [0.0, 0.0], 11);
    Mesh::new("terrain", p, i)
}

/// Exact (f64) triangle–box overlap by the separating-axis theorem, for brute-force references.
pub fn tri_overlaps_box(t: [DVec3; 3], lo: DVec3, hi: DVec3) -> bool {
    let (tmin, tmax) = (t[0].min(t[1]).min(t[2]), t[0].max(t[1]).max(t[2]));
    if tmin.cmpgt(hi).any() || tmax.cmplt(lo).any() {
        return false;
    }
    let c = (lo + hi) * 0.5;
    let h = (hi - lo) * 0.5;
    let v = t.map(|p| p - c);
    let e = [v[1] - v[0], v[2] - v[1], v[0] - v[2]];
    let mut axes = vec![DVec3::X, DVec3::Y, DVec3::Z, e[0].cross(e[1])];
    for edge in e {
        for a in [DVec3::X, DVec3::Y, DVec3::Z] {
            axes.push(a.cross(edge));
        }
    }
    for a in axes {
        if a.length_squared() < 1e-30 {
            continue;
        }
        let p = v.map(|x| x.dot(a));
        let r = h.dot(a.abs());
        if p.iter().cloned().fold(f64::INFINITY, f64::min) > r
            || p.iter().cloned().fold(f64::NEG_INFINITY, f64::max) < -r
        {
            return false;
        }
    }
    true
}

pub mod oracle {
    //! parry3d-f64 as the reference implementation.
    use parry3d_f64::math::{Pose, Vector};
    use parry3d_f64::query::{Ray, RayCast, ShapeCastOptions, cast_shapes};
    use parry3d_f64::shape::{Ball, TriMesh};

    use super::Mesh;
    use glam::DVec3;

    pub fn v(p: DVec3) -> Vector {
        Vector::new(p.x, p.y, p.z)
    }

    /// The mesh scaled by `1 / radii`: an ellipsoid sweep becomes a unit-ball sweep.
    pub fn scaled_trimesh(mesh: &Mesh, radii: DVec3) -> TriMesh {
        let verts = mesh
            .positions
            .iter()
            .map(|p| v(DVec3::from(p.map(f64::from)) / radii))
            .collect();
        TriMesh::new(verts, mesh.indices.clone()).expect("parry accepts the mesh")
    }

    pub fn trimesh(mesh: &Mesh) -> TriMesh {
        scaled_trimesh(mesh, DVec3::ONE)
    }

    /// Time of impact of the unit ball at `centre_e` moving by `vel_e` (both e-space).
    pub fn ball_toi(mesh: &TriMesh, centre_e: DVec3, vel_e: DVec3) -> Option<f64> {
        let opts = ShapeCastOptions {
            max_time_of_impact: 1.0,
            stop_at_penetration: true,
            ..Default::default()
        };
        cast_shapes(
            &Pose::from_translation(v(centre_e)),
            v(vel_e),
            &Ball::new(1.0),
            &Pose::IDENTITY,
            Vector::ZERO,
            mesh,
            opts,
        )
        .expect("supported")
        .map(|h| h.time_of_impact)
    }

    pub fn ray_toi(mesh: &TriMesh, origin: DVec3, dir: DVec3, max_t: f64) -> Option<f64> {
        mesh.cast_ray(&Pose::IDENTITY, &Ray::new(v(origin), v(dir)), max_t, false)
    }
}
