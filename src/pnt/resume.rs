//! Checkpointing a nerve-terminal run and resuming it: the state of the upper models
//! (action, kinase, fusion, recycle) beside the TPS state, what the run has observed so far
//! (samples, event log, snapshots, trajectory frames) and how it was asked to go. Like a TPS
//! checkpoint it is taken at an event boundary, so a resumed run commits the uninterrupted
//! run's trace bit for bit and appends to the same output series.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::models::FusionState;
use super::observe::Observed;
use crate::devs::Time;
use crate::tps::observe::PhysicsTrace;
use crate::tps::run::{TpsRun, WindowState};
use crate::tps::state::TpsState;

/// The upper models' dynamic state between instants (their parameters come from the scene).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UpperState {
    /// Action potentials fired so far.
    pub fired: usize,
    /// Synapsin affinity recoveries due (empty without synapsin).
    pub kinase: Vec<(Time, u32)>,
    pub fusion: FusionState,
    /// Vesicle returns due (empty without recycling).
    pub recycle: Vec<(Time, u32)>,
}

impl UpperState {
    /// Checks that a system of `n` particles and `aps` action potentials can continue from
    /// this state: every particle id in range, every time finite, no more action potentials
    /// fired than there are (see [`crate::tps::state::TpsState::check`] for why).
    pub fn check(&self, n: usize, aps: usize) -> Result<(), String> {
        if self.fired > aps {
            return Err(format!(
                "{} action potentials fired, but the scene has {aps}",
                self.fired
            ));
        }
        let queues = [
            ("kinase", &self.kinase),
            ("fusion", &self.fusion.scheduled),
            ("recycle", &self.recycle),
        ];
        for (model, q) in queues {
            for &(t, id) in q.iter() {
                if id as usize >= n || !t.is_finite() {
                    return Err(format!(
                        "the {model} model has particle {id} due at {t}, with {n} particles"
                    ));
                }
            }
        }
        if let Some(&id) = self.fusion.docked.iter().find(|&&id| id as usize >= n) {
            return Err(format!(
                "docked vesicle {id} is not one of the {n} particles"
            ));
        }
        Ok(())
    }
}

/// Every model's state of a PNT coupled model at boundary `tps.t`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PntModelState {
    pub tps: TpsState,
    pub upper: UpperState,
}

/// How a PNT run was asked to go: everything a resume needs besides the dynamic state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PntPlan {
    /// The scene file's text and name, so a resume needs no other file.
    pub scene_text: String,
    pub scene_file: String,
    pub seed: Option<u64>,
    /// The engine's name as `run --engine` takes it, and its thread count.
    pub engine: String,
    pub threads: Option<usize>,
    /// The simulated time the run ends at.
    pub until: f64,
    /// Trajectory frame interval asked for on the command line (the scene's otherwise).
    pub xyz_every: Option<f64>,
    /// Checkpoint period in simulated time; the next checkpoint is at `next * every`.
    pub every: Option<f64>,
    pub next: u64,
    pub checkpoint_dir: PathBuf,
    /// Output folder, stats copy and trace file of the run.
    pub out: Option<PathBuf>,
    pub stats: Option<PathBuf>,
    #[serde(default)]
    pub trace: Option<PathBuf>,
}

impl PntPlan {
    /// The time of the next periodic checkpoint, or infinity without a period.
    pub fn next_checkpoint(&self) -> Time {
        match self.every {
            Some(dt) => Time::ZERO.plus(dt * self.next as f64),
            None => Time::INFINITY,
        }
    }
}

/// A checkpoint of a PNT run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PntCheckpoint {
    pub plan: PntPlan,
    pub state: PntModelState,
    pub trace: PhysicsTrace,
    pub window: WindowState,
    pub observed: Observed,
    /// The sector engine's own counters, on that engine.
    pub sectors: Option<crate::tps::sector::SectorCarry>,
}

/// The upper models' state of a PNT run standing at an instant boundary.
pub fn upper_state(run: &TpsRun) -> Result<UpperState, String> {
    super::Uppers::take(&run.sim)?.export()
}

/// Every model's state of a PNT run, after finishing the instant it stands in: the state at
/// the boundary just after it.
pub fn take_state(run: &mut TpsRun) -> Result<PntModelState, String> {
    let b = run.finish_instant().map_err(|e| e.to_string())?;
    let upper = upper_state(run)?;
    Ok(PntModelState {
        tps: run.export_state(b),
        upper,
    })
}
