//! Loading's restitution time against the exact run: light spheres rattling in the cages of
//! dense heavy ones (mass ratio 100, heavy volume fraction 0.45, started on an fcc lattice)
//! in a periodic box, the case loading is meant for. Observables:
//! the compressibility Z of the collision virial (loads and restitutions exchange momentum
//! too, and the responder counts it) and the mean free time of the light species.

use std::cell::RefCell;
use std::rc::Rc;

use crate::devs::{Engine, Observer, PortId, Time};
use crate::scene::parse_scene;
use crate::tps::msg::{EventKind, Msg, NONE};
use crate::tps::run::{Provenance, TpsRun};

/// The heavy–light scene and how long it runs.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadingSetup {
    /// Heavy spheres, on an fcc lattice: 4k³.
    pub heavy: usize,
    pub light: usize,
    pub box_len: f64,
    pub seed: u64,
    /// Simulated time before the statistics window.
    pub warmup: f64,
    /// Simulated time of the window.
    pub duration: f64,
}

/// Heavy spheres: radius 0.5, mass 100; light spheres: radius 0.1, mass 1; kT = 1.
pub const MASS_RATIO: f64 = 100.0;
const LIGHT_SPECIES: u16 = 1;

/// What one run measured.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadingMeasured {
    pub compressibility_z: f64,
    pub light_mean_free_time: f64,
    pub events: u64,
    pub seconds: f64,
    pub loads: u64,
    pub trace_hash: String,
}

impl LoadingSetup {
    /// The scene text: without a `[loading]` table for `None`.
    pub fn scene(&self, restitution_time: Option<f64>) -> String {
        let loading = restitution_time
            .map(|t| format!("[loading]\nrestitution_time = {t:?}\n"))
            .unwrap_or_default();
        let l = self.box_len;
        format!(
            "# Light spheres between heavy ones (mass ratio {MASS_RATIO}).\n\
             seed = {seed}\n{loading}\
             [space]\nbox = [{l:?}, {l:?}, {l:?}]\nperiodic = [true, true, true]\n\n\
             [[species]]\nname = \"heavy\"\nradius = 0.5\nmass = {MASS_RATIO:?}\n\
             [[species]]\nname = \"light\"\nradius = 0.1\nmass = 1.0\n\n\
             [[generate]]\nspecies = \"heavy\"\ncount = {h}\nlattice = \"fcc\"\nkt = 1.0\n\
             [[generate]]\nspecies = \"light\"\ncount = {n}\nkt = 1.0\n",
            seed = self.seed,
            h = self.heavy,
            n = self.light,
        )
    }
}

/// Counts blocking collisions per species (a light–light collision counts twice).
struct SpeciesCollisions {
    responder: u32,
    species: Vec<u16>,
    counts: Rc<RefCell<Vec<u64>>>,
}

impl Observer<Msg> for SpeciesCollisions {
    fn on_output(&mut self, _t: Time, model: u32, _port: PortId, msg: &Msg) {
        if model != self.responder {
            return;
        }
        if let Msg::Physics(r) = msg {
            if r.kind == EventKind::Collision {
                let mut c = self.counts.borrow_mut();
                for id in r.ids.into_iter().filter(|&id| id != NONE) {
                    c[self.species[id as usize] as usize] += 1;
                }
            }
        }
    }
}

/// Runs the scene with the given restitution time (`None`: no loading at all).
pub fn measure(
    setup: &LoadingSetup,
    restitution_time: Option<f64>,
) -> Result<LoadingMeasured, String> {
    let scene = parse_scene(&setup.scene(restitution_time), "<restitution scene>")
        .map_err(|e| e.to_string())?;
    let species: Vec<u16> = scene.system.particles.iter().map(|p| p.species).collect();
    let n_light = species.iter().filter(|&&s| s == LIGHT_SPECIES).count() as f64;
    let mut run = TpsRun::new(scene.system.build("TPS"), Engine::Sequential, false)
        .map_err(|e| e.to_string())?;
    let counts = Rc::new(RefCell::new(vec![0u64; 2]));
    run.extra = Some(Box::new(SpeciesCollisions {
        responder: run.responder as u32,
        species,
        counts: counts.clone(),
    }));
    let start = run.now();
    let err = |e: crate::devs::DevsError| e.to_string();
    run.run_until(start.plus(setup.warmup), |_| {})
        .map_err(err)?;
    run.begin_window();
    let before = counts.borrow()[LIGHT_SPECIES as usize];
    run.run_until(start.plus(setup.warmup + setup.duration), |_| {})
        .map_err(err)?;
    let light = counts.borrow()[LIGHT_SPECIES as usize] - before;
    let stats = run.stats(Provenance::default());
    Ok(LoadingMeasured {
        compressibility_z: stats.compressibility_z.unwrap_or(f64::NAN),
        light_mean_free_time: n_light * setup.duration / light as f64,
        events: stats.events,
        seconds: stats.wall_seconds,
        loads: run.responder().stats().loads,
        trace_hash: stats.trace_hash,
    })
}
