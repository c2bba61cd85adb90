//! The PDEVS simulator: the sequential reference, and the front of the simultaneous-event
//! parallel engine, whose pieces run every phase of a step on worker threads
//! ([`super::parallel`]).
//!
//! One step at time t: λ of every imminent model in flattened order; outputs routed through
//! the flattened couplings into bags, in sender order then emission order; then δconf for
//! imminent models with input, δint for imminent models without, δext for receivers that are
//! not imminent. The parallel engine's pieces fill every bag in that order and commit each
//! model's times as this loop does, and the simulator folds their work lists into the trace
//! in flattened order, so it produces the same bags, states and trace.

use std::any::Any;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::coupled::{Coupled, Dest, FlatModel};
use super::error::DevsError;
use super::model::{transition, Atomic, CopyInPlace, Outbox, PortId, TransitionKind};
use super::parallel::{ParallelExec, PhaseProfile};
use super::piece::{Routing, StepInfo};
use super::schedule::Schedule;
use super::time::Time;
use super::trace::{output_digest, KernelRecord, KernelTrace, TraceDigest};

/// What every message type of a simulation provides.
pub trait Message: Clone + Send + Sync + TraceDigest + 'static {}
impl<T: Clone + Send + Sync + TraceDigest + 'static> Message for T {}

/// Hooks on what the simulator commits. Traces, statistics and model outputs hang here.
#[allow(unused_variables)]
pub trait Observer<M> {
    /// A message emitted by atomic model `model` on its output port `port`.
    fn on_output(&mut self, t: Time, model: u32, port: PortId, msg: &M) {}
    /// A message that left the root model through its output port `port`.
    fn on_root_output(&mut self, t: Time, port: PortId, msg: &M) {}
    /// A committed transition, in canonical order.
    fn on_transition(&mut self, t: Time, model: u32, kind: TransitionKind) {}
    /// Whether `on_output` and `on_root_output` do anything: false lets the simulator skip
    /// the calls, one per message, and lets the parallel engine route on its workers.
    fn observes_outputs(&self) -> bool {
        true
    }
    /// Whether `on_transition` does anything: false lets the simulator skip the calls.
    fn observes_transitions(&self) -> bool {
        true
    }
}

/// An observer that observes nothing.
pub struct NoObserver;
impl<M> Observer<M> for NoObserver {
    fn observes_outputs(&self) -> bool {
        false
    }
    fn observes_transitions(&self) -> bool {
        false
    }
}

/// Which engine runs the steps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Engine {
    Sequential,
    /// Simultaneous events on `threads` threads; steps with fewer than `threshold` active
    /// models run inline so that small models never pay for threads.
    Parallel {
        threads: usize,
        threshold: usize,
    },
}

impl Engine {
    /// Parallel on all available cores with the default threshold.
    pub fn parallel_default() -> Engine {
        Engine::Parallel {
            threads: devs_sync::default_threads(),
            threshold: ParallelExec::<()>::DEFAULT_THRESHOLD,
        }
    }
}

/// Counters of what the simulator did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct KernelStats {
    pub steps: u64,
    pub internal: u64,
    pub external: u64,
    pub confluent: u64,
    /// Messages emitted by λ.
    pub outputs: u64,
    /// Messages delivered into input bags ("events" as DEVStone counts them).
    pub delivered: u64,
    /// The most transitions committed at one instant so far.
    pub max_transitions_at_one_instant: u64,
    /// Steps whose λ or transition phase ran on workers.
    pub parallel_phases: u64,
}

impl KernelStats {
    pub fn transitions(&self) -> u64 {
        self.internal + self.external + self.confluent
    }
}

/// The transition of a model that is imminent only, a receiver only, or both.
const KINDS: [TransitionKind; 3] = [
    TransitionKind::Internal,
    TransitionKind::External,
    TransitionKind::Confluent,
];

/// Default bound on transitions at one instant before the run is stopped as a livelock.
pub const DEFAULT_LIVELOCK_BOUND: u64 = 1 << 40;

#[derive(Clone)]
struct Injected<M> {
    time: Time,
    seq: u64,
    port: PortId,
    msg: M,
}

impl<M> PartialEq for Injected<M> {
    fn eq(&self, o: &Self) -> bool {
        (self.time, self.seq) == (o.time, o.seq)
    }
}
impl<M> Eq for Injected<M> {}
impl<M> PartialOrd for Injected<M> {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl<M> Ord for Injected<M> {
    fn cmp(&self, o: &Self) -> std::cmp::Ordering {
        (self.time, self.seq).cmp(&(o.time, o.seq))
    }
}

/// A PDEVS simulator over a flattened coupled model.
pub struct Simulator<M: Message> {
    flat: FlatModel<M>,
    tl: Vec<Time>,
    tn: Vec<Time>,
    schedule: Schedule,
    bags: Vec<Vec<(PortId, M)>>,
    imminent: Vec<u32>,
    /// Models whose next event is at the instant just committed (`now`), ascending. Zero-time
    /// reschedules are common (DEVStone runs entirely at t = 0 in micro-steps), and keeping
    /// them here instead of in the heap makes each one O(1); they are the imminent set of
    /// the next micro-step, already in flattened order.
    again: Vec<u32>,
    /// Scratch for merging `again` with heap entries due at the same instant.
    merge_scratch: Vec<u32>,
    /// Two bits per model (receiver, imminent), all zero between steps: they plan large
    /// active sets in linear time.
    receiver_bits: Vec<u64>,
    receivers: Vec<u32>,
    work: Vec<(u32, TransitionKind)>,
    next_times: Vec<Time>,
    /// Where each λ writes, reused.
    outbox: Outbox<M>,
    digests: Vec<u64>,
    injected: BinaryHeap<Reverse<Injected<M>>>,
    injected_seq: u64,
    now: Time,
    stepped: bool,
    micro: u32,
    at_instant: u64,
    livelock_bound: u64,
    stats: KernelStats,
    trace: Option<KernelTrace>,
    exec: Option<ParallelExec<M>>,
}

impl<M: Message> Simulator<M> {
    /// Flattens `root` and initialises every model at t = 0.
    pub fn new(root: Coupled<M>, engine: Engine) -> Result<Self, DevsError> {
        Self::from_flat(root.flatten()?, engine, Time::ZERO)
    }

    /// Starts from an already flattened model at time `start`.
    pub fn from_flat(
        mut flat: FlatModel<M>,
        engine: Engine,
        start: Time,
    ) -> Result<Self, DevsError> {
        let n = flat.len();
        let mut schedule = Schedule::new(n);
        let mut tn = Vec::with_capacity(n);
        for (i, m) in flat.models.iter().enumerate() {
            let t = m.next_event_time(start);
            schedule.set(i as u32, t);
            tn.push(t);
        }
        // The parallel engine owns the models and their times from here on, in its pieces.
        let (exec, n) = match engine {
            Engine::Sequential => (None, n),
            Engine::Parallel { threads, threshold } => {
                let models = std::mem::take(&mut flat.models);
                let routing = Routing::of(&flat);
                let tl = vec![start; n];
                let tn = std::mem::take(&mut tn);
                schedule = Schedule::new(0);
                let e = ParallelExec::new(threads, threshold, routing, models, tl, tn);
                (Some(e), 0)
            }
        };
        Ok(Simulator {
            tl: vec![start; n],
            tn,
            schedule,
            bags: (0..n).map(|_| Vec::new()).collect(),
            imminent: Vec::new(),
            again: Vec::new(),
            merge_scratch: Vec::new(),
            receiver_bits: vec![0; 2 * n.div_ceil(64)],
            receivers: Vec::new(),
            work: Vec::new(),
            next_times: Vec::new(),
            outbox: Outbox::default(),
            digests: Vec::new(),
            injected: BinaryHeap::new(),
            injected_seq: 0,
            now: start,
            stepped: false,
            micro: 0,
            at_instant: 0,
            livelock_bound: DEFAULT_LIVELOCK_BOUND,
            stats: KernelStats::default(),
            trace: None,
            exec,
            flat,
        })
    }

    /// A deep copy of the simulator and every model in it, standing at the same instant
    /// with the same pending inputs, schedule, statistics and trace: run forward with the
    /// same further inputs, it makes exactly the steps this one makes. This is how a caller
    /// takes a model set back in time: fork it, run the original, and keep the fork. Fails,
    /// naming the model, if a model cannot fork (see [`Atomic::fork`]). A parallel engine's
    /// fork gets workers of its own.
    pub fn try_fork(&self) -> Result<Self, DevsError> {
        Ok(Simulator {
            flat: self.flat.try_fork()?,
            tl: self.tl.clone(),
            tn: self.tn.clone(),
            schedule: self.schedule.clone(),
            bags: self.bags.clone(),
            imminent: self.imminent.clone(),
            again: self.again.clone(),
            merge_scratch: Vec::new(),
            receiver_bits: self.receiver_bits.clone(),
            receivers: self.receivers.clone(),
            work: self.work.clone(),
            next_times: self.next_times.clone(),
            outbox: Outbox::default(),
            digests: self.digests.clone(),
            injected: self.injected.clone(),
            injected_seq: self.injected_seq,
            now: self.now,
            stepped: self.stepped,
            micro: self.micro,
            at_instant: self.at_instant,
            livelock_bound: self.livelock_bound,
            stats: self.stats,
            trace: self.trace.clone(),
            exec: match &self.exec {
                Some(e) => Some(e.try_fork(&self.flat.names)?),
                None => None,
            },
        })
    }

    /// [`Self::try_fork`] into `dst`, an earlier fork or build of a model set of the same
    /// shape, reusing its buffers: each model that `copy` can write over its counterpart in
    /// place (it returns false where it cannot) is copied so, any other is forked afresh.
    /// `dst` ends exactly as `self.try_fork()` would be, without most of the allocations
    /// (a fork per window is the sector engine's insurance against a failed window).
    pub fn try_fork_into(
        &self,
        dst: &mut Self,
        copy: &mut CopyInPlace<M>,
    ) -> Result<(), DevsError> {
        if self.exec.is_some() || dst.exec.is_some() {
            *dst = self.try_fork()?;
            return Ok(());
        }
        // Destructured, so that a new field cannot be left out (it would keep what the
        // destination held before).
        let Simulator {
            flat,
            tl,
            tn,
            schedule,
            bags,
            imminent,
            again,
            merge_scratch,
            receiver_bits,
            receivers,
            work,
            next_times,
            outbox,
            digests,
            injected,
            injected_seq,
            now,
            stepped,
            micro,
            at_instant,
            livelock_bound,
            stats,
            trace,
            exec: _,
        } = dst;
        self.flat.try_fork_into(flat, copy)?;
        tl.clone_from(&self.tl);
        tn.clone_from(&self.tn);
        schedule.clone_from(&self.schedule);
        bags.clone_from(&self.bags);
        imminent.clone_from(&self.imminent);
        again.clone_from(&self.again);
        merge_scratch.clear();
        receiver_bits.clone_from(&self.receiver_bits);
        receivers.clone_from(&self.receivers);
        work.clone_from(&self.work);
        next_times.clone_from(&self.next_times);
        outbox.drain();
        digests.clone_from(&self.digests);
        injected.clone_from(&self.injected);
        *injected_seq = self.injected_seq;
        *now = self.now;
        *stepped = self.stepped;
        *micro = self.micro;
        *at_instant = self.at_instant;
        *livelock_bound = self.livelock_bound;
        *stats = self.stats;
        trace.clone_from(&self.trace);
        Ok(())
    }

    /// Starts recording the kernel trace (hash only, or records too).
    pub fn enable_trace(&mut self, keep_records: bool) {
        self.trace = Some(if keep_records {
            KernelTrace::keeping_records()
        } else {
            KernelTrace::new()
        });
    }

    pub fn trace(&self) -> Option<&KernelTrace> {
        self.trace.as_ref()
    }

    /// Sets the active-set size from which the parallel engine runs λ phases on its workers,
    /// apart from transition phases (both start at the engine's `threshold`). λ is often far
    /// cheaper than δ, so it may pay for threads only at larger sizes, or never. No effect
    /// on the sequential engine, nor on results.
    pub fn set_parallel_output_threshold(&mut self, threshold: usize) {
        if let Some(exec) = &mut self.exec {
            exec.set_output_threshold(threshold);
        }
    }

    /// Starts (or stops) recording where the CPU time of the parallel engine's phases goes
    /// ([`Self::parallel_profile`]); no effect on the sequential engine, nor on results.
    pub fn profile_parallel(&mut self, on: bool) {
        if let Some(exec) = &mut self.exec {
            exec.set_profiling(on);
        }
    }

    /// The parallel engine's phase profile since [`Self::profile_parallel`] started it.
    pub fn parallel_profile(&self) -> Option<PhaseProfile> {
        self.exec.as_ref().and_then(|e| e.profile())
    }

    /// Bounds the transitions at one instant; beyond it a step fails with `Livelock`.
    pub fn set_livelock_bound(&mut self, bound: u64) {
        self.livelock_bound = bound.max(1);
    }

    pub fn stats(&self) -> &KernelStats {
        &self.stats
    }

    pub fn flat(&self) -> &FlatModel<M> {
        &self.flat
    }

    /// Threads the engine runs on (1 for the sequential engine).
    pub fn threads(&self) -> usize {
        self.exec.as_ref().map_or(1, |e| e.threads())
    }

    /// Time of the last step (the start time before the first).
    pub fn now(&self) -> Time {
        self.now
    }

    /// Time of the next step, `+inf` if nothing will happen.
    pub fn next_time(&self) -> Time {
        let inj = self.injected.peek().map_or(Time::INFINITY, |r| r.0.time);
        if let Some(exec) = &self.exec {
            return exec.next_time(self.now).min(inj);
        }
        let t = self.schedule.min_time().min(inj);
        if self.again.is_empty() {
            t
        } else {
            t.min(self.now)
        }
    }

    /// Atomic model `i`, if it is a `T`.
    pub fn model<T: Any>(&self, i: usize) -> Option<&T> {
        let m: &dyn Atomic<M> = match &self.exec {
            Some(exec) => exec.model(i)?,
            None => self.flat.models.get(i)?.as_ref(),
        };
        m.as_any().downcast_ref()
    }

    /// Atomic model `i`, mutably, if it is a `T`. Changing a model's state from outside
    /// takes effect at its next transition; its scheduled time is not recomputed.
    pub fn model_mut<T: Any>(&mut self, i: usize) -> Option<&mut T> {
        let m: &mut dyn Atomic<M> = match &mut self.exec {
            Some(exec) => exec.model_mut(i)?,
            None => self.flat.models.get_mut(i)?.as_mut(),
        };
        m.as_any_mut().downcast_mut()
    }

    /// Last transition time and next event time of model `i`.
    pub fn model_times(&self, i: usize) -> (Time, Time) {
        match &self.exec {
            Some(exec) => exec.model_times(i),
            None => (self.tl[i], self.tn[i]),
        }
    }

    /// Queues `msg` for root input port `port` at time `t` (not before now).
    pub fn inject(&mut self, t: Time, port: PortId, msg: M) -> Result<(), DevsError> {
        if t < self.now {
            return Err(DevsError::InputInPast {
                time: t,
                now: self.now,
            });
        }
        self.injected_seq += 1;
        self.injected.push(Reverse(Injected {
            time: t,
            seq: self.injected_seq,
            port,
            msg,
        }));
        Ok(())
    }

    /// Runs one step; `Ok(None)` when nothing is scheduled.
    pub fn step(&mut self, obs: &mut dyn Observer<M>) -> Result<Option<Time>, DevsError> {
        let t = self.next_time();
        if t.is_infinite() {
            return Ok(None);
        }
        if self.stepped && t == self.now {
            self.micro += 1;
        } else {
            self.micro = 0;
            self.at_instant = 0;
        }
        self.now = t;
        self.stepped = true;

        if self.exec.is_some() {
            self.step_in_pieces(t, obs)?;
            return Ok(Some(t));
        }
        self.collect_imminent(t);
        self.route(t, obs);
        self.plan_transitions();
        self.run_transitions(t);
        self.commit(t, obs)?;
        Ok(Some(t))
    }

    fn collect_imminent(&mut self, t: Time) {
        self.imminent.clear();
        if self.again.is_empty() {
            while let Some(i) = self.schedule.pop_if_at(t) {
                self.imminent.push(i);
            }
        } else {
            // `again` holds the models due at `now`, which is `t` (nothing is earlier).
            std::mem::swap(&mut self.imminent, &mut self.again);
            if self.schedule.min_time() == t {
                // Not reached through the simulator's own paths (commit sends every model
                // due now to `again`), but merging keeps the order right whatever the heap
                // holds.
                self.merge_scratch.clear();
                while let Some(i) = self.schedule.pop_if_at(t) {
                    self.merge_scratch.push(i);
                }
                let a = std::mem::take(&mut self.imminent);
                let (mut x, mut y) = (0, 0);
                while x < a.len() || y < self.merge_scratch.len() {
                    let take_a = y == self.merge_scratch.len()
                        || (x < a.len() && a[x] < self.merge_scratch[y]);
                    if take_a {
                        self.imminent.push(a[x]);
                        x += 1;
                    } else {
                        self.imminent.push(self.merge_scratch[y]);
                        y += 1;
                    }
                }
                self.again = a;
                self.again.clear();
            }
        }
    }

    /// Routes the root inputs due at `t`, then the outputs of the imminent set in flattened
    /// order, into the receivers' bags. Each λ runs here, into one reused outbox, and is
    /// routed at once: the bags are those of computing every λ first (λ reads only its own
    /// model, routing writes only bags), with one pass over the imminent set.
    fn route(&mut self, t: Time, obs: &mut dyn Observer<M>) {
        self.receivers.clear();
        // Root inputs come first: they are the environment, the first sender.
        while self.injected.peek().is_some_and(|r| r.0.time == t) {
            let Reverse(inj) = self.injected.pop().expect("peeked");
            let dests = &self.flat.root_input_routes[inj.port as usize];
            for d in dests {
                Self::deliver(
                    &mut self.bags,
                    &mut self.receivers,
                    &mut self.stats,
                    *d,
                    inj.msg.clone(),
                );
            }
        }
        let tracing = self.trace.is_some();
        let watch = obs.observes_outputs();
        self.digests.clear();
        for k in 0..self.imminent.len() {
            let i = self.imminent[k];
            let ob = &mut self.outbox;
            self.flat.models[i as usize].output(t, ob);
            if tracing {
                self.digests.push(output_digest(ob.items()));
            }
            self.stats.outputs += ob.len() as u64;
            for (port, msg) in ob.drain() {
                if watch {
                    obs.on_output(t, i, port, &msg);
                }
                let dests = self.flat.dests(i as usize, port);
                let Some((last, rest)) = dests.split_last() else {
                    continue;
                };
                for d in rest {
                    if d.model == Dest::ROOT {
                        if watch {
                            obs.on_root_output(t, d.port, &msg);
                        }
                    } else {
                        Self::deliver(
                            &mut self.bags,
                            &mut self.receivers,
                            &mut self.stats,
                            *d,
                            msg.clone(),
                        );
                    }
                }
                if last.model == Dest::ROOT {
                    if watch {
                        obs.on_root_output(t, last.port, &msg);
                    }
                } else {
                    Self::deliver(
                        &mut self.bags,
                        &mut self.receivers,
                        &mut self.stats,
                        *last,
                        msg,
                    );
                }
            }
        }
    }

    #[inline]
    fn deliver(
        bags: &mut [Vec<(PortId, M)>],
        receivers: &mut Vec<u32>,
        stats: &mut KernelStats,
        d: Dest,
        msg: M,
    ) {
        let bag = &mut bags[d.model as usize];
        if bag.is_empty() {
            receivers.push(d.model);
        }
        bag.push((d.port, msg));
        stats.delivered += 1;
    }

    /// The active set in flattened order, each with the transition PDEVS prescribes: δint
    /// for an imminent model without input, δext for a receiver that is not imminent, δconf
    /// for both. A dense set (at least one active model per 256) goes through two bitmaps,
    /// receivers and imminent, read out in one pass over n / 32 words: that costs a few
    /// instructions per model instead of a comparison sort of the receivers and a merge;
    /// DEVStone's steps are of that kind.
    fn plan_transitions(&mut self) {
        self.work.clear();
        let (r, m) = (self.receivers.len(), self.imminent.len());
        let n = self.flat.len();
        if r + m >= 64 && (r + m) * 256 >= n {
            let words = n.div_ceil(64);
            let (rec_bits, imm_bits) = self.receiver_bits.split_at_mut(words);
            for &i in &self.receivers {
                rec_bits[i as usize / 64] |= 1 << (i % 64);
            }
            for &i in &self.imminent {
                imm_bits[i as usize / 64] |= 1 << (i % 64);
            }
            for (w, (rw, iw)) in rec_bits.iter_mut().zip(imm_bits.iter_mut()).enumerate() {
                let (rx, ix) = (std::mem::take(rw), std::mem::take(iw));
                let mut x = rx | ix;
                while x != 0 {
                    let b = x.trailing_zeros();
                    // 0 imminent only, 1 receiver only, 2 both.
                    let kind = KINDS[(((rx >> b) & 1) + ((rx & ix) >> b & 1)) as usize];
                    self.work.push((w as u32 * 64 + b, kind));
                    x &= x - 1;
                }
            }
            return;
        }
        self.receivers.sort_unstable();
        let (imm, rec) = (&self.imminent, &self.receivers);
        let (mut a, mut b) = (0, 0);
        while a < imm.len() || b < rec.len() {
            let next_imm = imm.get(a).copied().unwrap_or(u32::MAX);
            let next_rec = rec.get(b).copied().unwrap_or(u32::MAX);
            if next_imm < next_rec {
                self.work.push((next_imm, TransitionKind::Internal));
                a += 1;
            } else if next_rec < next_imm {
                self.work.push((next_rec, TransitionKind::External));
                b += 1;
            } else {
                self.work.push((next_imm, TransitionKind::Confluent));
                a += 1;
                b += 1;
            }
        }
    }

    fn run_transitions(&mut self, t: Time) {
        self.next_times.clear();
        self.next_times.resize(self.work.len(), Time::INFINITY);
        for (k, &(i, kind)) in self.work.iter().enumerate() {
            let i = i as usize;
            self.next_times[k] = transition(
                self.flat.models[i].as_mut(),
                kind,
                t,
                self.tl[i],
                &self.bags[i],
            );
        }
    }

    fn commit(&mut self, t: Time, obs: &mut dyn Observer<M>) -> Result<(), DevsError> {
        let watch = obs.observes_transitions();
        let mut d = 0;
        for (k, &(i, kind)) in self.work.iter().enumerate() {
            let iu = i as usize;
            // A next event before now (only a faulty `next_event_time` override can give one)
            // is taken as now: time never runs backwards, and `again` holds every model due
            // at the earliest instant.
            let tn = self.next_times[k].max(t);
            self.tl[iu] = t;
            self.tn[iu] = tn;
            if tn == t {
                // A receiver may still sit in the heap at a later time: take it out.
                self.schedule.set(i, Time::INFINITY);
                self.again.push(i);
            } else {
                self.schedule.set(i, tn);
            }
            self.bags[iu].clear();
            match kind {
                TransitionKind::Internal => self.stats.internal += 1,
                TransitionKind::External => self.stats.external += 1,
                TransitionKind::Confluent => self.stats.confluent += 1,
            }
            if let Some(tr) = &mut self.trace {
                let output_digest = if kind == TransitionKind::External {
                    0
                } else {
                    d += 1;
                    self.digests[d - 1]
                };
                tr.record(KernelRecord {
                    time: t,
                    micro_step: self.micro,
                    model: i,
                    kind,
                    output_digest,
                });
            }
            if watch {
                obs.on_transition(t, i, kind);
            }
        }
        let names = self.work.iter().map(|&(i, _)| self.flat.name(i as usize));
        Self::count_instant(
            &mut self.stats,
            &mut self.at_instant,
            self.livelock_bound,
            t,
            self.work.len(),
            names,
        )
    }

    /// Counts a step of `committed` transitions at instant `t` and fails with `Livelock`,
    /// naming the first ten of `models` (this step's, in order), if the instant is over
    /// its bound.
    fn count_instant<'a>(
        stats: &mut KernelStats,
        at_instant: &mut u64,
        bound: u64,
        t: Time,
        committed: usize,
        models: impl Iterator<Item = &'a str>,
    ) -> Result<(), DevsError> {
        stats.steps += 1;
        *at_instant += committed as u64;
        stats.max_transitions_at_one_instant =
            stats.max_transitions_at_one_instant.max(*at_instant);
        if *at_instant <= bound {
            return Ok(());
        }
        let mut names: Vec<String> = models.take(10).map(str::to_owned).collect();
        if committed > 10 {
            names.push(format!("and {} more", committed - 10));
        }
        Err(DevsError::Livelock {
            time: t,
            transitions: *at_instant,
            models: names,
            cause: None,
        })
    }

    /// One step on the parallel engine's pieces (see [`super::parallel`]): the pieces route
    /// and commit; the simulator posts the root inputs, calls the observer and folds the
    /// trace in flattened order, and counts.
    fn step_in_pieces(&mut self, t: Time, obs: &mut dyn Observer<M>) -> Result<(), DevsError> {
        let Simulator {
            exec,
            flat,
            trace,
            stats,
            injected,
            micro,
            at_instant,
            livelock_bound,
            ..
        } = self;
        let exec = exec.as_mut().expect("a parallel engine");
        let watch = obs.observes_outputs();
        let info = StepInfo {
            t,
            tracing: trace.is_some(),
            watch,
        };
        if exec.output_phase(info) {
            stats.parallel_phases += 1;
        }
        if watch {
            for piece in exec.pieces() {
                for (i, port, msg) in &piece.log {
                    obs.on_output(t, *i, *port, msg);
                    for d in flat.dests(*i as usize, *port) {
                        if d.model == Dest::ROOT {
                            obs.on_root_output(t, d.port, msg);
                        }
                    }
                }
            }
        }
        // Root inputs come first in every bag: they are the environment, the first sender.
        let mut inputs = 0;
        while injected.peek().is_some_and(|r| r.0.time == t) {
            let Reverse(inj) = injected.pop().expect("peeked");
            for d in &flat.root_input_routes[inj.port as usize] {
                exec.post_root_input(*d, inj.msg.clone());
                inputs += 1;
            }
        }
        if exec.transition_phase(t, inputs) {
            stats.parallel_phases += 1;
        }
        let watch = obs.observes_transitions();
        let mut committed = 0;
        for piece in exec.pieces() {
            stats.outputs += piece.outputs;
            stats.delivered += piece.delivered;
            stats.internal += piece.kinds[TransitionKind::Internal as usize];
            stats.external += piece.kinds[TransitionKind::External as usize];
            stats.confluent += piece.kinds[TransitionKind::Confluent as usize];
            committed += piece.work.len();
            if trace.is_none() && !watch {
                continue;
            }
            let mut d = 0;
            for &(i, kind) in &piece.work {
                if let Some(tr) = trace.as_mut() {
                    let output_digest = if kind == TransitionKind::External {
                        0
                    } else {
                        d += 1;
                        piece.digests[d - 1]
                    };
                    tr.record(KernelRecord {
                        time: t,
                        micro_step: *micro,
                        model: i,
                        kind,
                        output_digest,
                    });
                }
                if watch {
                    obs.on_transition(t, i, kind);
                }
            }
        }
        let names = exec
            .pieces()
            .iter()
            .flat_map(|p| p.work.iter())
            .map(|&(i, _)| flat.name(i as usize));
        Self::count_instant(stats, at_instant, *livelock_bound, t, committed, names)
    }

    /// Runs every step with time `<= until`.
    pub fn run_until(&mut self, until: Time, obs: &mut dyn Observer<M>) -> Result<(), DevsError> {
        while self.next_time() <= until {
            self.step(obs)?;
        }
        Ok(())
    }

    /// Runs whole steps until at least `n` more transitions have been committed, or until
    /// nothing is scheduled.
    pub fn run_events(&mut self, n: u64, obs: &mut dyn Observer<M>) -> Result<(), DevsError> {
        let target = self.stats.transitions().saturating_add(n);
        while self.stats.transitions() < target {
            if self.step(obs)?.is_none() {
                break;
            }
        }
        Ok(())
    }

    /// Runs until nothing is scheduled.
    pub fn run(&mut self, obs: &mut dyn Observer<M>) -> Result<(), DevsError> {
        while self.step(obs)?.is_some() {}
        Ok(())
    }
}
