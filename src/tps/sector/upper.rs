//! What the upper hierarchy of a PNT (action, kinase, fusion, recycle) needs from a sector
//! run: the committed records that go up to it, in commit order; inputs that concern one
//! particle each and make no output (affinity regained), taken inside windows; and
//! instants run on the whole system inside a model the caller builds around it (action
//! potentials, fusions, insertions), committed like a serial round.

use super::super::msg::{EventKind, Msg, PhysicsRecord, Signal};
use super::SectorRun;
use crate::devs::{Coupled, Engine, Observer, PortId, Simulator, Time};

/// Whether a committed record leaves TPS on a port the upper hierarchy listens to
/// (attachment, detachment, escape).
pub fn goes_up(kind: EventKind) -> bool {
    matches!(
        kind,
        EventKind::Attachment | EventKind::Detachment | EventKind::Escape | EventKind::Fusion
    )
}

/// Every TPS record, to a caller's observer, with the responder's index in its model.
struct Tee<'a> {
    responder: u32,
    records: Vec<(Time, PhysicsRecord)>,
    extra: &'a mut dyn Observer<Msg>,
}

impl Observer<Msg> for Tee<'_> {
    fn on_output(&mut self, t: Time, model: u32, port: PortId, msg: &Msg) {
        if model == self.responder {
            if let Msg::Physics(r) = msg {
                self.records.push((t, *r));
            }
        }
        self.extra.on_output(t, model, port, msg);
    }
}

/// Injects the scheduled `inputs` in `[from, to)` into `sim` (a TPS model); returns the
/// particles they concern.
pub(super) fn inject_inputs(
    sim: &mut Simulator<Msg>,
    inputs: &[(Time, Msg)],
    from: Time,
    to: Time,
) -> Result<Vec<u32>, String> {
    let a = inputs.partition_point(|x| x.0 < from);
    let b = inputs.partition_point(|x| x.0 < to);
    if a >= b {
        return Ok(Vec::new());
    }
    let port = sim
        .flat()
        .root_input_port(super::super::build::tps_port::IN_TRANSITION)
        .ok_or("the TPS model has no transition port")?;
    let mut touched = Vec::with_capacity(b - a);
    for (t, m) in &inputs[a..b] {
        touched.push(input_particle(m)?);
        sim.inject(*t, port, m.clone()).map_err(|e| e.to_string())?;
    }
    Ok(touched)
}

/// The one particle a scheduled input concerns.
fn input_particle(m: &Msg) -> Result<u32, String> {
    match m {
        Msg::Signal(Signal::ParticleAffinity { id, .. }) => Ok(*id),
        other => Err(format!(
            "sector engine: a scheduled input must concern one particle, not {other:?}"
        )),
    }
}

impl SectorRun {
    /// From now on, keeps the committed records that go up (see [`goes_up`]).
    pub fn listen_upward(&mut self) {
        self.upper_log.get_or_insert_with(Vec::new);
    }

    /// The records that went up since the last call, in commit order.
    pub fn take_upward(&mut self) -> Vec<(Time, PhysicsRecord)> {
        self.upper_log
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    pub(super) fn tap(&mut self, t: Time, r: &PhysicsRecord) {
        if let Some(log) = &mut self.upper_log {
            if goes_up(r.kind) {
                log.push((t, *r));
            }
        }
    }

    /// Schedules inputs to the TPS model's `transition` port at given times, to be taken
    /// inside windows: inputs that concern one particle each and make no output (the
    /// kinase's affinity recoveries), so that every set of models that holds a copy of the
    /// particle takes the input at its time, as the sequential run's responder does, and a
    /// window need not end there.
    pub fn schedule_inputs(&mut self, mut inputs: Vec<(Time, Msg)>) -> Result<(), String> {
        if inputs.iter().any(|x| x.0 < self.state.t) {
            return Err("sector engine: an input scheduled in the committed past".into());
        }
        let all = std::sync::Arc::make_mut(&mut self.inputs);
        all.append(&mut inputs);
        all.sort_by_key(|x| x.0);
        Ok(())
    }

    pub(super) fn drop_spent_inputs(&mut self) {
        let t = self.state.t;
        if self.inputs.first().is_some_and(|x| x.0 < t) {
            std::sync::Arc::make_mut(&mut self.inputs).retain(|x| x.0 >= t);
        }
    }

    /// Runs the instant the run stands at on the whole system, inside the model `wrap`
    /// builds around the TPS model (built from the committed state), and commits it: every
    /// step at that instant, the TPS records in the trace, the state just after it. Gives
    /// the model back so that the caller can take its own models' states from it.
    pub fn run_instant_within(
        &mut self,
        wrap: impl FnOnce(Coupled<Msg>) -> Coupled<Msg>,
        obs: &mut dyn Observer<Msg>,
    ) -> Result<Simulator<Msg>, String> {
        let clock = std::time::Instant::now();
        self.live = None;
        self.changed = std::sync::Arc::new(None);
        let at = self.state.t;
        let tps = self
            .system
            .build_from_state("TPS", [1, 1, 1], &self.state, None)?;
        let flat = wrap(tps).flatten().map_err(|e| e.to_string())?;
        let (responder, ri) = super::super::state::locate(&flat);
        let responder = responder.ok_or("no responder")?;
        let mut sim =
            Simulator::from_flat(flat, Engine::Sequential, at).map_err(|e| e.to_string())?;
        sim.set_livelock_bound(super::super::run::TPS_LIVELOCK_BOUND);
        let mut tee = Tee {
            responder: responder as u32,
            records: Vec::new(),
            extra: obs,
        };
        while sim.next_time() <= at {
            sim.step(&mut tee).map_err(|e| e.to_string())?;
        }
        // Counted here: the trace holds an instant's records until the next instant.
        let records = std::mem::take(&mut tee.records);
        self.serial_events += records.iter().filter(|r| r.1.kind.is_physics()).count() as u64;
        for (t, r) in records {
            self.horizon = self.horizon.max(t);
            self.tap(t, &r);
            self.trace.commit(t, r);
        }
        self.transitions += sim.stats().transitions();
        let end = at.next_up();
        self.committed_sim_time += end.since(at);
        self.state = std::sync::Arc::new(super::super::state::export(&sim, responder, ri, end));
        self.drop_spent_inputs();
        self.stats.seconds_serial += clock.elapsed().as_secs_f64();
        Ok(sim)
    }
}
