//! A piece of the simultaneous-event engine: the atomic models of one stretch of flattened
//! indices, with everything a step reads and writes of them, owned by one part of the
//! engine from step to step.
//!
//! A step is two phases, each run by every piece on its own models ([`super::parallel`]
//! runs them on worker threads or inline):
//!
//! - **λ and routing** ([`Piece::output_phase`]): the piece takes its imminent models from
//!   its own schedule, calls λ on each in flattened order, and routes each message through
//!   the flattened couplings, staging it for the piece that owns the receiver; the staged
//!   batches go into the engine's [`Mail`] grid, slot (this piece, receiving piece).
//! - **delivery, transitions and commit** ([`Piece::transition_phase`]): the piece drains
//!   its column of the grid, the root inputs' row first and then the pieces' rows in order,
//!   so each bag holds its messages in (sender, emission) order exactly as the sequential
//!   simulator's; it plans its active set, applies the PDEVS rule
//!   ([`super::model::transition`]) and commits each model's times into its own schedule.
//!
//! Pieces own disjoint ascending ranges, so the concatenation of the pieces' imminent sets,
//! work lists and output digests, in piece order, is the sequential simulator's, and the
//! coordinator folds them into the trace in that order.

use devs_sync::Mail;

use super::coupled::{Dest, FlatModel};
use super::error::DevsError;
use super::model::{transition, Atomic, Outbox, PortId, TransitionKind};
use super::schedule::Schedule;
use super::time::Time;
use super::trace::{output_digest, TraceDigest};

/// A routed message: receiving model (flattened index), its input port, the message.
pub(crate) type Routed<M> = (u32, PortId, M);

/// The flattened couplings, shared read-only by every piece.
pub(crate) struct Routing {
    port_start: Vec<u32>,
    routes: Vec<(u32, u32)>,
    dests: Vec<Dest>,
}

impl Routing {
    pub(crate) fn of<M: 'static>(flat: &FlatModel<M>) -> Routing {
        Routing {
            port_start: flat.port_start.clone(),
            routes: flat.routes.clone(),
            dests: flat.dests.clone(),
        }
    }

    #[inline]
    pub(crate) fn dests(&self, model: usize, port: PortId) -> &[Dest] {
        let (a, b) = self.routes[self.port_start[model] as usize + port as usize];
        &self.dests[a as usize..b as usize]
    }
}

/// The piece of `bounds` (ascending, `bounds[0] = 0`, last = model count) holding `model`.
#[inline]
pub(crate) fn piece_of(bounds: &[u32], model: u32) -> usize {
    bounds[1..bounds.len() - 1].partition_point(|&b| b <= model)
}

/// What a phase needs to know of the step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StepInfo {
    pub t: Time,
    /// Keep each imminent model's output digest (the kernel trace is on).
    pub tracing: bool,
    /// Keep a copy of every output for the observer.
    pub watch: bool,
}

/// The models `lo..hi` and their simulation state.
pub(crate) struct Piece<M> {
    /// Which piece of `bounds` this is.
    index: usize,
    pub(crate) lo: u32,
    /// The engine's piece bounds (a copy, so that a worker needs nothing else).
    pub(crate) bounds: Vec<u32>,
    pub(crate) models: Vec<Box<dyn Atomic<M>>>,
    pub(crate) tl: Vec<Time>,
    pub(crate) tn: Vec<Time>,
    bags: Vec<Vec<(PortId, M)>>,
    /// Local indices by next event time; models due at the instant just committed are in
    /// `again` instead (as in the sequential simulator).
    schedule: Schedule,
    again: Vec<u32>,
    merge_scratch: Vec<u32>,
    /// This step's imminent models (local indices, ascending).
    imminent: Vec<u32>,
    outbox: Outbox<M>,
    /// Per receiving piece, the messages of this step not yet posted.
    staged: Vec<Vec<Routed<M>>>,
    receivers: Vec<u32>,
    bits: Vec<u64>,
    /// This step's active set (flattened indices, ascending) with each transition.
    pub(crate) work: Vec<(u32, TransitionKind)>,
    /// Output digest of each imminent model, in order (when tracing).
    pub(crate) digests: Vec<u64>,
    /// Every output in order, with its sender (when the observer watches outputs).
    pub(crate) log: Vec<(u32, PortId, M)>,
    /// Counters of the last phases, summed by the coordinator.
    pub(crate) outputs: u64,
    pub(crate) routed: u64,
    pub(crate) delivered: u64,
    /// Transitions of the last step by kind: internal, external, confluent.
    pub(crate) kinds: [u64; 3],
}

impl<M: TraceDigest + Clone + Send + 'static> Piece<M> {
    /// The piece of models `lo..hi` (`models`, with their last and next event times; the
    /// schedule is built from `tn`, except for the models listed in `again`, which are due
    /// at the instant just committed).
    pub(crate) fn new(
        bounds: Vec<u32>,
        index: usize,
        models: Vec<Box<dyn Atomic<M>>>,
        tl: Vec<Time>,
        tn: Vec<Time>,
        again: Vec<u32>,
    ) -> Self {
        let lo = bounds[index];
        let n = (bounds[index + 1] - lo) as usize;
        debug_assert!(models.len() == n && tl.len() == n && tn.len() == n);
        let mut schedule = Schedule::new(n);
        let mut due = vec![false; n];
        for &l in &again {
            due[l as usize] = true;
        }
        for (l, &t) in tn.iter().enumerate() {
            if !due[l] {
                schedule.set(l as u32, t);
            }
        }
        let parts = bounds.len() - 1;
        Piece {
            index,
            lo,
            bounds,
            models,
            tl,
            tn,
            bags: (0..n).map(|_| Vec::new()).collect(),
            schedule,
            again,
            merge_scratch: Vec::new(),
            imminent: Vec::new(),
            outbox: Outbox::default(),
            staged: (0..parts).map(|_| Vec::new()).collect(),
            receivers: Vec::new(),
            bits: vec![0; 2 * n.div_ceil(64)],
            work: Vec::new(),
            digests: Vec::new(),
            log: Vec::new(),
            outputs: 0,
            routed: 0,
            delivered: 0,
            kinds: [0; 3],
        }
    }

    /// An empty stand-in, left where a piece was taken out.
    pub(crate) fn empty() -> Self {
        Piece::new(
            vec![0, 0],
            0,
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
        )
    }

    /// The piece's earliest next event: `now` if a model is due at the instant just
    /// committed, `+inf` if none is scheduled.
    #[inline]
    pub(crate) fn next_time(&self, now: Time) -> Time {
        if self.again.is_empty() {
            self.schedule.min_time()
        } else {
            now
        }
    }

    /// Models due at the instant just committed, in flattened order (they leave the
    /// schedule, as in the sequential simulator).
    pub(crate) fn again(&self) -> impl Iterator<Item = u32> + '_ {
        self.again.iter().map(move |&l| self.lo + l)
    }

    pub(crate) fn len(&self) -> usize {
        self.models.len()
    }

    /// Imminent models of this step (known after the output phase).
    pub(crate) fn imminent_len(&self) -> usize {
        self.imminent.len()
    }

    /// A deep copy (see [`crate::devs::Simulator::try_fork`]); `names` are all the models'.
    pub(crate) fn try_fork(&self, names: &[String]) -> Result<Self, DevsError> {
        let models = self
            .models
            .iter()
            .enumerate()
            .map(|(l, m)| {
                m.fork().ok_or_else(|| DevsError::NotForkable {
                    model: names[self.lo as usize + l].clone(),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut p = Piece::new(
            self.bounds.clone(),
            self.index,
            models,
            self.tl.clone(),
            self.tn.clone(),
            self.again.clone(),
        );
        // Same heap layout, so ties pop in the same order (they would anyway: ties break
        // by index).
        p.schedule.clone_from(&self.schedule);
        Ok(p)
    }

    fn collect_imminent(&mut self, t: Time) {
        self.imminent.clear();
        if self.again.is_empty() {
            while let Some(l) = self.schedule.pop_if_at(t) {
                self.imminent.push(l);
            }
            return;
        }
        std::mem::swap(&mut self.imminent, &mut self.again);
        if self.schedule.min_time() == t {
            // As in the sequential simulator: not reached through the engine's own paths,
            // but merging keeps the order right whatever the heap holds.
            self.merge_scratch.clear();
            while let Some(l) = self.schedule.pop_if_at(t) {
                self.merge_scratch.push(l);
            }
            let a = std::mem::take(&mut self.imminent);
            let b = &self.merge_scratch;
            let (mut x, mut y) = (0, 0);
            while x < a.len() || y < b.len() {
                if y == b.len() || (x < a.len() && a[x] < b[y]) {
                    self.imminent.push(a[x]);
                    x += 1;
                } else {
                    self.imminent.push(b[y]);
                    y += 1;
                }
            }
            self.again = a;
            self.again.clear();
        }
    }

    /// Phase one of a step at `s.t`: λ of this piece's imminent models and the routing of
    /// their outputs, posted into row `me` of `mail`.
    pub(crate) fn output_phase(
        &mut self,
        s: &StepInfo,
        routing: &Routing,
        mail: &Mail<Routed<M>>,
        me: usize,
    ) {
        let t = s.t;
        self.collect_imminent(t);
        self.digests.clear();
        self.log.clear();
        self.outputs = 0;
        self.routed = 0;
        let single = self.bounds.len() == 2;
        for k in 0..self.imminent.len() {
            let l = self.imminent[k] as usize;
            let i = self.lo + l as u32;
            self.models[l].output(t, &mut self.outbox);
            if s.tracing {
                self.digests.push(output_digest(self.outbox.items()));
            }
            self.outputs += self.outbox.len() as u64;
            for (port, msg) in self.outbox.drain() {
                if s.watch {
                    self.log.push((i, port, msg.clone()));
                }
                let dests = routing.dests(i as usize, port);
                let Some((last, rest)) = dests.split_last() else {
                    continue;
                };
                for d in rest {
                    if d.model != Dest::ROOT {
                        let r = if single {
                            0
                        } else {
                            piece_of(&self.bounds, d.model)
                        };
                        self.staged[r].push((d.model, d.port, msg.clone()));
                        self.routed += 1;
                    }
                }
                if last.model != Dest::ROOT {
                    let r = if single {
                        0
                    } else {
                        piece_of(&self.bounds, last.model)
                    };
                    self.staged[r].push((last.model, last.port, msg));
                    self.routed += 1;
                }
            }
        }
        for (r, staged) in self.staged.iter_mut().enumerate() {
            if !staged.is_empty() {
                mail.post(me, r, staged);
            }
        }
    }

    /// Phase two of a step at `t`: delivery of column `me` of `mail` (row `rows - 1`, the
    /// root inputs, first), then the transitions of this piece's active set and their
    /// commit into its own schedule.
    pub(crate) fn transition_phase(&mut self, t: Time, mail: &Mail<Routed<M>>, me: usize) {
        self.receivers.clear();
        self.delivered = 0;
        let rows = mail.rows();
        for from in std::iter::once(rows - 1).chain(0..rows - 1) {
            let (lo, bags, receivers) = (self.lo, &mut self.bags, &mut self.receivers);
            let mut n = 0;
            mail.drain(from, me, |(m, port, msg)| {
                let l = m - lo;
                let bag = &mut bags[l as usize];
                if bag.is_empty() {
                    receivers.push(l);
                }
                bag.push((port, msg));
                n += 1;
            });
            self.delivered += n;
        }
        self.plan();
        self.kinds = [0; 3];
        for k in 0..self.work.len() {
            let (i, kind) = self.work[k];
            self.kinds[kind as usize] += 1;
            let l = (i - self.lo) as usize;
            let next = transition(self.models[l].as_mut(), kind, t, self.tl[l], &self.bags[l]);
            // As in the sequential simulator's commit: never earlier than now, and a model
            // due now waits in `again`, not in the heap.
            let tn = next.max(t);
            self.tl[l] = t;
            self.tn[l] = tn;
            if tn == t {
                self.schedule.set(l as u32, Time::INFINITY);
                self.again.push(l as u32);
            } else {
                self.schedule.set(l as u32, tn);
            }
            self.bags[l].clear();
        }
    }

    /// The active set in flattened order with the transition PDEVS prescribes; the same
    /// plan as the sequential simulator's (two bitmaps for a dense set, else a merge).
    fn plan(&mut self) {
        self.work.clear();
        let (r, m) = (self.receivers.len(), self.imminent.len());
        let n = self.len();
        let lo = self.lo;
        if r + m >= 64 && (r + m) * 256 >= n {
            let words = n.div_ceil(64);
            let (rec_bits, imm_bits) = self.bits.split_at_mut(words);
            for &l in &self.receivers {
                rec_bits[l as usize / 64] |= 1 << (l % 64);
            }
            for &l in &self.imminent {
                imm_bits[l as usize / 64] |= 1 << (l % 64);
            }
            for (w, (rw, iw)) in rec_bits.iter_mut().zip(imm_bits.iter_mut()).enumerate() {
                let (rx, ix) = (std::mem::take(rw), std::mem::take(iw));
                let mut x = rx | ix;
                while x != 0 {
                    let b = x.trailing_zeros();
                    let kind = KINDS[(((rx >> b) & 1) + ((rx & ix) >> b & 1)) as usize];
                    self.work.push((lo + w as u32 * 64 + b, kind));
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
            let (l, kind) = if next_imm < next_rec {
                a += 1;
                (next_imm, TransitionKind::Internal)
            } else if next_rec < next_imm {
                b += 1;
                (next_rec, TransitionKind::External)
            } else {
                a += 1;
                b += 1;
                (next_imm, TransitionKind::Confluent)
            };
            self.work.push((lo + l, kind));
        }
    }
}

/// The transition of a model that is imminent only, a receiver only, or both.
const KINDS: [TransitionKind; 3] = [
    TransitionKind::Internal,
    TransitionKind::External,
    TransitionKind::Confluent,
];

/// Splits `models` (all of them, with their times and the models due now) into the pieces
/// of `bounds`.
pub(crate) fn split_into_pieces<M: TraceDigest + Clone + Send + 'static>(
    bounds: &[u32],
    mut models: Vec<Box<dyn Atomic<M>>>,
    mut tl: Vec<Time>,
    mut tn: Vec<Time>,
    again: &[u32],
) -> Vec<Piece<M>> {
    let parts = bounds.len() - 1;
    let mut pieces = Vec::with_capacity(parts);
    // From the last piece down, so that each split_off takes a tail.
    for p in (0..parts).rev() {
        let lo = bounds[p] as usize;
        let (m, a, b) = (models.split_off(lo), tl.split_off(lo), tn.split_off(lo));
        let due = again
            .iter()
            .filter(|&&i| (bounds[p]..bounds[p + 1]).contains(&i))
            .map(|&i| i - bounds[p])
            .collect();
        pieces.push(Piece::new(bounds.to_vec(), p, m, a, b, due));
    }
    pieces.reverse();
    pieces
}

/// Gathers the pieces back into whole tables: models, last and next event times, and the
/// models due at the instant just committed (flattened indices, ascending).
#[allow(clippy::type_complexity)]
pub(crate) fn join_pieces<M>(
    pieces: Vec<Piece<M>>,
) -> (Vec<Box<dyn Atomic<M>>>, Vec<Time>, Vec<Time>, Vec<u32>) {
    let (mut models, mut tl, mut tn, mut again) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for p in pieces {
        again.extend(p.again.iter().map(|&l| p.lo + l));
        models.extend(p.models);
        tl.extend(p.tl);
        tn.extend(p.tn);
    }
    (models, tl, tn, again)
}
