//! A block of Cell-DEVS cells as one atomic model: the resultant of the coupled model of its
//! cells (DEVS is closed under coupling), computed directly.
//!
//! Each cell is Wainer and Giambiasi's cell: it holds a state; when a cell of its
//! neighbourhood (itself included) changes, it evaluates its local rule and queues the new
//! state for output after the rule's delay ([`super::delay`]). The block keeps its cells'
//! states on a grid padded by the neighbourhood's radius: the padding holds the block's
//! copies of the cells of neighbouring blocks (its halo), updated from their outputs, or the
//! border's fixed state. One step of the block at time t is the step of all its cells at t:
//!
//! - λ: the cells whose queued outputs are due send their new states; the block sends the
//!   ones that other blocks read (within a radius of its edge) on `out`, and a digest of all
//!   of them on `changes` (so the kernel trace covers every cell);
//! - δint / δext / δconf: the due states are committed, the neighbours' outputs written into
//!   the halo, an input to the space noted, and every cell whose neighbourhood holds a
//!   changed cell (every cell, for an input) is evaluated.
//!
//! Quiescent cells cost nothing: a cell is evaluated only when its neighbourhood changed,
//! as in CD++. A block of one cell is exactly one Cell-DEVS cell, so a space of 1 x 1 blocks
//! is the coupled model of cells itself ([`super::space`]).

use std::sync::Arc;

use super::delay::{DelayKind, DelayQueue};
use super::rule::{keyed, CellState, LocalRule, Neighbours, RuleCtx};
use crate::devs::{Atomic, Bag, Fnv64, Outbox, Time, TraceDigest};

/// Messages between blocks and into a cell space.
#[derive(Debug, Clone)]
pub enum CellMsg {
    /// New states of cells (global index `y * width + x`, state) at one instant, in the
    /// order they were committed.
    Changes(Arc<Vec<(u32, CellState)>>),
    /// Digest of every state change a block committed at one instant.
    Digest(u64),
    /// A value on an input port of the cell space.
    Input(i64),
}

impl TraceDigest for CellMsg {
    fn digest(&self, h: &mut Fnv64) {
        match self {
            CellMsg::Changes(list) => {
                h.write_u8(0);
                h.write_u64(list.len() as u64);
                for &(c, s) in list.iter() {
                    h.write_u32(c);
                    h.write_u16(s);
                }
            }
            CellMsg::Digest(d) => {
                h.write_u8(1);
                h.write_u64(*d);
            }
            CellMsg::Input(v) => {
                h.write_u8(2);
                h.write_i64(*v);
            }
        }
    }
}

/// Where a block sits in its space and what surrounds it.
#[derive(Debug, Clone, Copy)]
pub struct BlockPlace {
    pub x0: i32,
    pub y0: i32,
    pub w: i32,
    pub h: i32,
    pub space_w: i32,
    pub space_h: i32,
    /// `None`: wrapped borders; `Some(s)`: cells beyond the border hold `s`.
    pub wall: Option<CellState>,
}

/// A rule gave a state outside `0..state_count`: the first such, kept for the run to report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BadState {
    pub x: i32,
    pub y: i32,
    pub time: f64,
    pub state: CellState,
}

const NOT_INTERIOR: u32 = u32::MAX;

/// The atomic model of a block of cells.
pub struct Cells {
    place: BlockPlace,
    r: i32,
    pw: i32,
    ph: i32,
    /// The block's cells reach their own halo through the wrapped border.
    self_wrap: bool,
    grid: Vec<CellState>,
    /// Interior index of each padded position, `NOT_INTERIOR` for the halo.
    interior_of: Vec<u32>,
    linear: Vec<isize>,
    rule: Arc<dyn LocalRule>,
    queue: DelayQueue,
    evaluations_of: Vec<u32>,
    /// Interior cells that other blocks read.
    boundary: Vec<bool>,
    mark: Vec<u32>,
    stamp: u32,
    active: Vec<u32>,
    changed: Vec<u32>,
    due: Vec<(u32, CellState)>,
    input: Option<(u16, i64)>,
    counts: Vec<u64>,
    entered: Vec<u64>,
    updates: u64,
    digest: u64,
    seed: u64,
    bad: Option<BadState>,
}

/// One cell change as a word of the order-free change digest.
#[inline]
fn change_word(t: Time, cell: u32, s: CellState) -> u64 {
    keyed(
        0x6365_6c6c,
        [
            t.epoch() as u64,
            t.offset().to_bits(),
            cell as u64,
            s as u64,
        ],
    )
}

impl Cells {
    /// A block over `initial` (the whole space's states, row by row), every cell evaluated
    /// once at `start` as a Cell-DEVS space starts.
    pub fn new(
        place: BlockPlace,
        initial: &[CellState],
        rule: Arc<dyn LocalRule>,
        delay: DelayKind,
        seed: u64,
        start: Time,
    ) -> Self {
        let nb = rule.neighbourhood();
        let r = nb.radius();
        let (pw, ph) = (place.w + 2 * r, place.h + 2 * r);
        let n_pad = (pw * ph) as usize;
        let mut grid = vec![0; n_pad];
        let mut interior_of = vec![NOT_INTERIOR; n_pad];
        for py in 0..ph {
            for px in 0..pw {
                let (gx, gy) = (place.x0 + px - r, place.y0 + py - r);
                let p = (py * pw + px) as usize;
                grid[p] = match Self::wrap_coord(&place, gx, gy) {
                    Some((x, y)) => initial[(y * place.space_w + x) as usize],
                    None => place.wall.unwrap_or(0),
                };
                let (lx, ly) = (px - r, py - r);
                if (0..place.w).contains(&lx) && (0..place.h).contains(&ly) {
                    interior_of[p] = (ly * place.w + lx) as u32;
                }
            }
        }
        let linear = nb
            .list()
            .iter()
            .map(|&(dx, dy)| dy as isize * pw as isize + dx as isize)
            .collect();
        let n = (place.w * place.h) as usize;
        let boundary = (0..n)
            .map(|i| {
                let (lx, ly) = (i as i32 % place.w, i as i32 / place.w);
                lx < r || ly < r || lx >= place.w - r || ly >= place.h - r
            })
            .collect();
        let self_wrap = place.wall.is_none()
            && (place.w + 2 * r > place.space_w || place.h + 2 * r > place.space_h);
        let states = rule.state_count();
        let mut counts = vec![0u64; states];
        let mut me = Cells {
            place,
            r,
            pw,
            ph,
            self_wrap,
            queue: DelayQueue::new(
                delay,
                (0..n).map(|i| grid[Self::pad_index(r, pw, place.w, i as u32)]),
            ),
            grid,
            interior_of,
            linear,
            rule,
            evaluations_of: vec![0; n],
            boundary,
            mark: vec![0; n],
            stamp: 0,
            active: Vec::new(),
            changed: Vec::new(),
            due: Vec::new(),
            input: None,
            counts: Vec::new(),
            entered: vec![0; states],
            updates: 0,
            digest: 0,
            seed,
            bad: None,
        };
        for i in 0..n as u32 {
            let s = me.grid[me.pad(i)] as usize;
            match counts.get_mut(s) {
                Some(c) => *c += 1,
                None => {
                    let (x, y) = me.coords(i);
                    me.bad.get_or_insert(BadState {
                        x,
                        y,
                        time: start.as_f64(),
                        state: s as CellState,
                    });
                }
            }
        }
        me.counts = counts;
        me.stamp = 1;
        me.active.extend(0..n as u32);
        me.evaluate_active(start);
        me
    }

    /// Space coordinates of a point of the padded grid, wrapped; `None` beyond a wall.
    fn wrap_coord(place: &BlockPlace, gx: i32, gy: i32) -> Option<(i32, i32)> {
        match place.wall {
            None => Some((gx.rem_euclid(place.space_w), gy.rem_euclid(place.space_h))),
            Some(_) => ((0..place.space_w).contains(&gx) && (0..place.space_h).contains(&gy))
                .then_some((gx, gy)),
        }
    }

    #[inline]
    fn pad_index(r: i32, pw: i32, w: i32, i: u32) -> usize {
        let (lx, ly) = (i as i32 % w, i as i32 / w);
        ((ly + r) * pw + lx + r) as usize
    }

    #[inline]
    fn pad(&self, i: u32) -> usize {
        Self::pad_index(self.r, self.pw, self.place.w, i)
    }

    #[inline]
    fn coords(&self, i: u32) -> (i32, i32) {
        (
            self.place.x0 + i as i32 % self.place.w,
            self.place.y0 + i as i32 / self.place.w,
        )
    }

    #[inline]
    fn global(&self, i: u32) -> u32 {
        let (x, y) = self.coords(i);
        (y * self.place.space_w + x) as u32
    }

    /// Writes `s` into every halo position that shows space cell (gx, gy).
    fn write_halo(&mut self, gx: i32, gy: i32, s: CellState) {
        let (sw, sh) = (self.place.space_w, self.place.space_h);
        let wrap = self.place.wall.is_none();
        let xs: &[i32] = if wrap { &[-1, 0, 1] } else { &[0] };
        for &kx in xs {
            let px = gx + kx * sw - self.place.x0 + self.r;
            if !(0..self.pw).contains(&px) {
                continue;
            }
            for &ky in xs {
                let py = gy + ky * sh - self.place.y0 + self.r;
                if !(0..self.ph).contains(&py) {
                    continue;
                }
                let p = (py * self.pw + px) as usize;
                if self.interior_of[p] == NOT_INTERIOR && self.grid[p] != s {
                    self.grid[p] = s;
                    self.changed.push(p as u32);
                }
            }
        }
    }

    fn commit(&mut self, t: Time) {
        let mut due = std::mem::take(&mut self.due);
        self.queue.take_due(t, &mut due);
        for &(c, s) in &due {
            let p = self.pad(c);
            let old = self.grid[p];
            if old == s {
                continue;
            }
            self.grid[p] = s;
            self.counts[old as usize] -= 1;
            self.counts[s as usize] += 1;
            self.entered[s as usize] += 1;
            self.digest = self.digest.wrapping_add(change_word(t, self.global(c), s));
            self.changed.push(p as u32);
            if self.self_wrap && self.boundary[c as usize] {
                let (x, y) = self.coords(c);
                self.write_halo(x, y, s);
            }
        }
        self.due = due;
    }

    fn apply(&mut self, bag: &Bag<CellMsg>) {
        for (port, msg) in bag {
            match msg {
                CellMsg::Changes(list) if *port == 0 => {
                    let sw = self.place.space_w as u32;
                    for &(g, s) in list.iter() {
                        self.write_halo((g % sw) as i32, (g / sw) as i32, s);
                    }
                }
                CellMsg::Input(v) if *port > 0 => self.input = Some((*port - 1, *v)),
                _ => {}
            }
        }
    }

    /// Marks for evaluation every cell whose neighbourhood holds a changed position (every
    /// cell if an input arrived), then evaluates them.
    fn activate_and_evaluate(&mut self, t: Time) {
        self.stamp = self.stamp.wrapping_add(1);
        if self.stamp == 0 {
            self.mark.iter_mut().for_each(|m| *m = 0);
            self.stamp = 1;
        }
        self.active.clear();
        if self.input.is_some() {
            self.active.extend(0..self.mark.len() as u32);
        } else {
            for &p in &self.changed {
                for &o in &self.linear {
                    let q = p as isize - o;
                    if q < 0 || q as usize >= self.interior_of.len() {
                        continue;
                    }
                    let c = self.interior_of[q as usize];
                    if c != NOT_INTERIOR && self.mark[c as usize] != self.stamp {
                        self.mark[c as usize] = self.stamp;
                        self.active.push(c);
                    }
                }
            }
        }
        self.changed.clear();
        self.evaluate_active(t);
        self.input = None;
    }

    fn evaluate_active(&mut self, t: Time) {
        let states = self.counts.len();
        let time = t.as_f64();
        let generation = t.epoch();
        let w = self.place.w as u32;
        // Rules mostly give one delay: the output instant is computed once per delay.
        let mut last_delay = f64::NAN;
        let mut at = t;
        for k in 0..self.active.len() {
            let c = self.active[k];
            let (lx, ly) = ((c % w) as i32, (c / w) as i32);
            let p = ((ly + self.r) * self.pw + lx + self.r) as usize;
            let (x, y) = (self.place.x0 + lx, self.place.y0 + ly);
            let ctx = RuleCtx {
                x,
                y,
                time,
                generation,
                evaluations: self.evaluations_of[c as usize],
                input: self.input,
                seed: self.seed,
            };
            let view = Neighbours {
                grid: &self.grid,
                centre: p,
                stride: self.pw as isize,
                radius: self.r,
                linear: &self.linear,
            };
            let (new, delay) = self.rule.local(&view, &ctx);
            self.updates += 1;
            self.evaluations_of[c as usize] += 1;
            if new as usize >= states || delay.is_nan() || delay < 0.0 {
                self.bad.get_or_insert(BadState {
                    x,
                    y,
                    time,
                    state: new,
                });
                continue;
            }
            if delay.to_bits() != last_delay.to_bits() {
                last_delay = delay;
                at = t.plus(delay);
            }
            self.queue.schedule(c, self.grid[p], new, at);
        }
    }

    /// Cells per state, over the block.
    pub fn counts(&self) -> &[u64] {
        &self.counts
    }

    /// How many times a cell of the block entered each state.
    pub fn entered(&self) -> &[u64] {
        &self.entered
    }

    /// Local-rule evaluations so far (cell updates).
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Order-free digest of every change committed (sum of one hash per change), so that
    /// spaces of different block sizes can be compared.
    pub fn change_digest(&self) -> u64 {
        self.digest
    }

    /// The first state out of range a rule gave (or an initial one), if any.
    pub fn bad_state(&self) -> Option<BadState> {
        self.bad
    }

    pub fn place(&self) -> BlockPlace {
        self.place
    }

    /// The state of the block's cell at space coordinates (x, y), if it is the block's.
    pub fn state(&self, x: i32, y: i32) -> Option<CellState> {
        let (lx, ly) = (x - self.place.x0, y - self.place.y0);
        ((0..self.place.w).contains(&lx) && (0..self.place.h).contains(&ly))
            .then(|| self.grid[((ly + self.r) * self.pw + lx + self.r) as usize])
    }

    /// Outputs pending in the delay queue.
    pub fn pending(&self) -> usize {
        self.queue.pending()
    }
}

impl Atomic<CellMsg> for Cells {
    fn input_ports(&self) -> Vec<String> {
        // Port 0 takes neighbours' changes; port k >= 1 the space's input k - 1 (named by
        // the space when it couples them).
        std::iter::once("neighbours".to_owned())
            .chain((0..crate::celldevs::space::MAX_INPUTS).map(|k| format!("input{k}")))
            .collect()
    }

    fn output_ports(&self) -> Vec<String> {
        vec!["out".into(), "changes".into()]
    }

    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }

    fn next_event_time(&self, _last: Time) -> Time {
        self.queue.next_time()
    }

    fn output(&self, t: Time, out: &mut Outbox<CellMsg>) {
        let mut edge = Vec::new();
        let mut h = Fnv64::new();
        let mut any = false;
        for (c, s) in self.queue.due(t) {
            if self.grid[self.pad(c)] == s {
                continue;
            }
            any = true;
            let g = self.global(c);
            h.write_u32(g);
            h.write_u16(s);
            if self.boundary[c as usize] {
                edge.push((g, s));
            }
        }
        if !edge.is_empty() {
            out.send(0, CellMsg::Changes(Arc::new(edge)));
        }
        if any {
            out.send(1, CellMsg::Digest(h.finish()));
        }
    }

    fn internal(&mut self, t: Time) {
        self.commit(t);
        self.activate_and_evaluate(t);
    }

    fn external(&mut self, t: Time, _elapsed: f64, bag: &Bag<CellMsg>) {
        self.apply(bag);
        self.activate_and_evaluate(t);
    }

    fn confluent(&mut self, t: Time, bag: &Bag<CellMsg>) {
        self.commit(t);
        self.apply(bag);
        self.activate_and_evaluate(t);
    }
}
