//! Particle generators (random insertion, FCC lattice) and the hard-sphere gas scene.

use glam::DVec3;

use super::draw::{maxwell_velocity, uniform_point, Lattice};
use super::hash::NeighbourHash;
use crate::tps::build::ParticleInit;
use crate::tps::theory;
use crate::tps::world::{Space, World};

/// Above this packing fraction random insertion is refused: it would take forever.
pub const RANDOM_ETA_LIMIT: f64 = 0.3;

/// Appends `count` particles of `species` to `out`: placed at random without overlaps
/// (inside `within` if given) or on an FCC lattice filling the box; velocities
/// Maxwell–Boltzmann at `kt` with the batch's mean velocity removed.
#[allow(clippy::too_many_arguments)]
pub fn generate(
    world: &World,
    species: u16,
    count: usize,
    lattice: Lattice,
    kt: f64,
    within: Option<(DVec3, f64)>,
    stream: u64,
    out: &mut Vec<ParticleInit>,
) -> Result<(), String> {
    let first = out.len();
    let sp = &world.species[species as usize];
    let r = sp.radius;
    match lattice {
        Lattice::Fcc => {
            let Space::Box { size, .. } = world.space else {
                return Err("an fcc lattice needs a box".into());
            };
            let k = ((count as f64 / 4.0).cbrt()).round() as usize;
            if 4 * k * k * k != count || count == 0 {
                let lo = ((count as f64 / 4.0).cbrt().floor() as usize).max(1);
                let (a, b) = (4 * lo.pow(3), 4 * (lo + 1).pow(3));
                let nearest = if count.abs_diff(a) <= count.abs_diff(b) {
                    a
                } else {
                    b
                };
                return Err(format!(
                    "an fcc lattice holds 4k³ particles; {count} is not one (nearest: {nearest})"
                ));
            }
            let cell = size / k as f64;
            let basis = [
                DVec3::ZERO,
                DVec3::new(0.5, 0.5, 0.0),
                DVec3::new(0.5, 0.0, 0.5),
                DVec3::new(0.0, 0.5, 0.5),
            ];
            for z in 0..k {
                for y in 0..k {
                    for x in 0..k {
                        for b in basis {
                            let p =
                                (DVec3::new(x as f64, y as f64, z as f64) + b + DVec3::splat(0.25))
                                    * cell;
                            out.push(ParticleInit {
                                species,
                                position: p,
                                velocity: DVec3::ZERO,
                            });
                        }
                    }
                }
            }
        }
        Lattice::Random => {
            let (lo, hi) = match (within, world.space) {
                (Some((c, rad)), _) => (c - DVec3::splat(rad), c + DVec3::splat(rad)),
                (None, Space::Box { size, .. }) => (DVec3::ZERO, size),
                (None, Space::Sphere { center, radius }) => {
                    (center - DVec3::splat(radius), center + DVec3::splat(radius))
                }
            };
            let mut near = NeighbourHash::new(world, world.reach.max(2.0 * r));
            for (i, p) in out.iter().enumerate() {
                near.insert(i, world.wrap(p.position).0);
            }
            for n in 0..count {
                let mut placed = false;
                for attempt in 0..10_000u64 {
                    let u = uniform_point(world.seed, stream, n as u64, attempt);
                    let x = lo + (hi - lo) * u;
                    let fits = match (within, world.space) {
                        (Some((c, rad)), _) if (x - c).length() > rad - r => false,
                        (_, Space::Sphere { center, radius }) => {
                            (x - center).length() <= radius - r
                        }
                        (_, Space::Box { size, periodic }) => {
                            (0..3).all(|a| periodic[a] || (x[a] >= r && x[a] <= size[a] - r))
                        }
                    };
                    if !fits {
                        continue;
                    }
                    let xw = world.wrap(x).0;
                    let mut clash = false;
                    near.for_near(xw, |j| {
                        let d = world.pair(species, out[j].species).blocking;
                        clash = world.separation(xw, world.wrap(out[j].position).0).length()
                            < d * (1.0 + 1e-9);
                        !clash
                    });
                    if !clash {
                        near.insert(out.len(), xw);
                        out.push(ParticleInit {
                            species,
                            position: x,
                            velocity: DVec3::ZERO,
                        });
                        placed = true;
                        break;
                    }
                }
                if !placed {
                    return Err(format!("could not place particle {n} of {count} without overlap after 10000 tries; lower the count or use an fcc lattice"));
                }
            }
        }
    }
    if kt > 0.0 && !sp.mass.is_infinite() {
        let mut mean = DVec3::ZERO;
        for (k, p) in out[first..].iter_mut().enumerate() {
            p.velocity = maxwell_velocity(
                world.seed ^ stream.wrapping_mul(0x9E37_79B9),
                (first + k) as u64,
                kt,
                sp.mass,
            );
            mean += p.velocity;
        }
        let n = (out.len() - first) as f64;
        if n > 1.0 {
            mean /= n;
            for p in &mut out[first..] {
                p.velocity -= mean;
            }
        }
    }
    Ok(())
}

/// Options of the hard-sphere gas scene (σ = m = 1).
#[derive(Clone, Debug)]
pub struct GasOptions {
    pub n: usize,
    pub eta: f64,
    pub seed: u64,
    pub lattice: Lattice,
    pub kt: f64,
    pub ri_rate: Option<f64>,
    pub ri_alpha: f64,
}

/// The scene text of a periodic hard-sphere gas.
pub fn gas_scene(o: &GasOptions) -> Result<String, String> {
    if !(o.eta > 0.0 && o.eta < 0.74) {
        return Err(format!("--eta must lie in (0, 0.74), got {}", o.eta));
    }
    if o.n == 0 {
        return Err("--n must be positive".into());
    }
    if !(o.kt > 0.0 && o.kt.is_finite()) {
        return Err(format!("--kt must be positive, got {}", o.kt));
    }
    if o.lattice == Lattice::Random && o.eta > RANDOM_ETA_LIMIT {
        return Err(format!(
            "random insertion is refused above eta = {RANDOM_ETA_LIMIT} (got {}); use --lattice fcc, which melts during warm-up",
            o.eta
        ));
    }
    if o.lattice == Lattice::Fcc {
        let k = ((o.n as f64 / 4.0).cbrt()).round() as usize;
        if 4 * k * k * k != o.n {
            let lo = ((o.n as f64 / 4.0).cbrt().floor() as usize).max(1);
            let (a, b) = (4 * lo.pow(3), 4 * (lo + 1).pow(3));
            let nearest = if o.n.abs_diff(a) <= o.n.abs_diff(b) {
                a
            } else {
                b
            };
            return Err(format!(
                "--lattice fcc needs N = 4k³; {} is not (nearest valid N: {nearest})",
                o.n
            ));
        }
    }
    let rho = theory::number_density_from_eta(o.eta, 1.0);
    let l = (o.n as f64 / rho).cbrt();
    let lattice = match o.lattice {
        Lattice::Fcc => "fcc",
        Lattice::Random => "random",
    };
    let ri = match o.ri_rate {
        Some(rate) => format!(
            "ri = {{ rate = {rate}, alpha = {}, kt = {} }}\n",
            o.ri_alpha, o.kt
        ),
        None => String::new(),
    };
    Ok(format!(
        "# Periodic hard-sphere gas: N = {n}, eta = {eta} (sigma = m = 1, kT = {kt}).\n\
         seed = {seed}\n\n\
         [space]\nbox = [{l}, {l}, {l}]\nperiodic = [true, true, true]\n\n\
         [[species]]\nname = \"A\"\nradius = 0.5\nmass = 1.0\n{ri}\n\
         [[generate]]\nspecies = \"A\"\ncount = {n}\nlattice = \"{lattice}\"\nkt = {kt}\n",
        n = o.n,
        eta = o.eta,
        kt = o.kt,
        seed = o.seed,
    ))
}
