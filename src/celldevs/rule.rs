//! Local rules: the τ of a Cell-DEVS cell, which maps the states of its neighbourhood (and
//! an input to the cell space, if one arrived) to the cell's next state and the delay after
//! which that state is output.
//!
//! Rules are Rust values behind the [`LocalRule`] trait; the rule table of a scene file
//! ([`super::table::RuleTable`]) is one of them. Randomness comes from [`RuleCtx::uniform`],
//! keyed by the rule's own choice of cell coordinates and the generation (or the cell's
//! evaluation counter), never by which thread evaluated the cell or in which order: the
//! trace cannot depend on the engine.

use super::neighbourhood::Neighbourhood;

/// A cell's state. Rules give it meaning (a species code, a bit field, a count).
pub type CellState = u16;

/// The states of one cell's neighbourhood, read in place from its block's padded grid.
pub struct Neighbours<'a> {
    pub(crate) grid: &'a [CellState],
    pub(crate) centre: usize,
    pub(crate) stride: isize,
    pub(crate) radius: i32,
    /// The neighbourhood's offsets as linear offsets into `grid`.
    pub(crate) linear: &'a [isize],
}

impl Neighbours<'_> {
    /// The state of the cell at offset (dx, dy). Offsets are clamped to the neighbourhood's
    /// radius: a rule reads only what its declared neighbourhood reaches, and the cell space
    /// couples each cell to exactly those cells.
    #[inline]
    pub fn at(&self, dx: i32, dy: i32) -> CellState {
        debug_assert!(dx.abs() <= self.radius && dy.abs() <= self.radius);
        let dx = dx.clamp(-self.radius, self.radius) as isize;
        let dy = dy.clamp(-self.radius, self.radius) as isize;
        self.grid[(self.centre as isize + dy * self.stride + dx) as usize]
    }

    /// The state of the k-th member of the neighbourhood ([`Neighbourhood::list`] order).
    #[inline]
    pub fn member(&self, k: usize) -> CellState {
        self.grid[(self.centre as isize + self.linear[k]) as usize]
    }

    /// The cell's own state.
    #[inline]
    pub fn own(&self) -> CellState {
        self.grid[self.centre]
    }

    /// Members other than the cell itself in state `s`.
    pub fn count(&self, s: CellState) -> usize {
        (1..self.linear.len())
            .filter(|&k| self.member(k) == s)
            .count()
    }
}

/// What a rule knows besides the neighbourhood's states.
#[derive(Debug, Clone, Copy)]
pub struct RuleCtx {
    /// The cell's coordinates in the space.
    pub x: i32,
    pub y: i32,
    /// The instant of the evaluation.
    pub time: f64,
    /// The generation, `floor(time)`: the step count of rules with unit delays.
    pub generation: i64,
    /// How many times this cell was evaluated before.
    pub evaluations: u32,
    /// An input to the cell space at this instant: (input port index, value).
    pub input: Option<(u16, i64)>,
    /// The scene's seed.
    pub seed: u64,
}

impl RuleCtx {
    /// A uniform number in [0, 1) that is a pure function of the seed and `key` (for
    /// example: a stream tag, cell coordinates, the generation). The same key gives the
    /// same number in every engine, thread and evaluation order.
    #[inline]
    pub fn uniform<const N: usize>(&self, key: [u64; N]) -> f64 {
        unit(self.bits(key))
    }

    /// 64 random bits keyed as [`Self::uniform`]'s number (which is their top 53 bits).
    #[inline]
    pub fn bits<const N: usize>(&self, key: [u64; N]) -> u64 {
        keyed(self.seed, key)
    }
}

/// The top 53 bits of `bits` as a number in [0, 1).
#[inline]
pub fn unit(bits: u64) -> f64 {
    (bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A 64-bit hash of (seed, key): the SplitMix64 finaliser applied to each word in turn,
/// which passes BigCrush as a counter-based generator.
#[inline]
pub fn keyed<const N: usize>(seed: u64, key: [u64; N]) -> u64 {
    let mut h = seed ^ 0x9e37_79b9_7f4a_7c15;
    for k in key {
        h = mix(h ^ k.wrapping_mul(0xd1b5_4a32_d192_ed03));
    }
    h
}

#[inline]
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A cell coordinate as a key word for [`RuleCtx::uniform`].
#[inline]
pub fn coord_key(x: i32, y: i32) -> u64 {
    ((x as u32 as u64) << 32) | y as u32 as u64
}

/// The local rule of every cell of a space.
pub trait LocalRule: Send + Sync {
    /// The cells the rule reads.
    fn neighbourhood(&self) -> Neighbourhood;

    /// States are `0..state_count()`; the cell space counts cells per state.
    fn state_count(&self) -> usize;

    /// The next state of the cell and the delay after which it is output (>= 0). Returning
    /// the current state schedules nothing.
    fn local(&self, n: &Neighbours<'_>, ctx: &RuleCtx) -> (CellState, f64);
}
