//! The simultaneous-event parallel engine: every phase of a step, λ and routing, delivery,
//! transitions and commit, on the persistent workers of a `devs_sync::Pool`.
//!
//! The models are cut into [`Piece`]s, one per thread, each a stretch of flattened indices
//! that owns its models, bags, times and schedule from step to step. A step is two runs of
//! the pool: in the first each piece takes its imminent models, calls λ on them and routes
//! the outputs into the [`Mail`] grid, slot (sender piece, receiver piece); in the second
//! each piece drains its column in sender order, plans its active set, runs the transitions
//! and commits their times. Nothing per model or per message is left to the calling thread:
//! it only swaps the pieces into the job and back (O(1) each), adds up counters, and, when
//! asked for, folds the kernel trace and calls the observer in piece order, which is
//! flattened order. Each piece reads and writes only its own models, bags and mail, so the
//! results do not depend on which thread ran which piece, and the trace is the sequential
//! simulator's (`tests/parallel_kernel.rs`, `tests/devstone.rs`, `tests/celldevs.rs` check
//! it at 1, 2, 3, 4 and 8 threads).
//!
//! Models are `Box<dyn Atomic<M>>`, which are `Send` but not `Sync`, so each piece is moved
//! whole into its part's slot of the job for a run of the pool and moved back after: a
//! piece is a few vectors, so that moves no model and no heap memory, and it is all safe
//! code. Between steps the pieces sit in the engine, where the simulator reads models and
//! times by reference.
//!
//! # When it pays
//!
//! A phase below its threshold runs inline: the calling thread runs every piece's share
//! itself, in piece order (the same code, so the same results). [`threshold_for_work`]
//! turns the cost of a model's transition into a threshold, from a fit on the reference
//! machine (2 KVM cores, Intel Xeon, 4 MiB L2 each).
//!
//! # Where the pieces are cut
//!
//! The cuts start even and, after each transition phase long enough to time (over
//! `LEARN_NS` in all: heavy items, such as the blocks of a cell space), move halfway to
//! where the parts' measured times say the cost splits evenly ([`rebalance`]). Once phases
//! are that long, the parts read their threads' CPU clocks, so that a part another program
//! preempted does not look slow (on a shared machine wall times mislead). After each such
//! phase if that is cheap beside the phase, else after 1, 2, 4, ... 64 of them, if a cut
//! has moved by more than 1/256 of the models, the pieces are cut again there (the models gathered and split anew, their schedules rebuilt). Which
//! thread runs a model never enters the results. A piece is a stretch of indices, so a
//! step whose active models all sit in one stretch (DEVStone HO's levels, one at a time)
//! runs on one thread.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

use devs_sync::{Job, Mail, Pool};
use parking_lot::Mutex;

use super::coupled::Dest;
use super::error::DevsError;
use super::model::Atomic;
use super::piece::{join_pieces, piece_of, split_into_pieces, Piece, Routed, Routing, StepInfo};
use super::simulator::Message;
use super::time::Time;
use super::trace::TraceDigest;

/// Fixed cost of one parallel phase with hot workers (ns): the generation bump, the
/// worker's pick-up, the final wait. Fitted on the reference machine.
pub const PHASE_OVERHEAD_NS: f64 = 2000.0;
/// Net cost per item of a parallel step (ns): staging and draining its messages through
/// the mail grid, and the cross-core cache traffic of messages between pieces. By
/// instruction counts the pieces do about 100 instructions per transition more than the
/// sequential simulator (DEVStone HI 100 x 100 on two threads with threshold 1: 227 M
/// against 176 M for 0.5 M transitions, `valgrind --tool=callgrind --separate-threads=yes
/// tps-devs devstone --model HI --width 100 --depth 100 --engine parallel --threads 2
/// --threshold 1 --no-trace`), about 30 ns on the reference machine.
pub const ITEM_OVERHEAD_NS: f64 = 30.0;

/// The active-set size from which a transition phase runs faster on two threads than
/// inline, for models whose transition takes `work_ns` nanoseconds beyond a bare call;
/// `usize::MAX` (never) if it never does.
///
/// A phase of n items gains `n (work_ns / 2 - ITEM_OVERHEAD_NS) - PHASE_OVERHEAD_NS` on two
/// threads, so the crossover is `n* = PHASE_OVERHEAD_NS / (work_ns / 2 - ITEM_OVERHEAD_NS)`,
/// and there is none for transitions of 60 ns or less.
pub fn threshold_for_work(work_ns: f64) -> usize {
    let gain = work_ns.max(0.0) / 2.0 - ITEM_OVERHEAD_NS;
    if gain <= 0.0 {
        return usize::MAX;
    }
    ((PHASE_OVERHEAD_NS / gain).ceil() as usize).max(2)
}

/// Which phase a run of the pool does.
#[derive(Debug, Clone, Copy)]
enum Phase {
    Outputs(StepInfo),
    Transitions(Time),
}

/// The pool's job: part p runs piece p, moved into `chunks[p]` for the run.
struct Work<M> {
    chunks: Vec<Mutex<Piece<M>>>,
    mail: Arc<Mail<Routed<M>>>,
    routing: Arc<Routing>,
    phase: Mutex<Phase>,
    /// Nanoseconds each part spent on its piece in the last run (the pool's join orders
    /// these relaxed stores before the caller's loads).
    elapsed: Vec<AtomicU64>,
    /// Each part's CPU time on its piece in the last run (ns), when `cpu_clock` is on.
    cpu: Vec<AtomicU64>,
    /// Read the parts' CPU clocks (a system call each): when profiling, and in phases
    /// long enough to learn the cuts from.
    cpu_clock: AtomicBool,
}

impl<M: TraceDigest + Clone + Send + 'static> Job for Work<M> {
    fn run(&self, part: usize, _parts: usize) {
        let profiling = self.cpu_clock.load(Ordering::Relaxed);
        let cpu = if profiling { thread_cpu_ns() } else { 0 };
        let start = Instant::now();
        let phase = *self.phase.lock();
        let mut piece = self.chunks[part].lock();
        run_phase(&mut piece, phase, &self.routing, &self.mail, part);
        drop(piece);
        let ns = start.elapsed().as_nanos().min(u64::MAX as u128) as u64;
        self.elapsed[part].store(ns, Ordering::Relaxed);
        if profiling {
            self.cpu[part].store(thread_cpu_ns().saturating_sub(cpu), Ordering::Relaxed);
        }
    }
}

fn run_phase<M: TraceDigest + Clone + Send + 'static>(
    piece: &mut Piece<M>,
    phase: Phase,
    routing: &Routing,
    mail: &Mail<Routed<M>>,
    me: usize,
) {
    match phase {
        Phase::Outputs(s) => piece.output_phase(&s, routing, mail, me),
        Phase::Transitions(t) => piece.transition_phase(t, mail, me),
    }
}

/// CPU time of the calling thread (ns), 0 where the platform does not give it.
pub fn thread_cpu_ns() -> u64 {
    #[cfg(unix)]
    {
        use nix::time::{clock_gettime, ClockId};
        clock_gettime(ClockId::CLOCK_THREAD_CPUTIME_ID).map_or(0, |t| {
            (t.tv_sec() as u64)
                .saturating_mul(1_000_000_000)
                .saturating_add(t.tv_nsec() as u64)
        })
    }
    #[cfg(not(unix))]
    {
        0
    }
}

/// Where the CPU time of the phases that ran on the workers went (see
/// [`crate::devs::Simulator::profile_parallel`]). CPU time, unlike wall time, does not
/// grow when other programs take the cores, so on a shared machine it still says what a
/// run would take with the cores to itself.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PhaseProfile {
    /// Phases that ran on the workers.
    pub phases: u64,
    /// CPU time of all parts on their pieces (ns).
    pub parts_ns: u64,
    /// Sum over phases of the longest part's CPU time (ns): the phases' share of the
    /// critical path.
    pub critical_ns: u64,
    /// CPU time of the calling thread inside those phases (ns): its own part, and waiting
    /// for the others.
    pub caller_ns: u64,
    /// Times the pieces were cut again where the learned cuts fell.
    pub recuts: u64,
}

/// What cutting the pieces again costs per model (ns, an estimate: moving its box and
/// times, and its schedule entry rebuilt).
const RECUT_NS_PER_MODEL: u64 = 100;

/// A transition phase whose parts took this long in all (ns) is long enough for its
/// per-part times to say where the cost lies, against timer and scheduling noise.
const LEARN_NS: u64 = 100_000;

fn even_cuts(parts: usize) -> Vec<f64> {
    (0..=parts).map(|p| p as f64 / parts as f64).collect()
}

fn bounds_of(cuts: &[f64], models: usize) -> Vec<u32> {
    let mut b: Vec<u32> = cuts
        .iter()
        .map(|&c| ((models as f64 * c).round() as usize).min(models) as u32)
        .collect();
    b[0] = 0;
    *b.last_mut().expect("at least one part") = models as u32;
    for p in 1..b.len() {
        b[p] = b[p].max(b[p - 1]);
    }
    b
}

/// Moves the cuts (fractions of the model index range, `cuts[0] = 0`, `cuts[parts] = 1`)
/// halfway towards where a phase whose parts took `times` would have balanced, taking each
/// part's cost as spread evenly over its index range: the cumulative cost is then piecewise
/// linear in the index, and the new cut p is where it reaches p / parts of the total.
fn rebalance(cuts: &mut [f64], times: &[u64]) {
    let parts = times.len();
    let total: f64 = times.iter().map(|&t| t as f64).sum();
    if total <= 0.0 {
        return;
    }
    let mut target = Vec::with_capacity(parts + 1);
    target.push(0.0);
    for p in 1..parts {
        let want = total * p as f64 / parts as f64;
        // The part q whose range holds the cost `want`, and how far into it.
        let mut acc = 0.0;
        let mut cut = 1.0;
        for (q, &t) in times.iter().enumerate() {
            let t = t as f64;
            if acc + t >= want {
                let frac = if t > 0.0 { (want - acc) / t } else { 0.0 };
                cut = cuts[q] + frac * (cuts[q + 1] - cuts[q]);
                break;
            }
            acc += t;
        }
        target.push(cut);
    }
    target.push(1.0);
    for p in 1..parts {
        cuts[p] += 0.5 * (target[p] - cuts[p]);
    }
    // Keep them ordered and every part a sliver at least.
    for p in 1..parts {
        cuts[p] = cuts[p].clamp(cuts[p - 1] + 1e-3, 1.0 - 1e-3 * (parts - p) as f64);
    }
}

/// The simultaneous-event engine: the pieces, their pool, and when to use it.
pub struct ParallelExec<M: Message> {
    threads: usize,
    threshold: usize,
    /// The threshold of λ phases, which are often far cheaper than transitions.
    output_threshold: usize,
    /// `None` for one thread: everything then runs inline.
    pool: Option<Pool<Work<M>>>,
    pieces: Vec<Piece<M>>,
    mail: Arc<Mail<Routed<M>>>,
    routing: Arc<Routing>,
    /// `bounds[p]..bounds[p + 1]` are piece p's models.
    bounds: Vec<u32>,
    /// Where the model index range is cut between pieces, learned from the parts' times in
    /// long transition phases ([`rebalance`]).
    cuts: Vec<f64>,
    /// Imminent models of the last step: the λ phase's size is known only once it ran.
    last_imminent: usize,
    /// Cut the pieces again before the next step.
    learned: bool,
    /// Learned phases since the last cut, and how many to wait for before the next.
    learned_phases: u64,
    recut_gap: u64,
    /// The last transition phase on the workers was long enough to learn the cuts from:
    /// the next one reads the parts' CPU clocks, which, unlike wall time, a part that
    /// another program preempted does not inflate.
    long_phases: bool,
    profile: Option<PhaseProfile>,
}

impl<M: Message> ParallelExec<M> {
    /// The threshold for models of unknown cost: above the crossover [`threshold_for_work`]
    /// gives for transitions of about 100 ns (100), for a margin. Heavier models gain
    /// from smaller sizes on; models whose transitions take 60 ns or less never gain and
    /// should use the sequential engine, or a threshold from [`threshold_for_work`].
    pub const DEFAULT_THRESHOLD: usize = 256;

    /// An engine on `threads` threads (the caller plus `threads - 1` workers, started now)
    /// that uses them for phases of at least `threshold` items, over `models` with their
    /// last and next event times.
    pub(crate) fn new(
        threads: usize,
        threshold: usize,
        routing: Routing,
        models: Vec<Box<dyn Atomic<M>>>,
        tl: Vec<Time>,
        tn: Vec<Time>,
    ) -> Self {
        let threads = threads.max(1);
        let cuts = even_cuts(threads);
        let bounds = bounds_of(&cuts, models.len());
        let pieces = split_into_pieces(&bounds, models, tl, tn, &[]);
        Self::assemble(
            threads,
            threshold,
            threshold,
            Arc::new(routing),
            pieces,
            bounds,
            cuts,
        )
    }

    fn assemble(
        threads: usize,
        threshold: usize,
        output_threshold: usize,
        routing: Arc<Routing>,
        pieces: Vec<Piece<M>>,
        bounds: Vec<u32>,
        cuts: Vec<f64>,
    ) -> Self {
        // Rows: one per piece, and the root inputs' row last.
        let mail = Arc::new(Mail::new(threads + 1, threads));
        let pool = (threads > 1).then(|| {
            Pool::new(
                threads,
                Arc::new(Work {
                    chunks: (0..threads).map(|_| Mutex::new(Piece::empty())).collect(),
                    mail: Arc::clone(&mail),
                    routing: Arc::clone(&routing),
                    phase: Mutex::new(Phase::Transitions(Time::ZERO)),
                    elapsed: (0..threads).map(|_| AtomicU64::new(0)).collect(),
                    cpu: (0..threads).map(|_| AtomicU64::new(0)).collect(),
                    cpu_clock: AtomicBool::new(false),
                }),
            )
        });
        ParallelExec {
            threads,
            threshold,
            output_threshold,
            pool,
            pieces,
            mail,
            routing,
            bounds,
            cuts,
            last_imminent: 0,
            learned: false,
            learned_phases: 0,
            recut_gap: 1,
            long_phases: false,
            profile: None,
        }
    }

    /// A deep copy with workers of its own (see [`crate::devs::Simulator::try_fork`]).
    pub(crate) fn try_fork(&self, names: &[String]) -> Result<Self, DevsError> {
        let pieces = self
            .pieces
            .iter()
            .map(|p| p.try_fork(names))
            .collect::<Result<Vec<_>, _>>()?;
        let mut e = Self::assemble(
            self.threads,
            self.threshold,
            self.output_threshold,
            Arc::clone(&self.routing),
            pieces,
            self.bounds.clone(),
            self.cuts.clone(),
        );
        e.last_imminent = self.last_imminent;
        Ok(e)
    }

    pub fn threads(&self) -> usize {
        self.threads
    }

    pub fn threshold(&self) -> usize {
        self.threshold
    }

    pub fn output_threshold(&self) -> usize {
        self.output_threshold
    }

    /// Sets the threshold of λ phases alone (`new` sets both to the same value).
    pub fn set_output_threshold(&mut self, threshold: usize) {
        self.output_threshold = threshold;
    }

    /// Starts (or stops) profiling the phases that run on the workers.
    pub(crate) fn set_profiling(&mut self, on: bool) {
        self.profile = on.then(PhaseProfile::default);
    }

    pub(crate) fn profile(&self) -> Option<PhaseProfile> {
        self.profile
    }

    /// The pieces, in flattened order, as the last phase left them.
    pub(crate) fn pieces(&self) -> &[Piece<M>] {
        &self.pieces
    }

    fn piece(&self, i: usize) -> Option<(&Piece<M>, usize)> {
        if i >= *self.bounds.last()? as usize {
            return None;
        }
        let p = &self.pieces[piece_of(&self.bounds, i as u32)];
        Some((p, i - p.lo as usize))
    }

    pub(crate) fn model(&self, i: usize) -> Option<&dyn Atomic<M>> {
        self.piece(i).map(|(p, l)| p.models[l].as_ref())
    }

    pub(crate) fn model_mut(&mut self, i: usize) -> Option<&mut dyn Atomic<M>> {
        if i >= *self.bounds.last()? as usize {
            return None;
        }
        let p = &mut self.pieces[piece_of(&self.bounds, i as u32)];
        let l = i - p.lo as usize;
        Some(p.models[l].as_mut())
    }

    /// Last transition time and next event time of model `i`.
    pub(crate) fn model_times(&self, i: usize) -> (Time, Time) {
        let (p, l) = self.piece(i).expect("a model index in range");
        (p.tl[l], p.tn[l])
    }

    /// The earliest next event of any piece (`now` if one is due at the instant just
    /// committed).
    pub(crate) fn next_time(&self, now: Time) -> Time {
        self.pieces
            .iter()
            .map(|p| p.next_time(now))
            .min()
            .unwrap_or(Time::INFINITY)
    }

    /// Runs `phase` on every piece: on the pool if `parallel`, else inline in piece order.
    /// Returns the parts' times if it ran on the pool: CPU times where they were read,
    /// else wall times.
    fn run(&mut self, phase: Phase, parallel: bool) -> Option<Vec<u64>> {
        let pool = match &mut self.pool {
            Some(pool) if parallel => pool,
            _ => {
                for (me, piece) in self.pieces.iter_mut().enumerate() {
                    run_phase(piece, phase, &self.routing, &self.mail, me);
                }
                return None;
            }
        };
        let job = pool.job();
        *job.phase.lock() = phase;
        let cpu_clock =
            self.profile.is_some() || (self.long_phases && matches!(phase, Phase::Transitions(_)));
        job.cpu_clock.store(cpu_clock, Ordering::Relaxed);
        for (slot, piece) in job.chunks.iter().zip(&mut self.pieces) {
            std::mem::swap(&mut *slot.lock(), piece);
        }
        let caller = if self.profile.is_some() {
            thread_cpu_ns()
        } else {
            0
        };
        pool.run();
        let job = pool.job();
        for (slot, piece) in job.chunks.iter().zip(&mut self.pieces) {
            std::mem::swap(&mut *slot.lock(), piece);
        }
        if let Some(p) = &mut self.profile {
            let cpu = job.cpu.iter().map(|c| c.load(Ordering::Relaxed));
            p.phases += 1;
            p.caller_ns += thread_cpu_ns().saturating_sub(caller);
            p.parts_ns += cpu.clone().sum::<u64>();
            p.critical_ns += cpu.max().unwrap_or(0);
        }
        let times = if cpu_clock && thread_cpu_ns() > 0 {
            &job.cpu
        } else {
            &job.elapsed
        };
        if matches!(phase, Phase::Transitions(_)) {
            let wall: u64 = job.elapsed.iter().map(|e| e.load(Ordering::Relaxed)).sum();
            self.long_phases = wall >= LEARN_NS;
        }
        Some(times.iter().map(|e| e.load(Ordering::Relaxed)).collect())
    }

    /// Phase one of a step: λ and routing in every piece. True if it ran on the workers.
    pub(crate) fn output_phase(&mut self, s: StepInfo) -> bool {
        if std::mem::take(&mut self.learned) {
            self.recut();
        }
        // The imminent set is known only once the pieces have taken it from their
        // schedules: the models due again now if there are any, else the last step's size.
        let due: usize = self.pieces.iter().map(|p| p.again().count()).sum();
        let estimate = if due > 0 { due } else { self.last_imminent };
        let parallel = self.pool.is_some() && estimate > 0 && estimate >= self.output_threshold;
        let ran = self.run(Phase::Outputs(s), parallel).is_some();
        self.last_imminent = self.pieces.iter().map(|p| p.imminent_len()).sum();
        ran
    }

    /// Posts a root input for its receiver, ahead of every piece's outputs.
    pub(crate) fn post_root_input(&self, d: Dest, msg: M) {
        let to = piece_of(&self.bounds, d.model);
        self.mail.push(self.threads, to, (d.model, d.port, msg));
    }

    /// Phase two of a step: delivery, transitions and commit in every piece; `inputs` root
    /// inputs were posted. True if it ran on the workers.
    pub(crate) fn transition_phase(&mut self, t: Time, inputs: usize) -> bool {
        let active: u64 = self
            .pieces
            .iter()
            .map(|p| p.routed + p.imminent_len() as u64)
            .sum::<u64>()
            + inputs as u64;
        let parallel = self.pool.is_some() && active > 0 && active >= self.threshold as u64;
        let Some(times) = self.run(Phase::Transitions(t), parallel) else {
            return false;
        };
        let spent: u64 = times.iter().sum();
        if spent >= LEARN_NS {
            rebalance(&mut self.cuts, &times);
            // The pieces are cut again before the next step (once the simulator has read
            // this step's work lists and counters out of them). Where a cut costs little
            // beside a phase (a cell space's blocks), after every learned phase, so that
            // the cuts follow a load that shifts (an action potential disperses the
            // clusters); else after 1, 2, 4, ... 64 learned phases, seldom where the
            // active models move from stretch to stretch (as in DEVStone HO), so that
            // cutting cannot cost more than it saves.
            let models = *self.bounds.last().expect("at least one piece") as u64;
            let cheap = spent >= 16 * RECUT_NS_PER_MODEL * models;
            self.learned_phases += 1;
            if cheap || self.learned_phases >= self.recut_gap {
                self.learned_phases = 0;
                self.recut_gap = (2 * self.recut_gap).min(64);
                self.learned = true;
            }
        }
        true
    }

    /// Cuts the pieces again where the learned cuts now fall, if a cut moved by more than
    /// 1/256 of the models.
    fn recut(&mut self) {
        let n = *self.bounds.last().expect("at least one piece") as usize;
        let bounds = bounds_of(&self.cuts, n);
        let moved = bounds
            .iter()
            .zip(&self.bounds)
            .map(|(&a, &b)| a.abs_diff(b) as usize)
            .max()
            .unwrap_or(0);
        if moved == 0 || moved * 256 < n {
            return;
        }
        let pieces = std::mem::take(&mut self.pieces);
        let (models, tl, tn, again) = join_pieces(pieces);
        self.pieces = split_into_pieces(&bounds, models, tl, tn, &again);
        self.bounds = bounds;
        if let Some(p) = &mut self.profile {
            p.recuts += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rebalancing_moves_the_cuts_to_where_the_cost_splits_evenly() {
        // Two parts cut at 0.5; part 0 took 3 times as long as part 1: with its cost spread
        // evenly, the balanced cut is at 2/3 of part 0's range (cost 0.75 of 0.75 + 0.25 =
        // half), 1/3, and the cuts move halfway there.
        let mut cuts = vec![0.0, 0.5, 1.0];
        rebalance(&mut cuts, &[300, 100]);
        assert!(
            (cuts[1] - (0.5 + 0.5 * (1.0 / 3.0 - 0.5))).abs() < 1e-12,
            "{cuts:?}"
        );
        // Repeated on a fixed cost density (0.75 per unit left of 0.5, 0.25 right), the
        // cuts converge to where the cumulative cost is half the total: x = 1/3.
        let cost = |a: f64, b: f64| {
            let left = (b.min(0.5) - a.min(0.5)).max(0.0) * 1.5;
            let right = (b.max(0.5) - a.max(0.5)).max(0.0) * 0.5;
            ((left + right) * 1e6) as u64
        };
        for _ in 0..60 {
            let t = [cost(0.0, cuts[1]), cost(cuts[1], 1.0)];
            rebalance(&mut cuts, &t);
        }
        assert!((cuts[1] - 1.0 / 3.0).abs() < 1e-3, "{cuts:?}");
        // Three parts stay ordered.
        let mut c3 = even_cuts(3);
        rebalance(&mut c3, &[10, 0, 1000]);
        assert!(c3.windows(2).all(|w| w[0] < w[1]), "{c3:?}");
    }

    #[test]
    fn threshold_falls_with_work_and_is_never_for_cheap_models() {
        assert_eq!(threshold_for_work(0.0), usize::MAX);
        assert_eq!(threshold_for_work(2.0 * ITEM_OVERHEAD_NS), usize::MAX);
        let (a, b, c) = (
            threshold_for_work(100.0),
            threshold_for_work(1000.0),
            threshold_for_work(1e6),
        );
        assert!(a > b && b > c && c == 2, "{a} {b} {c}");
        // 100 ns: 2000 / (50 - 30) = 100.
        assert_eq!(a, 100);
    }
}
