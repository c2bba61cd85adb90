//! The two atomic models of DEVStone: the seeder that starts a run, and the benchmark atom
//! whose transitions are counted.

use std::hint::black_box;

use crate::devs::{Atomic, Bag, Outbox, Time};

/// DEVStone's message: the receiving atom's count of events so far (what it forwards).
pub type Msg = u64;

/// Emits one message at t = 0 and is passive afterwards.
#[derive(Debug, Clone, Default)]
pub struct Seeder {
    fired: bool,
}

impl Seeder {
    pub fn new() -> Self {
        Seeder::default()
    }
}

impl Atomic<Msg> for Seeder {
    fn output_ports(&self) -> Vec<String> {
        vec!["out".into()]
    }

    fn time_advance(&self) -> f64 {
        if self.fired {
            f64::INFINITY
        } else {
            0.0
        }
    }

    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        out.send(0, 0);
    }

    fn internal(&mut self, _t: Time) {
        self.fired = true;
    }

    fn external(&mut self, _t: Time, _elapsed: f64, _bag: &Bag<Msg>) {}

    fn fork(&self) -> Option<Box<dyn Atomic<Msg>>> {
        Some(Box::new(self.clone()))
    }
}

/// The DEVStone atom: on input it counts the transition and the values received and becomes
/// imminent at once (ta = 0); at its internal event it emits its event count and passivates.
/// δconf is PDEVS's default (δint, then δext with e = 0), which is how DEVStone counts a
/// confluent transition: one internal plus one external.
#[derive(Debug, Clone, Default)]
pub struct Atom {
    int_work: u64,
    ext_work: u64,
    sigma_zero: bool,
    /// δint calls (including the one inside each δconf).
    pub internals: u64,
    /// δext calls (including the one inside each δconf).
    pub externals: u64,
    /// Input values received.
    pub events: u64,
}

impl Atom {
    /// An atom doing `int_work` / `ext_work` iterations of busy-work per transition.
    pub fn new(int_work: u64, ext_work: u64) -> Self {
        Atom {
            int_work,
            ext_work,
            ..Atom::default()
        }
    }
}

impl Atomic<Msg> for Atom {
    fn input_ports(&self) -> Vec<String> {
        vec!["in".into()]
    }

    fn output_ports(&self) -> Vec<String> {
        vec!["out".into()]
    }

    #[inline]
    fn time_advance(&self) -> f64 {
        if self.sigma_zero {
            0.0
        } else {
            f64::INFINITY
        }
    }

    #[inline]
    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        out.send(0, self.events);
    }

    #[inline]
    fn internal(&mut self, _t: Time) {
        self.internals += 1;
        self.sigma_zero = false;
        busy_work(self.int_work);
    }

    #[inline]
    fn external(&mut self, _t: Time, _elapsed: f64, bag: &Bag<Msg>) {
        self.externals += 1;
        self.events += bag.len() as u64;
        self.sigma_zero = true;
        busy_work(self.ext_work);
    }

    fn fork(&self) -> Option<Box<dyn Atomic<Msg>>> {
        Some(Box::new(self.clone()))
    }
}

/// `n` iterations of a Dhrystone-like integer loop (arithmetic, a branch, a small array
/// update), kept from being optimised away by `black_box`. It stands for the work a real
/// model does per transition, so that the engine's overhead can be weighed against it.
#[inline]
pub fn busy_work(n: u64) {
    if n == 0 {
        return;
    }
    let mut regs = [1u32, 2, 3, 4];
    let mut a = black_box(7u32);
    for i in 0..n {
        let k = (i & 3) as usize;
        a = a.wrapping_mul(1_103_515_245).wrapping_add(12_345);
        if a & 1 == 0 {
            regs[k] = regs[k].wrapping_add(a >> 3);
        } else {
            regs[k] ^= a.rotate_left(7);
        }
        a = black_box(a);
    }
    black_box(regs);
}
