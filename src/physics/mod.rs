//! The physics, as plain functions with their formulas in the doc comments: periodic
//! geometry and the smallest box the engine accepts ([`geometry`]), the restitution laws
//! ε(g) ([`restitution`]), the time of impact and the collision rule that the engine and
//! replay share ([`collision`]), and the kinetic theory the tools compare with
//! ([`theory`]). Uses nothing of granlog but [`crate::rng`] in its tests: the lowest layer.

pub mod collision;
pub mod geometry;
pub mod restitution;
pub mod theory;
