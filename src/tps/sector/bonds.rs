//! Tethers in sector windows. A binding decision reads both particles' valence (their
//! tether counts) and affinity, and an off-rate detachment changes a particle's tethers
//! without changing its trajectory, so a halo copy is exact at an event only if its tether
//! history agrees with its owner's as well as its trajectory history. Each sector logs the
//! tether changes its responder makes, per particle end, and the halo check compares them.

use super::super::msg::{TetherChange, TetherEnd, NONE};
use super::super::responder::Particle;
use crate::devs::Time;

/// One end of a tether change: particle, time, the other end (`NONE` for an anchor),
/// whether it was made.
pub(super) type LinkUpdate = (u32, Time, u32, bool);

/// Both ends of a tether change the responder announced at `t`.
pub(super) fn log(out: &mut Vec<LinkUpdate>, t: Time, c: &TetherChange) {
    match c.tether.other {
        TetherEnd::Particle(j) => {
            out.push((c.a, t, j, c.attached));
            out.push((j, t, c.a, c.attached));
        }
        TetherEnd::Anchor(_) => out.push((c.a, t, NONE, c.attached)),
    }
}

/// A sector's tether changes of one window, by particle.
#[derive(Default)]
pub(super) struct LinkIndex {
    log: Vec<LinkUpdate>,
    first: Vec<u32>,
}

impl LinkIndex {
    pub(super) fn new(n: usize, mut log: Vec<LinkUpdate>) -> LinkIndex {
        if log.is_empty() {
            return LinkIndex::default();
        }
        log.sort_by_key(|u| u.0);
        let mut first = vec![0u32; n + 1];
        for u in &log {
            first[u.0 as usize + 1] += 1;
        }
        for i in 0..n {
            first[i + 1] += first[i];
        }
        LinkIndex { log, first }
    }

    /// The particles with a tether change here (with repeats).
    pub(super) fn particles(&self) -> impl Iterator<Item = u32> + '_ {
        self.log.iter().map(|u| u.0)
    }

    fn history(&self, i: u32) -> &[LinkUpdate] {
        if self.first.is_empty() {
            return &[];
        }
        let (a, b) = (self.first[i as usize], self.first[i as usize + 1]);
        &self.log[a as usize..b as usize]
    }

    /// The first time particle `i`'s tether history here and in `other` differ.
    pub(super) fn divergence(&self, other: &LinkIndex, i: u32) -> Time {
        let (a, b) = (self.history(i), other.history(i));
        for k in 0..a.len().max(b.len()) {
            match (a.get(k), b.get(k)) {
                (Some(x), Some(y)) if x == y => continue,
                (Some(x), Some(y)) => return x.1.min(y.1),
                (Some(x), None) | (None, Some(x)) => return x.1,
                (None, None) => unreachable!(),
            }
        }
        Time::INFINITY
    }
}

/// Whether a copy agrees with its owner's state in its tethers (with their breaks) and
/// affinity.
pub(super) fn same_bonds(copy: &Particle, truth: &Particle) -> bool {
    copy.affinity == truth.affinity && copy.links == truth.links
}

/// The particles at the far end of the tethers that a copy has and its owner has not, or
/// the other way round.
pub(super) fn partners_of_changes<'a>(
    copy: &'a Particle,
    truth: &'a Particle,
) -> impl Iterator<Item = u32> + 'a {
    let only_in =
        |a: &'a Particle, b: &'a Particle| a.links.iter().filter(move |l| !b.links.contains(l));
    only_in(copy, truth)
        .chain(only_in(truth, copy))
        .filter_map(|l| match l.tether.other {
            TetherEnd::Particle(j) => Some(j),
            TetherEnd::Anchor(_) => None,
        })
}
