//! The deformable membrane option: a shell of particles tethered to their neighbours, lining
//! the rigid compartment, with a hole over the active zone (which stays rigid, where
//! vesicles dock). Each membrane particle is also anchored, with slack, to the point where
//! it first touches the rigid sphere (as a membrane sits on its cortex): without anchors a
//! net held only by maximum lengths crumples under its own thermal motion. So the shell
//! fluctuates and gives way inwards by up to `anchor` under the particles it encloses.
//!
//! A scene asks for it with a `[pnt.membrane]` table; [`expand`] turns that into ordinary
//! scene particles, static tethers and a docking rule, so TPS needs nothing new.

use glam::DVec3;
use serde::Deserialize;

use crate::scene::spec::{ParticleSpec, TetherSpec};

/// The `[pnt.membrane]` table.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MembraneSpec {
    /// The species of the membrane's particles (defined in the scene's `[[species]]`).
    pub species: String,
    /// Mean distance between neighbouring membrane particles' centres.
    pub spacing: f64,
    /// Each tether's length is `slack` times its two particles' starting distance.
    #[serde(default = "default_slack")]
    pub slack: f64,
    /// Gap between the shell's outer surface and the rigid compartment at the start.
    #[serde(default)]
    pub depth: f64,
    /// How far a membrane particle's centre may move from where it was anchored.
    #[serde(default = "default_anchor")]
    pub anchor: f64,
}

fn default_anchor() -> f64 {
    20.0
}

fn default_slack() -> f64 {
    1.1
}

/// Neighbours are the pairs closer than this many mean spacings at the start.
const NEIGHBOUR_REACH: f64 = 1.3;

/// Most particles a membrane may have: finding neighbours compares every pair, so a
/// spacing far too small for the sphere would otherwise run for hours.
pub const MAX_MEMBRANE_PARTICLES: f64 = 50_000.0;

/// How many points [`shell_points`] spreads over a whole sphere of `radius` at `spacing`
/// (before the hole is cut): a hexagonal packing gives each point an area of (√3/2) spacing².
pub fn shell_point_count(radius: f64, spacing: f64) -> f64 {
    (4.0 * std::f64::consts::PI * radius * radius / (0.75f64.sqrt() * spacing * spacing))
        .round()
        .max(1.0)
}

/// Radius of the sphere the membrane particles' centres lie on, for a membrane species of
/// radius `member_radius` in a compartment of `radius`.
pub fn shell_radius(m: &MembraneSpec, member_radius: f64, radius: f64) -> f64 {
    // A hair inside, so that rounding never puts a centre beyond the wall.
    (radius - m.depth - member_radius) * (1.0 - 1e-9)
}

/// Points spread evenly over a sphere (the Fibonacci lattice: successive points turn by the
/// golden angle and step evenly in height), about `spacing` apart, leaving out those
/// within angle `hole` of `axis`.
pub fn shell_points(
    center: DVec3,
    radius: f64,
    spacing: f64,
    axis: DVec3,
    hole: f64,
) -> Vec<DVec3> {
    let n = shell_point_count(radius, spacing) as usize;
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let cos_hole = hole.cos();
    (0..n)
        .filter_map(|k| {
            let z = 1.0 - (2.0 * k as f64 + 1.0) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * k as f64;
            let u = DVec3::new(r * phi.cos(), r * phi.sin(), z);
            (u.dot(axis) < cos_hole).then_some(center + radius * u)
        })
        .collect()
}

/// The membrane's particles and tethers for a compartment of `radius` around `center`
/// whose active zone is the cap of arc radius `cap` around `axis`; `member_radius` is the
/// membrane species' radius. Tether endpoints are indices into the returned particles,
/// offset by `first` (the particles the scene lists before them).
pub fn expand(
    m: &MembraneSpec,
    member_radius: f64,
    center: DVec3,
    radius: f64,
    axis: DVec3,
    cap: f64,
    first: usize,
) -> (Vec<ParticleSpec>, Vec<TetherSpec>) {
    let shell = shell_radius(m, member_radius, radius);
    let points = shell_points(center, shell, m.spacing, axis, cap / radius);
    let reach = NEIGHBOUR_REACH * m.spacing;
    let mut tethers = Vec::new();
    for (i, a) in points.iter().enumerate() {
        for (j, b) in points.iter().enumerate().skip(i + 1) {
            let d = (*b - *a).length();
            if d < reach {
                tethers.push(TetherSpec {
                    a: (first + i) as i64,
                    b: (first + j) as i64,
                    length: m.slack * d,
                });
            }
        }
    }
    let particles = points
        .into_iter()
        .map(|x| ParticleSpec {
            species: m.species.clone(),
            position: x.to_array(),
            velocity: [0.0; 3],
        })
        .collect();
    (particles, tethers)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_points_lie_on_the_sphere_about_spacing_apart_with_a_hole() {
        let c = DVec3::new(1.0, 2.0, 3.0);
        let pts = shell_points(c, 100.0, 20.0, DVec3::NEG_Z, 0.3);
        // 4π 100² / ((√3/2) 20²) = 362.8 points on the whole sphere; the hole's cap takes
        // the fraction (1 − cos 0.3) / 2 = 2.2% of them.
        let whole = 363.0;
        let expect = whole * (1.0 - (1.0 - 0.3f64.cos()) / 2.0);
        assert!((pts.len() as f64 - expect).abs() < 3.0, "{}", pts.len());
        for p in &pts {
            assert!(((*p - c).length() - 100.0).abs() < 1e-9);
            assert!((*p - c).normalize().dot(DVec3::NEG_Z) < 0.3f64.cos());
        }
        // Nearest neighbours are close to the spacing.
        let mut nn = 0.0;
        for (i, a) in pts.iter().enumerate() {
            let d = pts
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, b)| (*b - *a).length())
                .fold(f64::INFINITY, f64::min);
            nn += d / pts.len() as f64;
        }
        assert!((nn / 20.0 - 1.0).abs() < 0.15, "mean nearest distance {nn}");
    }
}
