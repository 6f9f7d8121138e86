//! Swept ellipsoid against a set of triangles: the e-space transform around the unit-sphere sweep.
//!
//! Owns `sweep_ellipsoid_triangles` (and `sweep_ellipsoid_triangles_with_gaps`, for triangles
//! offered with a lower bound on how far the sphere must travel to reach them), the one place
//! that maps world triangles into the space of an axis-aligned ellipsoid (relative to its
//! centre, divided by its radii) and keeps the earliest contact. Triangles are given relative to the ellipsoid centre so precision does not depend on
//! the distance from the world origin.

use glam::DVec3;

use super::sweep_sphere_triangle::{
    FaceSweep, Feature, SphereHit, sweep_unit_sphere_face, sweep_unit_sphere_rim,
};

/// Rims whose plane contact is this close to the best face contact (in fractions of the
/// displacement) are not swept: a contact that much earlier is rounding.
const RIM_SLACK: f64 = 1e-9;

thread_local! {
    /// The triangles whose rim waits for the second pass (e-space vertices, plane contact).
    static RIMS: std::cell::RefCell<Vec<(u32, [DVec3; 3], f64)>> =
        const { std::cell::RefCell::new(Vec::new()) };
}

/// Earliest contact of a swept ellipsoid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipsoidHit {
    /// Fraction of the displacement travelled before contact.
    pub t: f64,
    /// Contact point relative to the ellipsoid's start centre (world units).
    pub point: DVec3,
    /// Unit normal in e-space (from the contact toward the sphere centre).
    pub normal_e: DVec3,
    /// Unit normal in world space: the ellipsoid surface normal at the contact.
    pub normal: DVec3,
    pub feature: Feature,
    /// Overlapping at the start; `depth` is the e-space overlap.
    pub embedded: bool,
    pub depth: f64,
    /// Caller's index of the triangle.
    pub triangle: u32,
}

/// World normal of the plane whose e-space normal is `n_e`, for radii `r`.
#[inline]
pub fn world_normal(n_e: DVec3, radii: DVec3) -> DVec3 {
    (n_e / radii).normalize()
}

/// Sweeps the ellipsoid with `radii` by `disp` (world) against `tris`, each `(index, [a, b, c])`
/// with vertices relative to the ellipsoid centre. Returns the earliest contact; among triangles
/// the sphere already overlaps, the deepest one. Ties keep the lowest index (deterministic).
pub fn sweep_ellipsoid_triangles(
    radii: DVec3,
    disp: DVec3,
    tris: impl IntoIterator<Item = (u32, [DVec3; 3])>,
) -> Option<EllipsoidHit> {
    sweep_ellipsoid_triangles_with_gaps(
        radii,
        disp,
        tris.into_iter()
            .map(|(index, t)| (f64::NEG_INFINITY, index, t)),
    )
}

/// [`sweep_ellipsoid_triangles`] over triangles each offered with a lower bound: `(gap, index,
/// [a, b, c])`, where `gap` is no more than how far (e-space) the sphere's centre must travel
/// before it can touch the triangle. The face pass skips a triangle the sphere cannot reach
/// before the best contact found so far, and the rim pass runs in index order, so the result
/// is the one over every triangle in index order, whatever order they come in: a caller that
/// offers the nearest first skips most of the rest.
pub fn sweep_ellipsoid_triangles_with_gaps(
    radii: DVec3,
    disp: DVec3,
    tris: impl IntoIterator<Item = (f64, u32, [DVec3; 3])>,
) -> Option<EllipsoidHit> {
    let inv_r = DVec3::ONE / radii;
    let vel = disp * inv_r;
    let speed = vel.length();
    let swept_min = vel.min(DVec3::ZERO) - DVec3::ONE;
    let swept_max = vel.max(DVec3::ZERO) + DVec3::ONE;
    let mut best: Option<(u32, SphereHit)> = None;
    let mut t_best = 1.0;
    let keep = |index: u32, hit: SphereHit, best: &mut Option<(u32, SphereHit)>| {
        let better = beats(index, &hit, best.as_ref());
        if better {
            *best = Some((index, hit));
        }
        better
    };
    // Two passes: faces (and embedded starts) first, then the vertices and edges of the
    // triangles whose plane the sphere meets outside them. A rim contact comes no earlier than
    // its plane's, so once a face hit is known, every rim whose plane is met at or after it is
    // skipped: on a floor of many small coplanar triangles that is every neighbour of the one
    // underfoot. Rims within `RIM_SLACK` of the best face hit are skipped too: rounding can put
    // a coplanar neighbour's plane a hair before the face it shares. The waiting rims live in a
    // per-thread list, so a sweep does not allocate.
    RIMS.with_borrow_mut(|rims| {
        rims.clear();
        for (gap, index, [a, b, c]) in tris {
            if gap > t_best * speed {
                continue;
            }
            let (a, b, c) = (a * inv_r, b * inv_r, c * inv_r);
            let (tmin, tmax) = (a.min(b).min(c), a.max(b).max(c));
            if tmin.cmpgt(swept_max).any() || tmax.cmplt(swept_min).any() {
                continue;
            }
            match sweep_unit_sphere_face(a, b, c, vel, t_best) {
                FaceSweep::Miss => {}
                FaceSweep::Hit(hit) => {
                    if keep(index, hit, &mut best) {
                        t_best = hit.t;
                    }
                }
                FaceSweep::Rim { from } => rims.push((index, [a, b, c], from)),
            }
        }
        // An embedded start beats every contact along the way.
        if best.is_some_and(|(_, b)| b.embedded) {
            return;
        }
        // Index order, as the faces were offered by a caller in any order (a no-op for one
        // that offers them in index order).
        if !rims.is_sorted_by_key(|r| r.0) {
            rims.sort_unstable_by_key(|r| r.0);
        }
        for &(index, [a, b, c], from) in rims.iter() {
            if from >= t_best - RIM_SLACK {
                continue;
            }
            if let Some(hit) = sweep_unit_sphere_rim(a, b, c, vel, t_best)
                && keep(index, hit, &mut best)
            {
                t_best = hit.t;
            }
        }
    });
    best.map(|(triangle, h)| EllipsoidHit {
        t: h.t,
        point: h.point * radii,
        normal_e: h.normal,
        normal: world_normal(h.normal, radii),
        feature: h.feature,
        embedded: h.embedded,
        depth: h.depth,
        triangle,
    })
}

/// Whether triangle `index`'s contact `hit` replaces `best`: an embedded start beats any contact
/// along the way, the deeper embedded one the shallower, otherwise the earlier; ties go to the
/// lower index.
fn beats(index: u32, hit: &SphereHit, best: Option<&(u32, SphereHit)>) -> bool {
    match best {
        None => true,
        Some((bi, b)) if hit.embedded || b.embedded => {
            hit.embedded
                && (!b.embedded || hit.depth > b.depth || (hit.depth == b.depth && index < *bi))
        }
        Some((bi, b)) => hit.t < b.t || (hit.t == b.t && index < *bi),
    }
}

/// Ellipsoid-space distance from the ellipsoid centre to a triangle (vertices relative to the
/// centre): 1 means touching, below 1 overlapping.
pub fn ellipsoid_distance(radii: DVec3, [a, b, c]: [DVec3; 3]) -> f64 {
    let inv_r = DVec3::ONE / radii;
    super::triangle::closest_point_on_triangle(DVec3::ZERO, a * inv_r, b * inv_r, c * inv_r)
        .length()
}

#[cfg(test)]
mod tests {
    use super::super::sweep_sphere_triangle::sweep_unit_sphere_triangle;
    use super::*;
    use crate::rng::SimRng;

    /// Every triangle swept on its own, the best kept by the same rule (`beats`): what the
    /// two passes must find.
    fn one_by_one(radii: DVec3, disp: DVec3, tris: &[[DVec3; 3]]) -> Option<(u32, SphereHit)> {
        let inv_r = DVec3::ONE / radii;
        let mut best: Option<(u32, SphereHit)> = None;
        for (i, t) in tris.iter().enumerate() {
            let [a, b, c] = t.map(|v| v * inv_r);
            let Some(hit) = sweep_unit_sphere_triangle(a, b, c, disp * inv_r, 1.0) else {
                continue;
            };
            let i = i as u32;
            if beats(i, &hit, best.as_ref()) {
                best = Some((i, hit));
            }
        }
        best
    }

    /// Small coplanar floor cells, a step, a tessellated pipe and a slanted wall around the
    /// ellipsoid (the shapes whose rims the second pass skips), relative to its centre.
    fn detailed_scene(rng: &mut SimRng) -> Vec<[DVec3; 3]> {
        let floor_y = -rng.range(0.85, 1.3);
        let cell = rng.range(0.15, 0.5);
        let mut tris = Vec::new();
        for i in -6..6 {
            for k in -6..6 {
                let (x, z) = (i as f64 * cell, k as f64 * cell);
                let p = |dx: f64, dz: f64| DVec3::new(x + dx, floor_y, z + dz);
                tris.push([p(0.0, 0.0), p(0.0, cell), p(cell, 0.0)]);
                tris.push([p(cell, 0.0), p(0.0, cell), p(cell, cell)]);
            }
        }
        let step = floor_y + rng.range(0.1, 0.4);
        let sx = rng.range(0.2, 0.8);
        tris.push([
            DVec3::new(sx, floor_y, -2.0),
            DVec3::new(sx, step, -2.0),
            DVec3::new(sx, floor_y, 2.0),
        ]);
        tris.push([
            DVec3::new(sx, step, -2.0),
            DVec3::new(sx, step, 2.0),
            DVec3::new(sx, floor_y, 2.0),
        ]);
        let (r, cz) = (rng.range(0.1, 0.4), rng.range(-0.8, 0.8));
        for s in 0..16 {
            let (a0, a1) = (
                s as f64 / 16.0 * std::f64::consts::TAU,
                (s + 1) as f64 / 16.0 * std::f64::consts::TAU,
            );
            let ring = |a: f64, x: f64| DVec3::new(x, floor_y + r + r * a.sin(), cz + r * a.cos());
            tris.push([ring(a0, -2.0), ring(a1, -2.0), ring(a0, 2.0)]);
            tris.push([ring(a1, -2.0), ring(a1, 2.0), ring(a0, 2.0)]);
        }
        let wx = -rng.range(0.5, 1.2);
        tris.push([
            DVec3::new(wx, floor_y, -2.0),
            DVec3::new(wx - 0.3, floor_y + 2.0, 0.0),
            DVec3::new(wx, floor_y, 2.0),
        ]);
        tris
    }

    /// A move of the scenes' ellipsoid: sideways either way, mostly down.
    fn random_disp(rng: &mut SimRng) -> DVec3 {
        DVec3::new(
            rng.range(-0.6, 0.6),
            rng.range(-0.8, 0.3),
            rng.range(-0.6, 0.6),
        )
    }

    #[test]
    fn two_passes_find_what_sweeping_each_triangle_finds() {
        let mut rng = SimRng::new(2011);
        let radii = DVec3::new(0.4, 0.9, 0.4);
        let (mut hits, mut embedded) = (0, 0);
        for _ in 0..4_000 {
            let tris = detailed_scene(&mut rng);
            let disp = random_disp(&mut rng);
            let want = one_by_one(radii, disp, &tris);
            let got = sweep_ellipsoid_triangles(
                radii,
                disp,
                tris.iter().copied().enumerate().map(|(i, t)| (i as u32, t)),
            );
            match (want, got) {
                (None, None) => {}
                (Some((i, w)), Some(g)) => {
                    hits += 1;
                    embedded += usize::from(w.embedded);
                    assert_eq!(g.embedded, w.embedded);
                    if w.embedded {
                        assert_eq!((g.triangle, g.depth), (i, w.depth));
                    } else {
                        // The same contact, or one a rounding hair away (`RIM_SLACK`).
                        assert!((g.t - w.t).abs() <= RIM_SLACK, "{} vs {}", g.t, w.t);
                        if g.triangle != i {
                            assert!((g.normal_e - w.normal).length() < 1e-6 || g.t == w.t);
                        } else {
                            assert_eq!((g.t, g.feature), (w.t, w.feature));
                        }
                    }
                }
                (w, g) => panic!("one by one {w:?}, two passes {g:?}"),
            }
        }
        assert!(
            hits > 1_000 && embedded > 10,
            "the scenes touch: {hits} hits, {embedded} embedded"
        );
    }

    /// How far the unit sphere at the origin must travel to reach the e-space bounds of `t`.
    fn gap(radii: DVec3, t: &[DVec3; 3]) -> f64 {
        let [a, b, c] = t.map(|v| v / radii);
        let nearest = DVec3::ZERO.clamp(a.min(b).min(c), a.max(b).max(c));
        nearest.length() - 1.0
    }

    #[test]
    fn triangles_in_any_order_with_their_gaps_give_the_index_order_hit() {
        let mut rng = SimRng::new(77);
        let radii = DVec3::new(0.4, 0.9, 0.4);
        let (mut hits, mut skipped) = (0, 0);
        for _ in 0..3_000 {
            let tris = detailed_scene(&mut rng);
            let disp = random_disp(&mut rng);
            let want = sweep_ellipsoid_triangles(
                radii,
                disp,
                tris.iter().copied().enumerate().map(|(i, t)| (i as u32, t)),
            );
            // Shuffled, the nearest first (as the collision scene offers them), each with its
            // gap less a hair.
            let mut order: Vec<(f64, u32)> = tris
                .iter()
                .enumerate()
                .map(|(i, t)| (gap(radii, t) - 1e-9, i as u32))
                .collect();
            for i in (1..order.len()).rev() {
                order.swap(i, (rng.next_u64() % (i as u64 + 1)) as usize);
            }
            let nearest = (0..order.len())
                .reduce(|m, i| if order[i].0 < order[m].0 { i } else { m })
                .unwrap();
            order.swap(0, nearest);
            let speed = (disp / radii).length();
            let reach = want.map_or(1.0, |h| h.t) * speed;
            skipped += order.iter().filter(|o| o.0 > reach).count();
            let got = sweep_ellipsoid_triangles_with_gaps(
                radii,
                disp,
                order.iter().map(|&(g, i)| (g, i, tris[i as usize])),
            );
            assert_eq!(got, want);
            hits += usize::from(want.is_some());
        }
        assert!(hits > 1_000, "the scenes touch: {hits} hits");
        assert!(skipped > 10_000, "the gaps pass over triangles: {skipped}");
    }
}
