//! The PNT on the sector engine. The upper hierarchy (action, kinase, fusion, recycle)
//! stays sequential, on its own simulator of the upper models alone
//! ([`Pnt::build_upper`]); TPS runs in sector windows that never cross an upper event:
//!
//! - a window ends at the next internal event of an upper model other than the kinase;
//! - the TPS records that go up (attachment, detachment, escape ports) are delivered to the
//!   upper models at their times, in commit order, after the window commits. The upper
//!   models only note them (fusion's docked set); a record that made an upper model act
//!   before the committed boundary is an error, never a silent divergence;
//! - the kinase's recoveries (affinity regained, one particle each, no output from TPS)
//!   are known ahead until the next action potential; they are inputs at their times to
//!   every set of sector models, inside windows;
//! - at any other upper event (an action potential, a fusion, an insertion) the instant
//!   runs on the whole PNT model, built from the committed TPS state and the upper models'
//!   states, exactly as the sequential simulator runs it.
//!
//! So every TPS event is committed as in the sequential PNT run, and the trace is its
//! trace (docs/parallel.md).

use std::sync::Arc;

use super::models::Kinase;
use super::observe::EventCounter;
use super::resume::PntModelState;
use super::{Pnt, Uppers};
use crate::devs::{Engine, Observer, PortId, Simulator, Time};
use crate::tps::msg::{EventKind, Msg, Signal};
use crate::tps::observe::PhysicsTrace;
use crate::tps::responder::Responder;
use crate::tps::run::{Provenance, RunStats, WindowState};
use crate::tps::sector::{SectorOptions, SectorRun};

/// Notes the action potentials a whole-model instant fires (fusions and escapes are
/// logged from the committed records).
struct InstantLog<'a> {
    log: &'a mut EventCounter,
}

impl Observer<Msg> for InstantLog<'_> {
    fn on_output(&mut self, t: Time, _model: u32, _port: PortId, msg: &Msg) {
        let Msg::Signal(Signal::ActionPotential(k)) = msg else {
            return;
        };
        self.log.note_action_potential(t, *k);
    }
}

/// The kinase's outputs at an instant where it alone acts.
#[derive(Default)]
struct KinaseOut {
    regained: Vec<u32>,
    other: bool,
}

impl Observer<Msg> for KinaseOut {
    fn on_output(&mut self, _t: Time, _model: u32, _port: PortId, msg: &Msg) {
        match msg {
            Msg::Signal(Signal::ParticleAffinity { id, on: true }) => self.regained.push(*id),
            _ => self.other = true,
        }
    }
}

/// A PNT run on the sector engine.
pub struct PntSectorRun {
    pnt: Pnt,
    pub tps: SectorRun,
    upper: Simulator<Msg>,
    pub log: EventCounter,
    /// Instants run on the whole PNT model, and kinase recoveries taken inside windows.
    pub whole_instants: u64,
    pub kinase_instants: u64,
    /// The kinase's recoveries before this are scheduled into the TPS run already.
    scheduled_until: Time,
}

impl PntSectorRun {
    /// A run from the scene's start; `keep_trace` keeps the trace bytes (for a trace file).
    pub fn new(pnt: &Pnt, opts: &SectorOptions, keep_trace: bool) -> Result<PntSectorRun, String> {
        let mut tps = SectorRun::new(&pnt.scene.system, opts, keep_trace)?;
        tps.listen_upward();
        let upper = Self::upper_sim(pnt, pnt.uppers(), tps.state().t)?;
        Ok(PntSectorRun {
            pnt: pnt.clone(),
            tps,
            upper,
            log: EventCounter::default(),
            whole_instants: 0,
            kinase_instants: 0,
            scheduled_until: Time::ZERO,
        })
    }

    fn upper_sim(pnt: &Pnt, u: Uppers, t: Time) -> Result<Simulator<Msg>, String> {
        let flat = pnt.build_upper(u).flatten().map_err(|e| e.to_string())?;
        // Every upper model's schedule is absolute and nothing is pending at a boundary,
        // so a simulator started at `t` continues the one it replaces.
        Simulator::from_flat(flat, Engine::Sequential, t).map_err(|e| e.to_string())
    }

    pub fn now(&self) -> Time {
        self.tps.now()
    }

    pub fn physics_events(&self) -> u64 {
        self.tps.physics_events()
    }

    pub fn interrupted(&self) -> bool {
        self.tps.interrupted
    }

    /// The responder's view of the committed state (for samples and frames).
    pub fn responder(&self) -> Responder {
        let s = self.tps.state();
        Responder::restore(
            Arc::clone(&self.pnt.scene.system.world),
            s.particles.clone(),
            s.responder.clone(),
        )
    }

    /// Steps the upper models through every instant before `t`: kinase recoveries only
    /// (everything else is a window's end), whose outputs the sector models took already.
    fn kinase_before(&mut self, t: Time) -> Result<(), String> {
        while self.upper.next_time() < t {
            let mut out = KinaseOut::default();
            let at = self.upper.next_time();
            while self.upper.next_time() == at {
                self.upper.step(&mut out).map_err(|e| e.to_string())?;
            }
            if out.other {
                return Err(format!(
                    "sector engine: an upper model other than the kinase acted at {} inside a window",
                    at.as_f64()
                ));
            }
            self.kinase_instants += 1;
        }
        Ok(())
    }

    /// Hands the records TPS committed upward to the upper models at their times, in
    /// time order with the kinase's recoveries, up to the boundary TPS stands at.
    fn deliver(&mut self) -> Result<(), String> {
        let flat = self.upper.flat();
        let port = |name: &str| flat.root_input_port(name).ok_or("no upper input port");
        let (att, det, esc) = (port("attachment")?, port("detachment")?, port("escape")?);
        for (t, r) in self.tps.take_upward() {
            self.log.record(t, r.kind, r.ids[0]);
            let p = match r.kind {
                EventKind::Attachment => att,
                EventKind::Detachment => det,
                _ => esc,
            };
            self.kinase_before(t)?;
            self.upper
                .inject(t, p, Msg::Physics(r))
                .map_err(|e| e.to_string())?;
            while self.upper.next_time() <= t {
                self.upper
                    .step(&mut KinaseOut::default())
                    .map_err(|e| e.to_string())?;
            }
        }
        let b = self.tps.state().t;
        self.kinase_before(b)
    }

    /// The next internal event time of the upper models other than the kinase.
    fn next_upper_event(&self) -> Time {
        let flat = self.upper.flat();
        (0..flat.len())
            .filter(|&i| self.upper.model::<Kinase>(i).is_none())
            .map(|i| self.upper.model_times(i).1)
            .min()
            .unwrap_or(Time::INFINITY)
    }

    /// Gives the TPS run the kinase's recoveries before `limit` as inputs at their times.
    fn schedule_recoveries(&mut self, limit: Time) -> Result<(), String> {
        let from = self.scheduled_until.max(self.tps.state().t);
        let flat = self.upper.flat();
        let Some(k) = (0..flat.len()).find(|&i| self.upper.model::<Kinase>(i).is_some()) else {
            return Ok(());
        };
        if from >= limit {
            return Ok(());
        }
        let due = self
            .upper
            .model::<Kinase>(k)
            .expect("found")
            .due_between(from, limit);
        self.scheduled_until = limit;
        let inputs = due
            .into_iter()
            .map(|(t, id)| (t, Msg::Signal(Signal::ParticleAffinity { id, on: true })))
            .collect();
        self.tps.schedule_inputs(inputs)
    }

    /// Runs every event up to and including `until`.
    pub fn run_until(&mut self, until: Time) -> Result<(), String> {
        self.run_before(until.next_up())
    }

    /// Runs every event before `end` (none at it): afterwards, unless interrupted, the run
    /// stands at boundary `end`.
    pub fn run_before(&mut self, end: Time) -> Result<(), String> {
        loop {
            let tu = self.next_upper_event();
            let limit = tu.min(end);
            self.schedule_recoveries(limit)?;
            if self.tps.state().t < limit {
                self.tps.run_to_boundary(limit, |_| {})?;
                if self.tps.interrupted {
                    return Ok(());
                }
            }
            self.deliver()?;
            if self.next_upper_event() != tu {
                if self.next_upper_event() < self.tps.state().t {
                    return Err(format!(
                        "sector engine: an upper model acted at {} on a record from inside a window that ended at {}",
                        self.next_upper_event().as_f64(),
                        self.tps.state().t.as_f64()
                    ));
                }
                continue;
            }
            if tu >= end {
                return Ok(());
            }
            self.upper_instant()?;
        }
    }

    /// The upper event at the boundary the committed TPS state stands at, on the whole
    /// PNT model.
    fn upper_instant(&mut self) -> Result<(), String> {
        let uppers = Uppers::take(&self.upper)?;
        let pnt = &self.pnt;
        let mut obs = InstantLog { log: &mut self.log };
        let sim = self
            .tps
            .run_instant_within(|tps| pnt.build_from(tps, uppers), &mut obs)?;
        self.whole_instants += 1;
        // The instant's upward records reached the upper models inside the whole model.
        for (t, r) in self.tps.take_upward() {
            self.log.record(t, r.kind, r.ids[0]);
        }
        let uppers = Uppers::take(&sim)?;
        self.upper = Self::upper_sim(&self.pnt, uppers, self.tps.state().t)?;
        Ok(())
    }

    /// Every model's state at the boundary the committed TPS state stands at (after an
    /// interruption too: the committed records are handed up first).
    pub fn model_state(&mut self) -> Result<PntModelState, String> {
        self.deliver()?;
        Ok(PntModelState {
            tps: self.tps.state().clone(),
            upper: Uppers::take(&self.upper)?.export()?,
        })
    }

    /// The run continuing from a checkpoint's `state`, with its `trace`, statistics
    /// `window` and `log`.
    pub fn resume(
        pnt: &Pnt,
        opts: &SectorOptions,
        state: &PntModelState,
        trace: PhysicsTrace,
        window: WindowState,
        log: EventCounter,
    ) -> Result<PntSectorRun, String> {
        pnt.check_state(state)?;
        let keep = trace.keeps_bytes();
        let mut tps = SectorRun::from_state(&pnt.scene.system, state.tps.clone(), opts, keep)?;
        tps.trace = trace;
        tps.restore_window(window);
        tps.listen_upward();
        let mut uppers = pnt.uppers();
        uppers.restore(&state.upper);
        let upper = Self::upper_sim(pnt, uppers, state.tps.t)?;
        Ok(PntSectorRun {
            pnt: pnt.clone(),
            tps,
            upper,
            log,
            whole_instants: 0,
            kinase_instants: 0,
            scheduled_until: state.tps.t,
        })
    }

    pub fn stats(&mut self, provenance: Provenance) -> RunStats {
        self.tps.stats(provenance)
    }
}
