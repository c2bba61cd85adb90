//! Builds the TPS coupled model of Figure 7 from a validated system description:
//! `RI -> responder` (impulse), `detector -> responder` (collision), `responder -> detector`
//! (response), responder physics outputs to the TPS outputs. Only what the system uses is
//! built: no RI model without random impulses.

use std::sync::Arc;

use glam::DVec3;

use super::msg::{Msg, Response, Tether, TetherEnd, Trajectory};
use super::responder::{port, Link, Links, Particle, Responder};
use super::ri::RandomImpulseGenerator;
use super::state::TpsState;
use super::subvolume::{Region, SpeciesOf, Subvolume};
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
    /// TPS is a component of a larger model whose other models act at TPS's instants (the
    /// nerve terminal's action, fusion and kinase). Its detector then keeps the tracker
    /// even with one subvolume, so that the subvolume hears of a response one micro-step
    /// after the responder gives it, as in the decomposition of the paper's Figure 9: the
    /// order of what happens within an instant, which the upper models' inputs join, is
    /// that structure's. A TPS on its own has nothing to join an instant, and its one
    /// subvolume hears the responder directly (two transitions fewer per event).
    pub within_upper_models: bool,
}

/// Names of the TPS coupled model's ports.
pub mod tps_port {
    pub const IN_IMPULSE: &str = "impulse";
    pub const IN_TRANSITION: &str = "transition";
    pub const IN_REMOVE: &str = "remove";
    pub const IN_INSERT: &str = "insert";
    /// Halo re-synchronisation by the sector engine (input port 4 of the TPS model).
    pub const IN_SYNC: &str = "sync";
    pub const IN_SYNC_PORT: crate::devs::PortId = 4;
    /// Output ports: the responder's, less `response` (which stays inside TPS).
    pub const OUTPUTS: &[&str] = super::port::NAMES.split_at(1).1;
}

impl System {
    pub fn n(&self) -> usize {
        self.particles.len()
    }

    /// The particles as the responder starts them: at rest in their scene state, with the
    /// scene's static tethers.
    fn initial_particles(&self) -> Vec<Particle> {
        let w = &self.world;
        let mut parts: Vec<Particle> = self
            .particles
            .iter()
            .map(|p| {
                let (x0, _) = w.wrap(p.position);
                Particle {
                    traj: Trajectory {
                        x0,
                        v: p.velocity,
                        t0: w.start,
                    },
                    counter: 0,
                    tick: 0,
                    species: p.species,
                    image: [0; 3],
                    present: true,
                    affinity: true,
                    links: Links::default(),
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
                breaks_at: None,
            };
            parts[t.a as usize].links.push(link(t.other));
            if let TetherEnd::Particle(b) = t.other {
                parts[b as usize].links.push(link(TetherEnd::Particle(t.a)));
            }
        }
        parts
    }

    /// Each particle's RI rate (0 = none).
    fn ri_rates(&self) -> Vec<f64> {
        self.particles
            .iter()
            .map(|p| {
                self.world.species[p.species as usize]
                    .ri
                    .map_or(0.0, |r| r.rate)
            })
            .collect()
    }

    /// The system's state at its start time.
    pub fn initial_state(&self) -> TpsState {
        let rates = self.ri_rates();
        let ri = if rates.iter().any(|&r| r > 0.0) {
            RandomImpulseGenerator::new(self.world.seed, rates, self.world.start).streams()
        } else {
            Vec::new()
        };
        let parts = self.initial_particles();
        let responder = Responder::new(self.world.clone(), parts).export();
        TpsState {
            t: self.world.start,
            particles: responder.0,
            responder: responder.1,
            ri,
        }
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
        let responder = Responder::new(self.world.clone(), self.initial_particles());
        let rates = self.ri_rates();
        let ri = rates
            .iter()
            .any(|&r| r > 0.0)
            .then(|| RandomImpulseGenerator::new(self.world.seed, rates, self.world.start));
        self.assemble(name, dims, self.world.clone(), responder, ri)
    }

    /// The TPS coupled model continuing from `state` at its boundary time. With a `mask`,
    /// only the particles it marks are in the system (the others are absent, as removed
    /// particles are), which is how a sector simulates its own particles and its halo.
    pub fn build_from_state(
        &self,
        name: &str,
        dims: [usize; 3],
        state: &TpsState,
        mask: Option<&[bool]>,
    ) -> Result<Coupled<Msg>, String> {
        if state.particles.len() != self.particles.len() {
            return Err(format!(
                "the state holds {} particles, the system {}",
                state.particles.len(),
                self.particles.len()
            ));
        }
        let mut world = (*self.world).clone();
        world.start = state.t;
        let world = Arc::new(world);
        let mut parts = state.particles.clone();
        let mut streams = state.ri.clone();
        if let Some(mask) = mask {
            for (i, p) in parts.iter_mut().enumerate() {
                if !mask[i] {
                    p.present = false;
                    if let Some(s) = streams.get_mut(i) {
                        s.active = false;
                    }
                }
            }
        }
        let responder = Responder::restore(world.clone(), parts, state.responder.clone());
        let ri = (!streams.is_empty())
            .then(|| RandomImpulseGenerator::restore(world.seed, self.ri_rates(), &streams));
        self.assemble(name, dims, world, responder, ri)
    }

    fn assemble(
        &self,
        name: &str,
        dims: [usize; 3],
        world: Arc<World>,
        responder: Responder,
        ri: Option<RandomImpulseGenerator>,
    ) -> Result<Coupled<Msg>, String> {
        let initial = responder.particles().iter().enumerate().map(|(i, p)| {
            (
                Response {
                    id: i as u32,
                    traj: p.traj,
                    counter: p.tick,
                    present: p.present,
                },
                p.links.iter().map(|l| l.tether).collect::<Vec<Tether>>(),
            )
        });
        let species_of = Arc::new(SpeciesOf::new(
            &self.particles.iter().map(|p| p.species).collect::<Vec<_>>(),
        ));
        let lattice = Lattice::new(&world, dims)?;
        let mut detector = Coupled::new("detector");
        detector.input("response").output("collision");
        if lattice.count() == 1 && !self.within_upper_models {
            let sub = Subvolume::new(world.clone(), Region::Whole, species_of, initial);
            detector.add_atomic("sub0", sub);
            detector.eic("response", "sub0", "in");
            detector.eoc("sub0", "collision", "collision");
            return Ok(self.couple(name, detector, responder, ri));
        }
        let (tracker, subvolumes) = if lattice.count() == 1 {
            // The one subvolume reads the particles straight from the responder: a list of
            // them beside its own records would set the run's peak memory (104 bytes a
            // particle).
            let present = responder.particles().iter().map(|p| p.present).collect();
            let tracker = Tracker::whole(world.clone(), lattice, present);
            let sub = Subvolume::new(world.clone(), Region::Whole, species_of, initial);
            (tracker, vec![sub])
        } else {
            let tracker = Tracker::new(world.clone(), lattice.clone(), initial.collect());
            let subs = tracker
                .initial_members()
                .into_iter()
                .enumerate()
                .map(|(k, m)| {
                    let (lo, hi) = lattice.owned(k);
                    let region = Region::Cube {
                        lo,
                        hi,
                        center: lattice.center(k),
                        outer: lattice.outer,
                    };
                    Subvolume::new(world.clone(), region, species_of.clone(), m)
                })
                .collect();
            (tracker, subs)
        };
        detector.add_atomic("tracker", tracker);
        detector.eic("response", "tracker", "response");
        for (k, sub) in subvolumes.into_iter().enumerate() {
            let name = format!("sub{k}");
            detector.add_atomic(name.clone(), sub);
            detector.ic("tracker", &name, &name, "in");
            detector.eoc(&name, "collision", "collision");
        }
        Ok(self.couple(name, detector, responder, ri))
    }

    /// The TPS coupled model around `detector`.
    fn couple(
        &self,
        name: &str,
        detector: Coupled<Msg>,
        responder: Responder,
        ri: Option<RandomImpulseGenerator>,
    ) -> Coupled<Msg> {
        let mut tps = Coupled::new(name);
        tps.input(tps_port::IN_IMPULSE)
            .input(tps_port::IN_TRANSITION)
            .input(tps_port::IN_REMOVE)
            .input(tps_port::IN_INSERT)
            .input(tps_port::IN_SYNC);
        for o in tps_port::OUTPUTS {
            tps.output(*o);
        }
        tps.add_atomic("responder", responder);
        tps.add_coupled(detector);
        if let Some(ri) = ri {
            tps.add_atomic("RI", ri);
            tps.ic("RI", "impulse", "responder", "impulse");
            tps.eic(tps_port::IN_REMOVE, "RI", "stop");
            tps.eic(tps_port::IN_INSERT, "RI", "start");
            tps.eic(tps_port::IN_SYNC, "RI", "sync");
        }
        tps.ic("detector", "collision", "responder", "collision");
        tps.ic("responder", "response", "detector", "response");
        tps.ic("responder", "resync", "detector", "response");
        tps.eic(tps_port::IN_IMPULSE, "responder", "impulse");
        tps.eic(tps_port::IN_TRANSITION, "responder", "transition");
        tps.eic(tps_port::IN_REMOVE, "responder", "remove");
        tps.eic(tps_port::IN_INSERT, "responder", "insert");
        tps.eic(tps_port::IN_SYNC, "responder", "sync");
        for (k, o) in tps_port::OUTPUTS.iter().enumerate() {
            tps.eoc("responder", port::NAMES[k + 1], o);
        }
        tps
    }
}
