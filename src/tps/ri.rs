//! RI, the random-impulse generator (the paper's atomic model example): per particle,
//! Poisson impulse times at rate λ, each with a standard-normal draw ξ. It knows no masses
//! or velocities; the responder applies the law. Every draw is keyed by (seed, particle,
//! that particle's impulse count), so no schedule or thread order can change it.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::msg::Msg;
use super::rng::{exponential, keyed_rng, standard_normal3, DrawKind};
use crate::devs::{Atomic, Bag, Outbox, Time};

/// One particle's impulse stream at an event boundary: impulses drawn so far, whether the
/// particle is in the system, and when its next impulse is due.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RiStream {
    pub count: u64,
    pub active: bool,
    pub next: Option<Time>,
}

#[derive(Clone)]
pub struct RandomImpulseGenerator {
    seed: u64,
    rates: Vec<f64>,
    counts: Vec<u64>,
    /// Whether particle i is in the system, and which of its filed impulses is current.
    active: Vec<bool>,
    gen: Vec<u32>,
    fel: BinaryHeap<Reverse<(Time, u32, u32)>>,
    /// The impulses due next, taken off the heap, in particle order, at `due_time`.
    due: Vec<u32>,
    due_time: Time,
}

impl RandomImpulseGenerator {
    /// `rates[i]` is particle i's impulse rate (0 = none).
    pub fn new(seed: u64, rates: Vec<f64>, start: Time) -> Self {
        let mut g = RandomImpulseGenerator {
            seed,
            counts: vec![0; rates.len()],
            active: vec![true; rates.len()],
            gen: vec![0; rates.len()],
            fel: BinaryHeap::new(),
            due: Vec::new(),
            due_time: Time::INFINITY,
            rates,
        };
        for i in 0..g.rates.len() as u32 {
            g.schedule(i, start);
        }
        g.collect_due();
        g
    }

    /// Every particle's stream, as of now.
    pub fn streams(&self) -> Vec<RiStream> {
        let mut s: Vec<RiStream> = (0..self.rates.len())
            .map(|i| RiStream {
                count: self.counts[i],
                active: self.active[i],
                next: None,
            })
            .collect();
        let current = |i: u32, gen: u32| self.active[i as usize] && self.gen[i as usize] == gen;
        for &Reverse((at, i, gen)) in self.fel.iter() {
            if current(i, gen) {
                s[i as usize].next = Some(at);
            }
        }
        for &i in &self.due {
            s[i as usize].next = Some(self.due_time);
        }
        s
    }

    /// A generator continuing from `streams` (one per particle, as [`Self::streams`] gives).
    pub fn restore(seed: u64, rates: Vec<f64>, streams: &[RiStream]) -> Self {
        let mut g = RandomImpulseGenerator {
            seed,
            counts: streams.iter().map(|s| s.count).collect(),
            active: streams.iter().map(|s| s.active).collect(),
            gen: vec![0; rates.len()],
            fel: streams
                .iter()
                .enumerate()
                .filter(|(_, s)| s.active)
                .filter_map(|(i, s)| s.next.map(|t| Reverse((t, i as u32, 0))))
                .collect(),
            due: Vec::new(),
            due_time: Time::INFINITY,
            rates,
        };
        g.collect_due();
        g
    }

    fn collect_due(&mut self) {
        self.due.clear();
        // Superseded entries (removed particles, restarted streams) leave first.
        while let Some(&Reverse((_, i, gen))) = self.fel.peek() {
            if self.active[i as usize] && self.gen[i as usize] == gen {
                break;
            }
            self.fel.pop();
        }
        self.due_time = self.fel.peek().map_or(Time::INFINITY, |r| r.0 .0);
        while let Some(&Reverse((at, i, gen))) = self.fel.peek() {
            if at != self.due_time {
                break;
            }
            self.fel.pop();
            if self.active[i as usize] && self.gen[i as usize] == gen {
                self.due.push(i);
            }
        }
        self.due.sort_unstable();
    }

    fn schedule(&mut self, i: u32, from: Time) {
        let rate = self.rates[i as usize];
        // A stopped particle's stale heap entries are skipped by `collect_due`'s caller.
        if rate > 0.0 {
            let k = self.counts[i as usize];
            let mut rng = keyed_rng(self.seed, DrawKind::RiTime, i as u64, 0, k);
            self.fel.push(Reverse((
                from.plus(exponential(&mut rng, rate)),
                i,
                self.gen[i as usize],
            )));
        }
    }

    fn draw(&self, i: u32) -> glam::DVec3 {
        let mut rng = keyed_rng(
            self.seed,
            DrawKind::RiKick,
            i as u64,
            0,
            self.counts[i as usize],
        );
        standard_normal3(&mut rng)
    }

    /// Stops impulses to particle `i` (it left the system).
    pub fn stop(&mut self, i: u32) {
        self.active[i as usize] = false;
        self.gen[i as usize] = self.gen[i as usize].wrapping_add(1);
    }
}

impl Atomic<Msg> for RandomImpulseGenerator {
    fn input_ports(&self) -> Vec<String> {
        vec!["stop".into(), "start".into(), "sync".into()]
    }

    fn fork(&self) -> Option<Box<dyn Atomic<Msg>>> {
        Some(Box::new(self.clone()))
    }

    fn output_ports(&self) -> Vec<String> {
        vec!["impulse".into()]
    }

    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }

    fn next_event_time(&self, _last: Time) -> Time {
        self.due_time
    }

    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        for &i in &self.due {
            out.send(
                0,
                Msg::Impulse {
                    id: i,
                    xi: self.draw(i),
                },
            );
        }
    }

    fn internal(&mut self, t: Time) {
        let due = std::mem::take(&mut self.due);
        for &i in &due {
            self.counts[i as usize] += 1;
            self.schedule(i, t);
        }
        self.due = due;
        self.collect_due();
    }

    fn external(&mut self, t: Time, _e: f64, bag: &Bag<Msg>) {
        self.unpark();
        for (_, m) in bag {
            match m {
                Msg::Remove { id, .. } => self.stop(*id),
                Msg::Insert { id, .. } if !self.active[*id as usize] => {
                    self.active[*id as usize] = true;
                    self.gen[*id as usize] = self.gen[*id as usize].wrapping_add(1);
                    self.schedule(*id, t);
                }
                // A copy the sector engine's models let go of, or one they take in with
                // its owner's stream.
                Msg::Sync(s) if !s.present => self.stop(s.id),
                Msg::Sync(s) => {
                    if let Some(st) = s.ri {
                        let i = s.id as usize;
                        self.counts[i] = st.count;
                        self.active[i] = st.active;
                        self.gen[i] = self.gen[i].wrapping_add(1);
                        if let (true, Some(at)) = (st.active, st.next) {
                            self.fel.push(Reverse((at, s.id, self.gen[i])));
                        }
                    }
                }
                _ => {}
            }
        }
        self.collect_due();
    }
}

impl RandomImpulseGenerator {
    /// Puts the collected due impulses back, so that inputs can change them.
    fn unpark(&mut self) {
        for &i in &self.due {
            self.fel
                .push(Reverse((self.due_time, i, self.gen[i as usize])));
        }
        self.due.clear();
    }
}
