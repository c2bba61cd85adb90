//! The simultaneous-event parallel engine: λ of the imminent models of one step, and the
//! transitions of its active set, on the persistent workers of a `devs_sync::Pool`.
//!
//! The simulator routes and commits sequentially, in flattened order; only the model calls
//! run on workers. Each call reads and writes only its own model, bag and outbox, so the
//! results do not depend on which thread ran which call, and the trace is the sequential one.
//!
//! Models are `Box<dyn Atomic<M>>`, which are `Send` but not `Sync`, so they cannot be shared
//! with the workers by reference. Instead each phase *moves* the boxes (two words each, a
//! zero-sized stand-in left behind), bags and outboxes of its work items into per-thread
//! chunks behind a mutex in the pool's job, runs, and moves them back. Moving a `Box` or a
//! `Vec` moves no heap memory and the chunk vectors keep their capacity, so a warmed-up phase
//! allocates nothing, and it is all safe code. The calling thread runs part 0 of every
//! phase in place, on the simulator's own tables lent whole to the job (swapping a `Vec` is
//! O(1)), so only the other parts' items are moved one by one.
//!
//! # When it pays (reference machine: 2 KVM cores, Intel Xeon, 4 MiB L2 each)
//!
//! Speed-up of two threads over inline, per step of n periodic models each doing `w`
//! busy-work iterations (1.15 ns each) per transition, λ inline, best of 5 with the other
//! jobs of the machine idle (`DEVSTONE_CROSSOVER=1 cargo bench --bench devstone` measures
//! a subset; a rerun after the caller bias below agreed within about ±0.15):
//!
//! | w \\ n |   16 |   64 |  256 | 1024 | 4096 |
//! |-------:|-----:|-----:|-----:|-----:|-----:|
//! |      0 | 0.28 | 0.44 | 0.64 | 0.66 | 0.78 |
//! |     50 | 0.54 | 0.64 | 0.88 | 0.86 | 1.02 |
//! |    100 | 0.72 | 0.91 | 1.03 | 1.02 | 1.15 |
//! |    200 | 1.02 | 1.07 | 1.34 | 1.29 | 1.34 |
//! |   1000 | 1.62 | 1.69 | 1.77 | 1.71 | 1.79 |
//!
//! A fit gives a fixed cost of about 1.5 to 2 µs per phase and a net 30 ns per item (the
//! move, and the cache lines of model and bag crossing cores, less the half call saved), so
//! a model must spend more than about 60 ns per transition before threads can pay at all:
//! the simulator's routing and commit stay sequential, and for a model that does nothing
//! they are most of a step. [`threshold_for_work`] turns that into a threshold.
//!
//! # Where the threads' shares are cut
//!
//! Items go to threads by model index ([`split`]): part p takes the models in one stretch of
//! the index range, so a model stays on one core from phase to phase. The cuts start where
//! the calling thread, which works in place, takes `CALLER_BIAS` more than a worker; after
//! each transition phase long enough to time (over `LEARN_NS` in all: heavy items, such as
//! the blocks of a cell space) they move halfway to where the parts' measured times say the
//! cost splits evenly ([`rebalance`]). Which thread runs a model never enters the results.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

use devs_sync::{Job, Pool};
use parking_lot::Mutex;

use super::model::{transition, Atomic, Bag, Outbox, PortId, TransitionKind};
use super::time::Time;

/// Fixed cost of one parallel transition phase with hot workers (ns): the generation bump,
/// the worker's pick-up, the final wait. Fitted on the reference machine (see module docs).
pub const PHASE_OVERHEAD_NS: f64 = 2000.0;
/// Net cost per item of a parallel phase (ns): moving the item to a worker's chunk and back
/// and the cross-core cache traffic of its model and bag, less the half of the bare call
/// the calling thread no longer makes. Fitted on the reference machine (see module docs).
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

/// Stand-in left in the model table while a model is on a worker. Zero-sized, so boxing it
/// allocates nothing; it never runs, because the simulator only touches work items' models
/// through the engine, which puts them back before returning.
struct Vacant;

impl<M> Atomic<M> for Vacant {
    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }
    fn output(&self, _t: Time, _out: &mut Outbox<M>) {}
    fn internal(&mut self, _t: Time) {}
    fn external(&mut self, _t: Time, _elapsed: f64, _bag: &Bag<M>) {}
}

/// One λ call: the model and the outbox it writes.
struct OutputItem<M> {
    model: Box<dyn Atomic<M>>,
    out: Outbox<M>,
}

/// One transition: the model, its bag, what PDEVS prescribes, and the result.
struct TransitionItem<M> {
    model: Box<dyn Atomic<M>>,
    kind: TransitionKind,
    tl: Time,
    bag: Vec<(PortId, M)>,
    next: Time,
}

/// The items of one worker for one phase; only one of the two lists is non-empty.
struct Chunk<M> {
    t: Time,
    outputs: Vec<OutputItem<M>>,
    transitions: Vec<TransitionItem<M>>,
}

/// The simulator's own tables, lent whole to part 0 for one phase. Swapping a `Vec` in and
/// out is O(1), so the calling thread runs its share in place and only the workers' shares
/// are moved item by item.
struct Tables<M> {
    t: Time,
    /// Items `[0, n0)` of `imminent` (λ phase) or `work` (transition phase) are part 0's.
    n0: usize,
    lambda: bool,
    models: Vec<Box<dyn Atomic<M>>>,
    imminent: Vec<u32>,
    outboxes: Vec<Outbox<M>>,
    work: Vec<(u32, TransitionKind)>,
    bags: Vec<Vec<(PortId, M)>>,
    tl: Vec<Time>,
    next_times: Vec<Time>,
}

/// The pool's job: part 0 works on the lent tables, part p >= 1 on chunk p. The caller fills
/// them before `run` and takes them back after; the pool orders those accesses, so each lock
/// is uncontended.
struct Work<M> {
    tables: Mutex<Tables<M>>,
    chunks: Vec<Mutex<Chunk<M>>>,
    /// Nanoseconds each part spent on its items in the last phase (the pool's join orders
    /// these relaxed stores before the caller's loads).
    elapsed: Vec<AtomicU64>,
}

impl<M: Send + 'static> Job for Work<M> {
    fn run(&self, part: usize, _parts: usize) {
        let start = Instant::now();
        self.part(part);
        let ns = start.elapsed().as_nanos().min(u64::MAX as u128) as u64;
        self.elapsed[part].store(ns, Ordering::Relaxed);
    }
}

impl<M: Send + 'static> Work<M> {
    fn part(&self, part: usize) {
        if part == 0 {
            let mut guard = self.tables.lock();
            let tb = &mut *guard;
            let t = tb.t;
            if tb.lambda {
                for (k, &i) in tb.imminent[..tb.n0].iter().enumerate() {
                    tb.models[i as usize].output(t, &mut tb.outboxes[k]);
                }
            } else {
                for (k, &(i, kind)) in tb.work[..tb.n0].iter().enumerate() {
                    let i = i as usize;
                    tb.next_times[k] =
                        transition(tb.models[i].as_mut(), kind, t, tb.tl[i], &tb.bags[i]);
                }
            }
            return;
        }
        let mut guard = self.chunks[part].lock();
        let chunk = &mut *guard;
        let t = chunk.t;
        for it in &mut chunk.outputs {
            it.model.output(t, &mut it.out);
        }
        for it in &mut chunk.transitions {
            it.next = transition(it.model.as_mut(), it.kind, t, it.tl, &it.bag);
        }
    }
}

/// Extra share of the calling thread before any phase was timed; measured with
/// `benches/devstone.rs`-style runs of periodic models on the reference machine (0.2
/// balances the two threads of a phase of cheap items).
const CALLER_BIAS: f64 = 0.2;

/// A transition phase whose parts took this long in all (ns) is long enough for its
/// per-part times to say where the cost lies, against timer and scheduling noise.
const LEARN_NS: u64 = 100_000;

/// The model-index cuts between parts before any phase was timed: part 0 (the calling
/// thread) works in place, the others on moved items, which cost more per item; so part 0
/// counts as 1 + CALLER_BIAS parts.
fn initial_cuts(parts: usize) -> Vec<f64> {
    let total = parts as f64 + CALLER_BIAS;
    (0..=parts)
        .map(|p| match p {
            0 => 0.0,
            p if p == parts => 1.0,
            p => (p as f64 + CALLER_BIAS) / total,
        })
        .collect()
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

/// Splits a phase's items (sorted by model index) among the parts by model index: part p
/// gets the models in `[N cuts[p], N cuts[p + 1])` of all N models. A model then runs on
/// the same thread from phase to phase, so its state stays in that core's cache; splitting
/// by position instead would move models between cores as the active set changes. Before
/// the cuts have been learned from timed phases, a part with over 1.5 times its share of
/// the items (active models in one stretch of indices) makes it split by position.
fn split(
    bounds: &mut [usize],
    n: usize,
    models: usize,
    cuts: &[f64],
    learned: bool,
    index: impl Fn(usize) -> u32,
) {
    let parts = bounds.len() - 1;
    let first_at_least = |bound: usize| {
        // Binary search: items are in ascending model order.
        let (mut lo, mut hi) = (0, n);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if (index(mid) as usize) < bound {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo
    };
    bounds[0] = 0;
    bounds[parts] = n;
    let mut worst = 0;
    for p in 1..parts {
        let cut = (models as f64 * cuts[p]) as usize;
        bounds[p] = first_at_least(cut);
        worst = worst.max(bounds[p] - bounds[p - 1]);
    }
    worst = worst.max(n - bounds[parts - 1]);
    if !learned && 2 * worst * parts > 3 * n {
        for (p, b) in bounds.iter_mut().enumerate().take(parts).skip(1) {
            *b = (n as f64 * cuts[p]) as usize;
        }
    }
}

/// The two parallel phases of the simulator's step, and when to use them.
pub struct ParallelExec<M: Send + 'static> {
    threads: usize,
    threshold: usize,
    /// The threshold of λ phases, which are often far cheaper than transitions.
    output_threshold: usize,
    /// `None` for one thread: everything then runs inline.
    pool: Option<Pool<Work<M>>>,
    /// Part p's items of the current phase are `bounds[p]..bounds[p + 1]`.
    bounds: Vec<usize>,
    /// Where the model index range is cut between parts (see [`split`]), learned from the
    /// parts' times in long transition phases ([`rebalance`]).
    cuts: Vec<f64>,
    learned: bool,
}

impl<M: Send + Sync + 'static> ParallelExec<M> {
    /// The threshold for models of unknown cost: the crossover measured on the reference
    /// machine for transitions of about 100 ns (see the module docs). Heavier models gain
    /// from smaller sizes on; models whose transitions take 60 ns or less never gain and
    /// should use the sequential engine, or a threshold from [`threshold_for_work`].
    pub const DEFAULT_THRESHOLD: usize = 256;

    /// An engine on `threads` threads (the caller plus `threads - 1` workers, started now)
    /// that uses them for phases of at least `threshold` items.
    pub fn new(threads: usize, threshold: usize) -> Self {
        let threads = threads.max(1);
        let pool = (threads > 1).then(|| {
            let chunks = (0..threads)
                .map(|_| {
                    Mutex::new(Chunk {
                        t: Time::ZERO,
                        outputs: Vec::new(),
                        transitions: Vec::new(),
                    })
                })
                .collect();
            let tables = Mutex::new(Tables {
                t: Time::ZERO,
                n0: 0,
                lambda: false,
                models: Vec::new(),
                imminent: Vec::new(),
                outboxes: Vec::new(),
                work: Vec::new(),
                bags: Vec::new(),
                tl: Vec::new(),
                next_times: Vec::new(),
            });
            let elapsed = (0..threads).map(|_| AtomicU64::new(0)).collect();
            Pool::new(
                threads,
                Arc::new(Work {
                    tables,
                    chunks,
                    elapsed,
                }),
            )
        });
        ParallelExec {
            threads,
            threshold,
            output_threshold: threshold,
            pool,
            bounds: vec![0; threads + 1],
            cuts: initial_cuts(threads),
            learned: false,
        }
    }

    pub fn threads(&self) -> usize {
        self.threads
    }

    /// A new engine with this one's threads and thresholds (its own workers).
    pub(crate) fn like(&self) -> Self {
        let mut e = Self::new(self.threads, self.threshold);
        e.output_threshold = self.output_threshold;
        e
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

    /// Whether a transition phase of `active` items runs on the workers.
    #[inline]
    pub fn worth_it(&self, active: usize) -> bool {
        self.pool.is_some() && active > 0 && active >= self.threshold
    }

    /// Whether a λ phase of `imminent` items runs on the workers.
    #[inline]
    pub fn outputs_worth_it(&self, imminent: usize) -> bool {
        self.pool.is_some() && imminent > 0 && imminent >= self.output_threshold
    }

    /// λ of `imminent[k]` into `outboxes[k]` for every k.
    pub fn outputs(
        &mut self,
        t: Time,
        models: &mut Vec<Box<dyn Atomic<M>>>,
        imminent: &mut Vec<u32>,
        outboxes: &mut Vec<Outbox<M>>,
    ) {
        let Some(pool) = &mut self.pool else {
            for (k, &i) in imminent.iter().enumerate() {
                models[i as usize].output(t, &mut outboxes[k]);
            }
            return;
        };
        let parts = pool.threads();
        let n = imminent.len();
        split(
            &mut self.bounds,
            n,
            models.len(),
            &self.cuts,
            self.learned,
            |k| imminent[k],
        );
        for p in 1..parts {
            let mut c = pool.job().chunks[p].lock();
            c.t = t;
            let (lo, hi) = (self.bounds[p], self.bounds[p + 1]);
            for (&i, out) in imminent[lo..hi].iter().zip(&mut outboxes[lo..hi]) {
                c.outputs.push(OutputItem {
                    model: std::mem::replace(&mut models[i as usize], Box::new(Vacant)),
                    out: std::mem::take(out),
                });
            }
        }
        {
            let mut tb = pool.job().tables.lock();
            tb.t = t;
            tb.lambda = true;
            tb.n0 = self.bounds[1];
            std::mem::swap(&mut tb.models, models);
            std::mem::swap(&mut tb.imminent, imminent);
            std::mem::swap(&mut tb.outboxes, outboxes);
        }
        pool.run();
        {
            let mut tb = pool.job().tables.lock();
            std::mem::swap(&mut tb.models, models);
            std::mem::swap(&mut tb.imminent, imminent);
            std::mem::swap(&mut tb.outboxes, outboxes);
        }
        for p in 1..parts {
            let mut c = pool.job().chunks[p].lock();
            let (lo, hi) = (self.bounds[p], self.bounds[p + 1]);
            for ((&i, out), it) in imminent[lo..hi]
                .iter()
                .zip(&mut outboxes[lo..hi])
                .zip(c.outputs.drain(..))
            {
                models[i as usize] = it.model;
                *out = it.out;
            }
        }
    }

    /// The transition `work[k]` prescribes for each model, with its bag; its next event time
    /// into `next_times[k]` (`next_times` has `work.len()` entries).
    pub fn transitions(
        &mut self,
        t: Time,
        models: &mut Vec<Box<dyn Atomic<M>>>,
        work: &mut Vec<(u32, TransitionKind)>,
        bags: &mut Vec<Vec<(PortId, M)>>,
        tl: &mut Vec<Time>,
        next_times: &mut Vec<Time>,
    ) {
        let Some(pool) = &mut self.pool else {
            for (k, &(i, kind)) in work.iter().enumerate() {
                let i = i as usize;
                next_times[k] = transition(models[i].as_mut(), kind, t, tl[i], &bags[i]);
            }
            return;
        };
        let parts = pool.threads();
        let n = work.len();
        split(
            &mut self.bounds,
            n,
            models.len(),
            &self.cuts,
            self.learned,
            |k| work[k].0,
        );
        for p in 1..parts {
            let mut c = pool.job().chunks[p].lock();
            c.t = t;
            let (lo, hi) = (self.bounds[p], self.bounds[p + 1]);
            for &(i, kind) in &work[lo..hi] {
                let i = i as usize;
                c.transitions.push(TransitionItem {
                    model: std::mem::replace(&mut models[i], Box::new(Vacant)),
                    kind,
                    tl: tl[i],
                    bag: std::mem::take(&mut bags[i]),
                    next: Time::INFINITY,
                });
            }
        }
        {
            let mut tb = pool.job().tables.lock();
            tb.t = t;
            tb.lambda = false;
            tb.n0 = self.bounds[1];
            std::mem::swap(&mut tb.models, models);
            std::mem::swap(&mut tb.work, work);
            std::mem::swap(&mut tb.bags, bags);
            std::mem::swap(&mut tb.tl, tl);
            std::mem::swap(&mut tb.next_times, next_times);
        }
        pool.run();
        let times: Vec<u64> = pool
            .job()
            .elapsed
            .iter()
            .map(|e| e.load(Ordering::Relaxed))
            .collect();
        if times.iter().sum::<u64>() >= LEARN_NS {
            rebalance(&mut self.cuts, &times);
            self.learned = true;
        }
        {
            let mut tb = pool.job().tables.lock();
            std::mem::swap(&mut tb.models, models);
            std::mem::swap(&mut tb.work, work);
            std::mem::swap(&mut tb.bags, bags);
            std::mem::swap(&mut tb.tl, tl);
            std::mem::swap(&mut tb.next_times, next_times);
        }
        for p in 1..parts {
            let mut c = pool.job().chunks[p].lock();
            let (lo, hi) = (self.bounds[p], self.bounds[p + 1]);
            for ((&(i, _), next), it) in work[lo..hi]
                .iter()
                .zip(&mut next_times[lo..hi])
                .zip(c.transitions.drain(..))
            {
                let i = i as usize;
                models[i] = it.model;
                bags[i] = it.bag;
                *next = it.next;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_covers_every_item_once_in_order() {
        // Active models bunched at the top of the index range: the index split would give
        // part 0 nothing, so the split falls back to positions.
        let ids: Vec<u32> = (900..1000).collect();
        let mut b = [0; 3];
        let cuts = initial_cuts(2);
        split(&mut b, ids.len(), 1000, &cuts, false, |k| ids[k]);
        assert_eq!((b[0], b[2]), (0, 100));
        assert!(b[1] > 30 && b[1] < 70, "{b:?}");
        // Spread evenly: split by index, part 0 counting as 1.2 of 2.2 parts: the cut is at
        // model 1000 * 1.2 / 2.2 = 545, and the first even id from there (546) is item 273.
        let ids: Vec<u32> = (0..1000).step_by(2).collect();
        split(&mut b, ids.len(), 1000, &cuts, false, |k| ids[k]);
        assert_eq!(b, [0, 273, 500]);
        let mut b4 = [0; 5];
        split(&mut b4, ids.len(), 1000, &initial_cuts(4), false, |k| {
            ids[k]
        });
        assert!(
            b4.windows(2).all(|w| w[0] <= w[1]) && b4[4] == 500,
            "{b4:?}"
        );
    }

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
        let mut c3 = initial_cuts(3);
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
