//! Physics: bounding volumes, swept-ellipsoid collision, the physics octree, character movement,
//! the entity broadphase and moving world entities. Deterministic; no clock, no I/O.
pub mod collision;
pub mod octree;
pub mod sweep_ellipsoid;
pub mod sweep_sphere_triangle;
pub mod triangle;
pub mod volumes;
pub mod character;
pub mod scene;
