//! Loading's restitution time against the exact run, on two systems. The gas: light
//! spheres rattling in the cages of dense heavy ones (mass ratio 100, heavy volume fraction
//! 0.45, started on an fcc lattice) in a periodic box, the case loading is meant for;
//! observables the compressibility Z of the collision virial (loads and restitutions
//! exchange momentum too, and the responder counts it) and the mean free time of the light
//! species. The nerve terminal: the compact PNT scene, whose Figure-15 series (vesicles
//! remaining, mean normalized distance from the active zone) is compared with the exact
//! run's sample by sample.

use std::cell::RefCell;
use std::rc::Rc;

use super::Row;
use crate::devs::{Engine, Observer, PortId, Time};
use crate::pnt::observe::{run_pnt, PntRunOptions, Sample};
use crate::pnt::Pnt;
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

/// The nerve terminal of the suite: the compact PNT scene (`crate::pnt::COMPACT_SCENE`) with
/// its seed, end and action potentials set here.
#[derive(Clone, Debug, PartialEq)]
pub struct PntLoadingSetup {
    pub seed: u64,
    /// `pnt.until`: the run covers [0, until], sampled every `pnt.sample_interval`.
    pub until: f64,
    /// `pnt.action_potentials` as (start, interval, count); `None` keeps the scene's.
    pub action_potentials: Option<(f64, f64, u32)>,
}

/// What one PNT run measured: its Figure-15 samples and its cost.
#[derive(Clone, Debug, PartialEq)]
pub struct PntMeasured {
    pub samples: Vec<Sample>,
    pub events: u64,
    pub seconds: f64,
    pub trace_hash: String,
}

/// The error of a run's Figure-15 series against the exact run's: the RMS over the sample
/// times of the difference in mean normalized distance from the active zone, and in
/// vesicles remaining.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeriesError {
    pub distance: f64,
    pub remaining: f64,
    pub samples: usize,
}

impl PntLoadingSetup {
    /// The scene text: the default scene edited, with a `[loading]` table unless `None`.
    pub fn scene(&self, restitution_time: Option<f64>) -> Result<String, String> {
        let file = "pnt-compact.toml";
        let mut doc =
            super::compact_pnt_document(file, self.seed, self.until, self.action_potentials)?;
        if let (Some(tau), toml::Value::Table(t)) = (restitution_time, &mut doc) {
            let mut loading = toml::map::Map::new();
            loading.insert("restitution_time".into(), toml::Value::Float(tau));
            t.insert("loading".into(), toml::Value::Table(loading));
        }
        toml::to_string(&doc).map_err(|e| format!("{file}: {e}"))
    }
}

/// Runs the nerve terminal with the given restitution time (`None`: no loading at all).
pub fn measure_pnt(
    setup: &PntLoadingSetup,
    restitution_time: Option<f64>,
) -> Result<PntMeasured, String> {
    let name = format!("pnt-compact.toml, seed {}", setup.seed);
    let scene = parse_scene(&setup.scene(restitution_time)?, &name).map_err(|e| e.to_string())?;
    let pnt = Pnt::from_scene(scene).map_err(|e| e.to_string())?;
    let r = run_pnt(&pnt, &PntRunOptions::default()).map_err(|e| e.to_string())?;
    Ok(PntMeasured {
        samples: r.samples,
        events: r.stats.events,
        seconds: r.stats.wall_seconds,
        trace_hash: r.stats.trace_hash,
    })
}

/// [`SeriesError`] of `run` against `exact`, which must be sampled at the same times.
pub fn series_error(run: &[Sample], exact: &[Sample]) -> Result<SeriesError, String> {
    if run.len() != exact.len() || run.iter().zip(exact).any(|(a, b)| a.t != b.t) {
        return Err(format!(
            "Figure-15 series sampled at different times ({} and {} samples)",
            run.len(),
            exact.len()
        ));
    }
    let rms = |f: &dyn Fn(&Sample, &Sample) -> f64| {
        let sum: f64 = run.iter().zip(exact).map(|(a, b)| f(a, b).powi(2)).sum();
        (sum / run.len().max(1) as f64).sqrt()
    };
    Ok(SeriesError {
        distance: rms(&|a, b| a.mean_normalized_distance - b.mean_normalized_distance),
        remaining: rms(&|a, b| a.vesicles_remaining as f64 - b.vesicles_remaining as f64),
        samples: run.len(),
    })
}

/// Observables of the PNT rows. A row's value is the RMS error of [`SeriesError`], a
/// difference from the exact run's series, so its reference is 0.
pub const PNT_DISTANCE: &str = "Figure-15 distance";
pub const PNT_REMAINING: &str = "Figure-15 vesicles remaining";

/// The PNT system of the suite: shorter for `quick`.
pub fn pnt_setup(quick: bool) -> PntLoadingSetup {
    if quick {
        PntLoadingSetup {
            seed: 1,
            until: 100.0,
            action_potentials: Some((50.0, 300.0, 1)),
        }
    } else {
        PntLoadingSetup {
            seed: 1,
            until: 1500.0,
            action_potentials: None,
        }
    }
}

/// The PNT rows: the exact run (its own reference), the exact run of the next seed (the
/// noise floor), and loading at restitution time 0 (which must be the exact run) and at
/// each of `times`, same seed. Each row's value is the RMS difference of its series from
/// the exact run's.
pub fn pnt_rows(quick: bool, times: &[f64], progress: bool) -> Result<Vec<Row>, String> {
    let setup = pnt_setup(quick);
    let report = |what: &str, m: &PntMeasured, e: &SeriesError| {
        if progress {
            eprintln!(
                "restitution PNT {what}: distance RMS error {:.3e}, remaining RMS error {:.3}, {} events, {:.2} s",
                e.distance, e.remaining, m.events, m.seconds
            );
        }
    };
    let exact = measure_pnt(&setup, None)?;
    let mut runs = vec![(
        "PNT exact".to_string(),
        0.0,
        series_error(&exact.samples, &exact.samples)?,
        exact.clone(),
        "self",
    )];
    report("exact", &exact, &runs[0].2);
    let other_setup = PntLoadingSetup {
        seed: setup.seed + 1,
        ..setup.clone()
    };
    let other = measure_pnt(&other_setup, None)?;
    let other_name = format!("PNT exact seed {}", other_setup.seed);
    let e = series_error(&other.samples, &exact.samples)?;
    report(&other_name, &other, &e);
    runs.push((other_name, 0.0, e, other, "exact run"));
    for tau in std::iter::once(0.0).chain(times.iter().copied()) {
        let m = measure_pnt(&setup, Some(tau))?;
        let e = series_error(&m.samples, &exact.samples)?;
        report(&format!("restitution time {tau}"), &m, &e);
        runs.push(("PNT loading".into(), tau, e, m, "exact run"));
    }
    let mut rows = Vec::new();
    for (series, tau, e, m, kind) in runs {
        for (obs, value) in [(PNT_DISTANCE, e.distance), (PNT_REMAINING, e.remaining)] {
            rows.push(Row {
                suite: "restitution",
                series: series.clone(),
                knob: "restitution_time",
                knob_value: tau,
                observable: obs,
                value,
                stat_error: f64::NAN,
                reference: 0.0,
                reference_kind: kind,
                events: m.events,
                wall_seconds: m.seconds,
                extra: vec![("samples", e.samples as f64)],
            });
        }
    }
    Ok(rows)
}
