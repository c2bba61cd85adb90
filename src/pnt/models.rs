//! The PNT's own atomic models (Figure 12): `action` fires action potentials, `kinase` takes
//! synapsin's affinity away at each one and gives it back at a rate, and `fusion` releases
//! docked vesicles. They talk to TPS only through the PNT coupled model's couplings.

use std::cmp::Reverse;
use std::collections::{BTreeSet, BinaryHeap};

use serde::{Deserialize, Serialize};

use crate::devs::{Atomic, Bag, Outbox, Outgoing, PortId, Time};
use crate::tps::msg::{EventKind, Msg, Signal, NONE};
use crate::tps::rng::{exponential, keyed_rng, uniform01, DrawKind};

/// Time of the earliest entry of a queue of particle ids.
fn next_due(q: &BinaryHeap<Reverse<(Time, u32)>>) -> Time {
    q.peek().map_or(Time::INFINITY, |r| r.0 .0)
}

/// A queue of particle ids due at times, as a checkpoint stores it: ascending.
fn queue_entries(q: &BinaryHeap<Reverse<(Time, u32)>>) -> Vec<(Time, u32)> {
    let mut v: Vec<(Time, u32)> = q.iter().map(|r| r.0).collect();
    v.sort();
    v
}

/// The queue a checkpoint's entries describe.
fn queue_from(entries: &[(Time, u32)]) -> BinaryHeap<Reverse<(Time, u32)>> {
    entries.iter().map(|&e| Reverse(e)).collect()
}

/// Why an upper model's state cannot be taken now: outputs decided but not yet sent exist
/// only inside an instant, never at the boundary between two.
fn at_boundary<M: Clone>(model: &str, out: &Outgoing<M>) -> Result<(), String> {
    if out.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "the {model} model has outputs pending: its state is taken between instants only"
        ))
    }
}

/// Takes the ids due by `t` off a queue, in id order (the canonical order of one instant).
fn take_due(q: &mut BinaryHeap<Reverse<(Time, u32)>>, t: Time) -> Vec<u32> {
    let mut ids = Vec::new();
    while let Some(&Reverse((at, id))) = q.peek() {
        if at > t {
            break;
        }
        q.pop();
        ids.push(id);
    }
    ids.sort_unstable();
    ids
}

/// How long synapsin `id` stays without affinity after action potential `k`: an
/// exponential time at `rate` (the kinase's recovery), keyed by the particle and the action
/// potential so that every engine, and the time-stepped baseline, draws the same.
pub fn affinity_recovery_delay(seed: u64, id: u32, k: u32, rate: f64) -> f64 {
    let mut rng = keyed_rng(seed, DrawKind::Affinity, id as u64, NONE as u64, k as u64);
    exponential(&mut rng, rate)
}

/// Whether docked vesicle `id` fuses at action potential `k`, with the release probability.
pub fn fuses(seed: u64, id: u32, k: u32, probability: f64) -> bool {
    let mut rng = keyed_rng(seed, DrawKind::Fusion, id as u64, NONE as u64, k as u64);
    uniform01(&mut rng) < probability
}

/// Fires action potentials at given times, numbered from 0.
#[derive(Clone)]
pub struct Action {
    times: Vec<Time>,
    next: usize,
}

impl Action {
    pub fn new(mut times: Vec<Time>) -> Action {
        times.sort();
        Action { times, next: 0 }
    }

    /// How many action potentials have fired: the whole dynamic state, since the times
    /// come from the scene.
    pub fn fired(&self) -> usize {
        self.next
    }

    /// Continues after `fired` action potentials.
    pub fn restore(&mut self, fired: usize) {
        self.next = fired.min(self.times.len());
    }
}

impl Atomic<Msg> for Action {
    fn output_ports(&self) -> Vec<String> {
        vec!["ap".into()]
    }
    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }
    fn next_event_time(&self, _last: Time) -> Time {
        self.times.get(self.next).copied().unwrap_or(Time::INFINITY)
    }
    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        out.send(0, Msg::Signal(Signal::ActionPotential(self.next as u32)));
    }
    fn internal(&mut self, _t: Time) {
        self.next += 1;
    }
    fn external(&mut self, _t: Time, _e: f64, _bag: &Bag<Msg>) {}
}

/// Phosphorylation: at an action potential every synapsin loses its affinity (which breaks
/// its tethers); each regains it after an exponential time at `recovery_rate`.
#[derive(Clone)]
pub struct Kinase {
    seed: u64,
    species: u16,
    synapsin: Vec<u32>,
    recovery_rate: f64,
    out: Outgoing<Msg>,
    pending: BinaryHeap<Reverse<(Time, u32)>>,
}

impl Kinase {
    pub fn new(seed: u64, species: u16, synapsin: Vec<u32>, recovery_rate: f64) -> Kinase {
        Kinase {
            seed,
            species,
            synapsin,
            recovery_rate,
            out: Outgoing::default(),
            pending: BinaryHeap::new(),
        }
    }

    /// The recoveries still due, at an instant boundary.
    pub fn export(&self) -> Result<Vec<(Time, u32)>, String> {
        at_boundary("kinase", &self.out)?;
        Ok(queue_entries(&self.pending))
    }

    /// Continues with the recoveries [`Kinase::export`] took.
    pub fn restore(&mut self, pending: &[(Time, u32)]) {
        self.pending = queue_from(pending);
    }
}

impl Kinase {
    /// The recoveries due in `[from, to)`, by time and id: what the kinase will send (one
    /// `ParticleAffinity { on: true }` each) unless an action potential comes first.
    pub fn due_between(&self, from: Time, to: Time) -> Vec<(Time, u32)> {
        let mut v: Vec<(Time, u32)> = self
            .pending
            .iter()
            .map(|r| r.0)
            .filter(|&(t, _)| t >= from && t < to)
            .collect();
        v.sort_unstable();
        v
    }
}

impl Atomic<Msg> for Kinase {
    fn input_ports(&self) -> Vec<String> {
        vec!["ap".into()]
    }
    fn output_ports(&self) -> Vec<String> {
        vec!["transition".into()]
    }
    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }
    fn next_event_time(&self, last: Time) -> Time {
        self.out.next_time(last, next_due(&self.pending))
    }
    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        self.out.emit(out);
    }
    fn internal(&mut self, t: Time) {
        if self.out.sent() {
            return;
        }
        for id in take_due(&mut self.pending, t) {
            self.out
                .push(0, Msg::Signal(Signal::ParticleAffinity { id, on: true }));
        }
    }
    fn external(&mut self, t: Time, _e: f64, bag: &Bag<Msg>) {
        for (_, m) in bag {
            if let Msg::Signal(Signal::ActionPotential(k)) = m {
                self.out.push(
                    0,
                    Msg::Signal(Signal::Affinity {
                        species: self.species,
                        on: false,
                    }),
                );
                // A new action potential restarts every recovery.
                self.pending.clear();
                if self.recovery_rate > 0.0 {
                    for &id in &self.synapsin {
                        let delay = affinity_recovery_delay(self.seed, id, *k, self.recovery_rate);
                        self.pending.push(Reverse((t.plus(delay), id)));
                    }
                }
            }
        }
    }
}

/// Exocytosis: tracks which vesicles are docked (tethered to the active zone) from TPS's
/// attachment and detachment outputs; at an action potential each docked vesicle fuses with
/// the release probability after the fusion delay, and is removed from TPS.
#[derive(Clone)]
pub struct Fusion {
    seed: u64,
    vesicle: Vec<bool>,
    probability: f64,
    delay: f64,
    docked: BTreeSet<u32>,
    scheduled: BinaryHeap<Reverse<(Time, u32)>>,
    out: Outgoing<Msg>,
}

/// Input ports of [`Fusion`].
pub const FUSION_AP: PortId = 0;

impl Fusion {
    pub fn new(seed: u64, vesicle: Vec<bool>, probability: f64, delay: f64) -> Fusion {
        Fusion {
            seed,
            vesicle,
            probability,
            delay,
            docked: BTreeSet::new(),
            scheduled: BinaryHeap::new(),
            out: Outgoing::default(),
        }
    }

    pub fn docked(&self) -> usize {
        self.docked.len()
    }

    /// The docked vesicles and the fusions scheduled, at an instant boundary.
    pub fn export(&self) -> Result<FusionState, String> {
        at_boundary("fusion", &self.out)?;
        Ok(FusionState {
            docked: self.docked.iter().copied().collect(),
            scheduled: queue_entries(&self.scheduled),
        })
    }

    /// Continues from a state [`Fusion::export`] took.
    pub fn restore(&mut self, s: &FusionState) {
        self.docked = s.docked.iter().copied().collect();
        self.scheduled = queue_from(&s.scheduled);
    }
}

/// The dynamic state of [`Fusion`] between instants.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FusionState {
    /// Docked vesicles, ascending.
    pub docked: Vec<u32>,
    /// Fusions due, ascending by time then id.
    pub scheduled: Vec<(Time, u32)>,
}

impl Atomic<Msg> for Fusion {
    fn input_ports(&self) -> Vec<String> {
        vec![
            "ap".into(),
            "attachment".into(),
            "detachment".into(),
            "escape".into(),
        ]
    }
    fn output_ports(&self) -> Vec<String> {
        vec!["remove".into()]
    }
    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }
    fn next_event_time(&self, last: Time) -> Time {
        self.out.next_time(last, next_due(&self.scheduled))
    }
    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        self.out.emit(out);
    }
    fn internal(&mut self, t: Time) {
        if self.out.sent() {
            return;
        }
        for id in take_due(&mut self.scheduled, t) {
            let kind = EventKind::Fusion;
            self.out.push(0, Msg::Remove { id, kind });
        }
    }
    fn external(&mut self, t: Time, _e: f64, bag: &Bag<Msg>) {
        for (port, m) in bag {
            match (port, m) {
                (0, Msg::Signal(Signal::ActionPotential(k))) => {
                    for &id in &self.docked {
                        if fuses(self.seed, id, *k, self.probability) {
                            self.scheduled.push(Reverse((t.plus(self.delay), id)));
                        }
                    }
                }
                (_, Msg::Physics(r))
                    if r.ids[1] == NONE && self.vesicle.get(r.ids[0] as usize) == Some(&true) =>
                {
                    // Docking is a vesicle's tether to a wall point: a record with no partner.
                    match r.kind {
                        EventKind::Attachment => {
                            self.docked.insert(r.ids[0]);
                        }
                        EventKind::Detachment | EventKind::Fusion | EventKind::Escape => {
                            self.docked.remove(&r.ids[0]);
                        }
                        _ => {}
                    }
                }
                _ => {}
            }
        }
    }
}

/// Vesicle recycling: a fused vesicle comes back `delay` after its fusion, at a free spot
/// of the compartment (TPS's responder picks it).
#[derive(Clone)]
pub struct Recycle {
    delay: f64,
    center: glam::DVec3,
    radius: f64,
    due: BinaryHeap<Reverse<(Time, u32)>>,
    out: Outgoing<Msg>,
}

impl Recycle {
    pub fn new(delay: f64, center: glam::DVec3, radius: f64) -> Recycle {
        Recycle {
            delay,
            center,
            radius,
            due: BinaryHeap::new(),
            out: Outgoing::default(),
        }
    }

    /// The returns still due, at an instant boundary.
    pub fn export(&self) -> Result<Vec<(Time, u32)>, String> {
        at_boundary("recycle", &self.out)?;
        Ok(queue_entries(&self.due))
    }

    /// Continues with the returns [`Recycle::export`] took.
    pub fn restore(&mut self, due: &[(Time, u32)]) {
        self.due = queue_from(due);
    }
}

impl Atomic<Msg> for Recycle {
    fn input_ports(&self) -> Vec<String> {
        vec!["escape".into()]
    }
    fn output_ports(&self) -> Vec<String> {
        vec!["insert".into()]
    }
    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }
    fn next_event_time(&self, last: Time) -> Time {
        self.out.next_time(last, next_due(&self.due))
    }
    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        self.out.emit(out);
    }
    fn internal(&mut self, t: Time) {
        if self.out.sent() {
            return;
        }
        for id in take_due(&mut self.due, t) {
            let (center, radius) = (self.center, self.radius);
            self.out.push(0, Msg::Insert { id, center, radius });
        }
    }
    fn external(&mut self, t: Time, _e: f64, bag: &Bag<Msg>) {
        for (_, m) in bag {
            if let Msg::Physics(r) = m {
                if r.kind == EventKind::Fusion {
                    self.due.push(Reverse((t.plus(self.delay), r.ids[0])));
                }
            }
        }
    }
}
