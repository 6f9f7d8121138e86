//! Physics: bounding volumes, swept-ellipsoid collision, the physics octree, character movement,
//! the entity broadphase and moving world entities. Deterministic; no clock, no I/O.
pub mod broadphase;
pub mod character;
pub mod collision;
pub mod collision_scene;
pub mod movers;
pub mod octree;
pub mod sweep_ellipsoid;
pub mod sweep_sphere_triangle;
pub mod terrain;
pub mod triangle;
pub mod volumes;
