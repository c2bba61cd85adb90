//! Builds the TPS coupled model of Figure 7 from a validated system description:
//! `RI -> responder` (impulse), `detector -> responder` (collision), `responder -> detector`
//! (response), responder physics outputs to the TPS outputs. Only what the system uses is
//! built: no RI model without random impulses.

use std::sync::Arc;

use glam::DVec3;

use super::msg::{Msg, Response, Tether, TetherEnd, Trajectory};
use super::responder::{port, Link, Particle, Responder};
use super::ri::RandomImpulseGenerator;
use super::subvolume::{Region, Subvolume};
use super::tracker::{Lattice, Tracker};
use super::world::World;
use crate::devs::Coupled;

/// One particle's initial state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ParticleInit {
    pub species: u16,
    pub position: DVec3,
    pub velocity: DVec3,
}

/// A static tether between two particles (or a particle and a fixed point).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TetherInit {
    pub a: u32,
    pub other: TetherEnd,
    pub length: f64,
}

/// A whole TPS system, validated.
#[derive(Clone, Debug)]
pub struct System {
    pub world: Arc<World>,
    pub particles: Vec<ParticleInit>,
    pub tethers: Vec<TetherInit>,
}

/// Names of the TPS coupled model's ports.
pub mod tps_port {
    pub const IN_IMPULSE: &str = "impulse";
    pub const IN_TRANSITION: &str = "transition";
    pub const IN_REMOVE: &str = "remove";
    pub const IN_INSERT: &str = "insert";
    /// Output ports: the responder's, less `response` (which stays inside TPS).
    pub const OUTPUTS: &[&str] = super::port::NAMES.split_at(1).1;
}

impl System {
    pub fn n(&self) -> usize {
        self.particles.len()
    }

    fn responder(&self) -> Responder {
        let w = &self.world;
        let mut parts: Vec<Particle> = self
            .particles
            .iter()
            .map(|p| {
                let sp = &w.species[p.species as usize];
                let (x0, _) = w.wrap(p.position);
                Particle {
                    traj: Trajectory {
                        x0,
                        v: p.velocity,
                        t0: w.start,
                    },
                    counter: 0,
                    species: p.species,
                    inv_mass: sp.inv_mass(),
                    mass: sp.mass,
                    image: [0; 3],
                    present: true,
                    affinity: true,
                    links: Vec::new(),
                }
            })
            .collect();
        for (serial, t) in self.tethers.iter().enumerate() {
            let link = |other| Link {
                tether: Tether {
                    other,
                    length: t.length,
                },
                serial: serial as u64 + 1,
                dynamic: false,
            };
            parts[t.a as usize].links.push(link(t.other));
            if let TetherEnd::Particle(b) = t.other {
                parts[b as usize].links.push(link(TetherEnd::Particle(t.a)));
            }
        }
        Responder::new(self.world.clone(), parts)
    }

    /// The TPS coupled model named `name`, with a detector of one subvolume.
    pub fn build(&self, name: &str) -> Coupled<Msg> {
        self.build_with_subvolumes(name, [1, 1, 1])
            .expect("one subvolume always fits")
    }

    /// The TPS coupled model with its detector cut into a `dims` lattice of subvolumes.
    pub fn build_with_subvolumes(
        &self,
        name: &str,
        dims: [usize; 3],
    ) -> Result<Coupled<Msg>, String> {
        let responder = self.responder();
        let initial: Vec<(Response, Vec<Tether>)> = responder
            .particles()
            .iter()
            .enumerate()
            .map(|(i, p)| {
                (
                    Response {
                        id: i as u32,
                        traj: p.traj,
                        counter: p.counter,
                        present: p.present,
                    },
                    p.links.iter().map(|l| l.tether).collect(),
                )
            })
            .collect();
        let species_of = Arc::new(self.particles.iter().map(|p| p.species).collect::<Vec<_>>());
        let lattice = Lattice::new(&self.world, dims)?;
        let mut tracker = Tracker::new(self.world.clone(), lattice.clone(), initial);
        let members = tracker.initial_members();
        let mut detector = Coupled::new("detector");
        detector.input("response").output("collision");
        detector.add_atomic("tracker", tracker);
        detector.eic("response", "tracker", "response");
        for (k, m) in members.into_iter().enumerate() {
            let region = if lattice.count() == 1 {
                Region::Whole
            } else {
                let (lo, hi) = lattice.owned(k);
                Region::Cube {
                    lo,
                    hi,
                    center: lattice.center(k),
                    outer: lattice.outer,
                }
            };
            let sub = format!("sub{k}");
            detector.add_atomic(
                sub.clone(),
                Subvolume::new(self.world.clone(), region, species_of.clone(), m),
            );
            detector.ic("tracker", &sub, &sub, "in");
            detector.eoc(&sub, "collision", "collision");
        }

        let mut tps = Coupled::new(name);
        tps.input(tps_port::IN_IMPULSE)
            .input(tps_port::IN_TRANSITION)
            .input(tps_port::IN_REMOVE)
            .input(tps_port::IN_INSERT);
        for o in tps_port::OUTPUTS {
            tps.output(*o);
        }
        tps.add_atomic("responder", responder);
        tps.add_coupled(detector);
        let rates: Vec<f64> = self
            .particles
            .iter()
            .map(|p| {
                self.world.species[p.species as usize]
                    .ri
                    .map_or(0.0, |r| r.rate)
            })
            .collect();
        if rates.iter().any(|&r| r > 0.0) {
            tps.add_atomic(
                "RI",
                RandomImpulseGenerator::new(self.world.seed, rates, self.world.start),
            );
            tps.ic("RI", "impulse", "responder", "impulse");
            tps.eic(tps_port::IN_REMOVE, "RI", "stop");
            tps.eic(tps_port::IN_INSERT, "RI", "start");
        }
        tps.ic("detector", "collision", "responder", "collision");
        tps.ic("responder", "response", "detector", "response");
        tps.eic(tps_port::IN_IMPULSE, "responder", "impulse");
        tps.eic(tps_port::IN_TRANSITION, "responder", "transition");
        tps.eic(tps_port::IN_REMOVE, "responder", "remove");
        tps.eic(tps_port::IN_INSERT, "responder", "insert");
        for (k, o) in tps_port::OUTPUTS.iter().enumerate() {
            tps.eoc("responder", port::NAMES[k + 1], o);
        }
        Ok(tps)
    }
}
