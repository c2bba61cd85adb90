//! Checkpointing a TPS run and resuming it: what a checkpoint file holds (the scene's text,
//! how the run was asked to go, the state at an event boundary, the trace and statistics
//! window so far) and the loop that takes a run to its end, stopping at every multiple of
//! the checkpoint period to write one. Stopping at a boundary changes nothing of what the
//! run commits, so a resumed run commits the uninterrupted run's trace bit for bit.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::observe::PhysicsTrace;
use super::run::WindowState;
use super::sector::AnyTpsRun;
use super::state::TpsState;
use crate::checkpoint::{checkpoint_file_name, write_checkpoint, RunCheckpoint};
use crate::devs::Time;

/// How far a run goes after its warm-up.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Goal {
    /// This much simulated time after the warm-up (events at its end included).
    Until(f64),
    /// This many physics events after the warm-up (finishing the instant of the last).
    Events(u64),
}

/// How the run was asked to go: everything a resume needs besides the dynamic state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunPlan {
    /// The scene file's text and name, so a resume needs no other file.
    pub scene_text: String,
    pub scene_file: String,
    pub seed: Option<u64>,
    /// `sequential` or `parallel` (the engine the run is on, `auto` resolved).
    pub engine: String,
    /// The label the stats carry (`auto: ...` included).
    pub engine_label: String,
    pub threads: Option<usize>,
    /// The physics-event count at which the warm-up ends.
    pub warmup_target: u64,
    pub goal: Goal,
    /// Checkpoint period in simulated time, and the time its multiples count from.
    pub every: Option<f64>,
    pub origin: Time,
    /// The next checkpoint is at `origin + next * every`.
    pub next: u64,
    pub checkpoint_dir: Option<PathBuf>,
    /// Output folder, stats copy and trace file of the run.
    pub out: PathBuf,
    pub stats: Option<PathBuf>,
    pub trace: Option<PathBuf>,
}

/// A checkpoint of a TPS run: the payload of [`crate::checkpoint`]'s container.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TpsCheckpoint {
    pub plan: RunPlan,
    pub state: TpsState,
    pub trace: PhysicsTrace,
    /// The statistics window; `None` while the run is still warming up.
    pub window: Option<WindowState>,
    /// The sector engine's own counters, on that engine.
    pub sectors: Option<super::sector::SectorCarry>,
}

/// A run with its plan, driven to its end by [`TpsJob::drive`].
pub struct TpsJob {
    pub run: AnyTpsRun,
    pub plan: RunPlan,
    /// Whether the statistics window has begun (the warm-up is over).
    pub windowed: bool,
    /// Checkpoint files written, in order.
    pub written: Vec<PathBuf>,
}

impl TpsJob {
    /// The time of the next checkpoint, or infinity without a period.
    fn next_checkpoint(&self) -> Time {
        match self.plan.every {
            Some(dt) => self.plan.origin.plus(dt * self.plan.next as f64),
            None => Time::INFINITY,
        }
    }

    /// Writes a checkpoint of the run where it stands into `dir`, returning its path.
    pub fn checkpoint(&mut self, dir: &Path) -> Result<PathBuf, String> {
        let state = self.run.take_state()?;
        let ck = TpsCheckpoint {
            plan: self.plan.clone(),
            window: self.windowed.then(|| self.run.window_state()),
            trace: self.run.trace().clone(),
            sectors: self.run.carry(),
            state,
        };
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let path = dir.join(checkpoint_file_name(ck.state.t));
        write_checkpoint(&path, &RunCheckpoint::Tps(Box::new(ck))).map_err(|e| e.to_string())?;
        self.written.push(path.clone());
        Ok(path)
    }

    /// The periodic checkpoint at boundary `c`, where the run stands.
    fn periodic(&mut self, c: Time) -> Result<(), String> {
        self.plan.next += 1;
        let dir = self
            .plan
            .checkpoint_dir
            .clone()
            .ok_or("a checkpoint period needs a checkpoint folder")?;
        let path = self.checkpoint(&dir)?;
        debug_assert_eq!(
            crate::checkpoint::checkpoint_time(
                &path.file_name().unwrap_or_default().to_string_lossy()
            ),
            Some(c)
        );
        Ok(())
    }

    /// Runs physics events up to `target`, writing the checkpoints due on the way.
    fn events_to(
        &mut self,
        target: u64,
        progress: &mut impl FnMut(Time, u64),
    ) -> Result<(), String> {
        loop {
            let c = self.next_checkpoint();
            let done = self.run.run_events_to(target, c, &mut *progress)?;
            if done || self.run.interrupted() || c.is_infinite() {
                return Ok(());
            }
            self.periodic(c)?;
        }
    }

    /// Takes the run through its warm-up and to its goal (or until a stop is asked for),
    /// writing a checkpoint at every multiple of the period.
    pub fn drive(&mut self, mut progress: impl FnMut(Time, u64)) -> Result<(), String> {
        if !self.windowed {
            self.events_to(self.plan.warmup_target, &mut progress)?;
            if self.run.interrupted() {
                return Ok(());
            }
            self.run.begin_window();
            self.windowed = true;
        }
        let w = self.run.window_state();
        match self.plan.goal {
            Goal::Events(n) => self.events_to(w.physics_events + n, &mut progress),
            Goal::Until(dt) => {
                let end = w.t.plus(dt);
                loop {
                    let c = self.next_checkpoint();
                    if c > end {
                        return self.run.run_until(end, &mut progress);
                    }
                    self.run.run_to_boundary(c, &mut progress)?;
                    if self.run.interrupted() {
                        return Ok(());
                    }
                    self.periodic(c)?;
                }
            }
        }
    }
}
