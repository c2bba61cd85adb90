//! The sector engine's window length against the sequential run: a melted hard-sphere gas
//! (started on an fcc lattice, warmed up sequentially) continued once by the sequential
//! simulator and then by the sector engine at each window setting, from the same state and
//! over the same simulated time. The engine's contract is the sequential trace bit for bit,
//! so the error is whether the trace hash differs; the window may only change wall time.

use crate::devs::{Engine, Time};
use crate::scene::gas::{gas_scene, GasOptions};
use crate::scene::parse_scene;
use crate::scene::spec::Lattice;
use crate::tps::build::System;
use crate::tps::observe::PhysicsTrace;
use crate::tps::run::{Provenance, RunStats, TpsRun};
use crate::tps::sector::{SectorOptions, SectorRun, SectorStats};
use crate::tps::state::TpsState;

/// The gas, how long it runs and on how many threads the sector engine runs.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowSetup {
    /// Spheres on an fcc lattice: 4k³.
    pub n: usize,
    /// Volume fraction.
    pub eta: f64,
    pub seed: u64,
    /// Simulated time run sequentially before the compared span (the lattice melts).
    pub warmup: f64,
    /// Simulated time of the compared span.
    pub duration: f64,
    pub threads: usize,
}

/// What one run of the compared span measured.
#[derive(Clone, Debug, PartialEq)]
pub struct WindowMeasured {
    pub trace_hash: String,
    pub compressibility_z: f64,
    pub mean_free_time: f64,
    pub events: u64,
    pub seconds: f64,
    /// The sector engine's figures (`None` for the sequential run).
    pub sector: Option<SectorStats>,
}

impl WindowMeasured {
    fn from_stats(s: RunStats) -> WindowMeasured {
        WindowMeasured {
            trace_hash: s.trace_hash,
            compressibility_z: s.compressibility_z.unwrap_or(f64::NAN),
            mean_free_time: s.mean_free_time.unwrap_or(f64::NAN),
            events: s.events,
            seconds: s.wall_seconds,
            sector: s.parallel,
        }
    }
}

/// The warmed-up gas every run of a suite starts from.
pub struct WarmGas {
    pub system: System,
    pub state: TpsState,
    /// The end of the compared span.
    pub until: Time,
}

impl WindowSetup {
    pub fn scene(&self) -> Result<String, String> {
        gas_scene(&GasOptions {
            n: self.n,
            eta: self.eta,
            seed: self.seed,
            lattice: Lattice::Fcc,
            kt: 1.0,
            ri_rate: None,
            ri_alpha: 0.0,
        })
    }

    /// Builds the gas and runs the warm-up sequentially, stopping at a boundary (every event
    /// before it done, none at or after it) where a state can be taken. Returns the gas and
    /// the sequential run standing at that boundary, which [`measure_sequential`] continues.
    pub fn warm_up(&self) -> Result<(WarmGas, TpsRun), String> {
        let scene = parse_scene(&self.scene()?, "<window gas>").map_err(|e| e.to_string())?;
        let mut run = TpsRun::new(scene.system.build("TPS"), Engine::Sequential, false)
            .map_err(|e| e.to_string())?;
        let t = run.now().plus(self.warmup);
        run.run_before(t).map_err(|e| e.to_string())?;
        let gas = WarmGas {
            state: run.export_state(t),
            until: t.plus(self.duration),
            system: scene.system,
        };
        Ok((gas, run))
    }
}

/// The compared span on the sequential simulator (the reference), continuing the warm-up
/// run; its trace starts afresh at the boundary, as the sector runs' do.
pub fn measure_sequential(gas: &WarmGas, mut run: TpsRun) -> Result<WindowMeasured, String> {
    run.trace = PhysicsTrace::new(run.responder, false);
    run.begin_window();
    run.run_until(gas.until, |_| {})
        .map_err(|e| e.to_string())?;
    Ok(WindowMeasured::from_stats(run.stats(Provenance::default())))
}

/// The compared span on the sector engine with a fixed window length (`None`: adaptive).
pub fn measure_sectors(
    gas: &WarmGas,
    threads: usize,
    window: Option<f64>,
) -> Result<WindowMeasured, String> {
    let opts = SectorOptions {
        threads: Some(threads),
        window,
        ..SectorOptions::default()
    };
    let mut run = SectorRun::from_state(&gas.system, gas.state.clone(), &opts, false)?;
    run.run_until(gas.until, |_| {})?;
    Ok(WindowMeasured::from_stats(run.stats(Provenance::default())))
}
