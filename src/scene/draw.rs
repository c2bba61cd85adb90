//! The draws and layouts a scene's generators use: how particles are laid out (at random or
//! on a lattice), and the keyed random start positions and velocities. Below both the scene
//! files (`spec`) and the generators (`gas`), which share them.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::tps::rng::{keyed_rng, standard_normal3, uniform01, DrawKind};

/// How a generator lays out its particles.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Lattice {
    Random,
    Fcc,
}

/// Maxwell–Boltzmann velocity of particle `i` at `kt`, keyed by the seed and its index.
pub fn maxwell_velocity(seed: u64, i: u64, kt: f64, mass: f64) -> DVec3 {
    if kt == 0.0 || mass.is_infinite() {
        return DVec3::ZERO;
    }
    let mut rng = keyed_rng(seed, DrawKind::Velocity, i, 0, 0);
    standard_normal3(&mut rng) * (kt / mass).sqrt()
}

/// A uniform point in the unit cube, keyed.
pub fn uniform_point(seed: u64, stream: u64, i: u64, attempt: u64) -> DVec3 {
    let mut rng = keyed_rng(seed, DrawKind::Placement, stream, i, attempt);
    DVec3::new(
        uniform01(&mut rng),
        uniform01(&mut rng),
        uniform01(&mut rng),
    )
}
