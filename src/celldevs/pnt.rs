//! The presynaptic nerve terminal as a Cell-DEVS space, after the cellular models the paper
//! starts from (its Figures 2 and 3): a circular compartment of membrane cells with an
//! active zone at the bottom; vesicles and synapsin on the grid; synapsin that meets a
//! vesicle bonds to it at an on-rate, bonds break at an off-rate; an action potential takes
//! synapsin's affinity away (it recovers at a rate), which breaks every bond, and releases
//! vesicles next to the active zone with a release probability.
//!
//! **Movement without conflicts: Margolus block partitioning** (Toffoli & Margolus,
//! *Cellular Automata Machines*, 1987). At generation g the grid is cut into 2 x 2 blocks
//! whose corners sit at coordinates ≡ g (mod 2); each block permutes its movable contents
//! (free particles and empty space) by a quarter turn, clockwise or anticlockwise, with a
//! probability drawn for the block. Every cell of a block computes the same permutation from
//! the same four states and the same draw (keyed by the block's corner and the generation),
//! so no two particles ever enter one cell and none is lost or copied: the block's contents
//! are only permuted. Walls, bound particles and fusing vesicles stay where they are; the
//! others cycle over the block's remaining cells. With nothing fixed, each particle takes a
//! step of one cell along x or y every generation, and the spread of a cloud grows by exactly
//! one cell² per axis per generation (`docs/celldevs.md` derives it; a test checks it).
//!
//! A cell holds one particle (or nothing, or wall) in its low four bits. Particles carry the
//! generation's parity in bit 4, so that a cell holding one changes every generation and its
//! neighbours are evaluated again: cells far from every particle are quiescent and cost
//! nothing.

use super::neighbourhood::Neighbourhood;
use super::rule::{coord_key, unit, CellState, LocalRule, Neighbours, RuleCtx};

pub const EMPTY: CellState = 0;
pub const VESICLE: CellState = 1;
/// A vesicle held by a bound synapsin (in a cluster).
pub const VESICLE_BOUND: CellState = 2;
/// A synapsin with affinity for vesicles, free.
pub const SYNAPSIN: CellState = 3;
pub const SYNAPSIN_BOUND: CellState = 4;
/// A synapsin without affinity (phosphorylated after an action potential).
pub const SYNAPSIN_PHOSPHORYLATED: CellState = 5;
/// A vesicle fusing with the membrane: released, it leaves an empty cell a generation later.
pub const FUSED: CellState = 6;
pub const MEMBRANE: CellState = 7;
pub const ACTIVE_ZONE: CellState = 8;
pub const OUTSIDE: CellState = 9;
/// The parity bit that makes particle cells change every generation.
pub const PHASE: CellState = 16;
pub const STATES: usize = 32;

/// What a cell holds, without the parity bit.
#[inline]
pub fn content(s: CellState) -> CellState {
    s & (PHASE - 1)
}

#[inline]
pub fn is_particle(c: CellState) -> bool {
    matches!(
        c,
        VESICLE | VESICLE_BOUND | SYNAPSIN | SYNAPSIN_BOUND | SYNAPSIN_PHOSPHORYLATED
    )
}

#[inline]
pub fn is_vesicle(c: CellState) -> bool {
    matches!(c, VESICLE | VESICLE_BOUND)
}

#[inline]
pub fn is_synapsin(c: CellState) -> bool {
    matches!(c, SYNAPSIN | SYNAPSIN_BOUND | SYNAPSIN_PHOSPHORYLATED)
}

/// Probabilities per generation (per action potential for release).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PntRates {
    /// A synapsin with affinity next to a vesicle in its block bonds to it.
    pub p_bind: f64,
    /// A bound synapsin lets go of its vesicles.
    pub p_unbind: f64,
    /// A synapsin without affinity regains it.
    pub p_recover: f64,
    /// A block without a free vesicle turns.
    pub p_move_synapsin: f64,
    /// A block with a free vesicle turns (vesicles are larger and slower).
    pub p_move_vesicle: f64,
    /// A vesicle next to the active zone fuses at an action potential.
    pub p_release: f64,
}

impl PntRates {
    /// The first rate outside [0, 1], as (name, value).
    pub fn out_of_range(&self) -> Option<(&'static str, f64)> {
        [
            ("p_bind", self.p_bind),
            ("p_unbind", self.p_unbind),
            ("p_recover", self.p_recover),
            ("p_move_synapsin", self.p_move_synapsin),
            ("p_move_vesicle", self.p_move_vesicle),
            ("p_release", self.p_release),
        ]
        .into_iter()
        .find(|(_, v)| !(0.0..=1.0).contains(v))
    }
}

/// The PNT local rule on a `width` x `height` space (coordinates in draws' keys wrap at its
/// edges, so that the rule also runs on wrapped spaces).
#[derive(Debug, Clone)]
pub struct PntRule {
    pub rates: PntRates,
    pub width: i32,
    pub height: i32,
}

// Streams of the keyed draws: each draw is keyed by (cell or block corner, generation and
// stream), see [`draw`].
const UNBIND: u64 = 1;
const BIND: u64 = 2;
const TURN: u64 = 3;
const RECOVER: u64 = 5;
const RELEASE: u64 = 6;

/// The second key word of a draw: the generation and the stream (below 256).
#[inline]
fn draw(generation: i64, stream: u64) -> u64 {
    ((generation as u64) << 8) | stream
}

/// Corners of a block in cyclic (anticlockwise on screen, y down) order.
const CORNERS: [(i32, i32); 4] = [(0, 0), (1, 0), (1, 1), (0, 1)];

impl PntRule {
    #[inline]
    fn key(&self, x: i32, y: i32) -> u64 {
        // Coordinates are at most a cell beyond the grid: wrapping needs no division.
        let wrap = |v: i32, n: i32| {
            if v < 0 {
                v + n
            } else if v >= n {
                v - n
            } else {
                v
            }
        };
        coord_key(wrap(x, self.width), wrap(y, self.height))
    }

    #[inline]
    fn unbinds(&self, ctx: &RuleCtx, x: i32, y: i32) -> bool {
        ctx.uniform([self.key(x, y), draw(ctx.generation, UNBIND)]) < self.rates.p_unbind
    }

    fn action_potential(&self, n: &Neighbours<'_>, ctx: &RuleCtx, own: CellState) -> CellState {
        match own {
            SYNAPSIN | SYNAPSIN_BOUND | SYNAPSIN_PHOSPHORYLATED => SYNAPSIN_PHOSPHORYLATED,
            VESICLE | VESICLE_BOUND => {
                let at_zone = (-1..=1)
                    .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
                    .any(|(dx, dy)| content(n.at(dx, dy)) == ACTIVE_ZONE);
                let draw = ctx.uniform([self.key(ctx.x, ctx.y), draw(ctx.generation, RELEASE)]);
                if at_zone && draw < self.rates.p_release {
                    FUSED
                } else {
                    VESICLE
                }
            }
            _ => EMPTY,
        }
    }

    fn block_step(&self, n: &Neighbours<'_>, ctx: &RuleCtx, own: CellState) -> CellState {
        let g = ctx.generation;
        let o = (g & 1) as i32;
        // The corner within the block: (x - o) mod 2, also for negative x.
        let (cx, cy) = ((ctx.x - o) & 1, (ctx.y - o) & 1);
        let (ax, ay) = (ctx.x - cx, ctx.y - cy);
        let me = CORNERS.iter().position(|&k| k == (cx, cy)).unwrap_or(0);
        let mut c = [0; 4];
        let mut unbind = [false; 4];
        for (k, &(kx, ky)) in CORNERS.iter().enumerate() {
            c[k] = content(n.at(kx - cx, ky - cy));
            unbind[k] = c[k] == SYNAPSIN_BOUND && self.unbinds(ctx, ax + kx, ay + ky);
        }
        // Bonds made this generation, pair by pair of orthogonal corners (only blocks that
        // hold both a synapsin with affinity and a vesicle can make one).
        let mut bonded = [false; 4];
        let block = self.key(ax, ay);
        let binder = |k: usize| matches!(c[k], SYNAPSIN | SYNAPSIN_BOUND) && !unbind[k];
        if (0..4).any(binder) && c.iter().any(|&v| is_vesicle(v)) {
            for j in 0..4 {
                let (a, b) = (j, (j + 1) % 4);
                let pair = |s: usize, v: usize| {
                    binder(s)
                        && is_vesicle(c[v])
                        && !(c[s] == SYNAPSIN_BOUND && c[v] == VESICLE_BOUND)
                };
                let (s, v) = if pair(a, b) {
                    (a, b)
                } else if pair(b, a) {
                    (b, a)
                } else {
                    continue;
                };
                if ctx.uniform([block, draw(g, BIND + 16 * j as u64)]) < self.rates.p_bind {
                    bonded[s] = true;
                    bonded[v] = true;
                }
            }
        }
        // A vesicle in a block with active zone is docked there and stays.
        let docking = c.contains(&ACTIVE_ZONE);
        let movable: [bool; 4] = std::array::from_fn(|k| {
            !bonded[k]
                && match c[k] {
                    EMPTY | SYNAPSIN | SYNAPSIN_PHOSPHORYLATED => true,
                    VESICLE => !docking,
                    _ => false,
                }
        });
        if !movable[me] {
            return match own {
                SYNAPSIN_BOUND if unbind[me] => SYNAPSIN,
                SYNAPSIN | SYNAPSIN_BOUND => SYNAPSIN_BOUND,
                VESICLE => VESICLE_BOUND,
                VESICLE_BOUND => {
                    let held = bonded[me]
                        || (-1..=1)
                            .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
                            .any(|(dx, dy)| {
                                (dx, dy) != (0, 0)
                                    && content(n.at(dx, dy)) == SYNAPSIN_BOUND
                                    && !self.unbinds(ctx, ctx.x + dx, ctx.y + dy)
                            });
                    if held {
                        VESICLE_BOUND
                    } else {
                        VESICLE
                    }
                }
                FUSED => EMPTY,
                other => other,
            };
        }
        // If every movable cell holds what this one holds (empty space, mostly), a turn
        // leaves it as it is; a synapsin without affinity still draws its recovery below,
        // keyed by where it came from, so it takes the full path.
        if c[me] != SYNAPSIN_PHOSPHORYLATED && (0..4).all(|k| !movable[k] || c[k] == c[me]) {
            return c[me];
        }
        let free_vesicle = (0..4).any(|k| movable[k] && c[k] == VESICLE);
        let p_turn = if free_vesicle {
            self.rates.p_move_vesicle
        } else {
            self.rates.p_move_synapsin
        };
        let mut source = me;
        let turn = ctx.bits([block, draw(g, TURN)]);
        if unit(turn) < p_turn {
            let mut ring = [0; 4];
            let mut m = 0;
            for k in (0..4).filter(|&k| movable[k]) {
                ring[m] = k;
                m += 1;
            }
            let i = ring[..m].iter().position(|&k| k == me).unwrap_or(0);
            // The lowest bit is independent of the 53 that decided the turn.
            let clockwise = turn & 1 == 1;
            source = if clockwise {
                ring[(i + m - 1) % m]
            } else {
                ring[(i + 1) % m]
            };
        }
        let moved = c[source];
        let (sx, sy) = (ax + CORNERS[source].0, ay + CORNERS[source].1);
        if moved == SYNAPSIN_PHOSPHORYLATED
            && ctx.uniform([self.key(sx, sy), draw(g, RECOVER)]) < self.rates.p_recover
        {
            SYNAPSIN
        } else {
            moved
        }
    }
}

impl LocalRule for PntRule {
    fn neighbourhood(&self) -> Neighbourhood {
        Neighbourhood::moore(1).expect("radius 1 is valid")
    }

    fn state_count(&self) -> usize {
        STATES
    }

    fn local(&self, n: &Neighbours<'_>, ctx: &RuleCtx) -> (CellState, f64) {
        let own = content(n.own());
        if own >= MEMBRANE {
            return (n.own(), 1.0);
        }
        let new = if ctx.input.is_some() {
            self.action_potential(n, ctx, own)
        } else {
            self.block_step(n, ctx, own)
        };
        let phase = if (ctx.generation + 1) & 1 == 1 {
            PHASE
        } else {
            0
        };
        let s = if is_particle(new) { new | phase } else { new };
        (s, 1.0)
    }
}

/// Where the compartment and its particles are.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PntLayout {
    /// Compartment radius in cells (the membrane's outer edge); the circle is centred.
    pub radius: f64,
    /// Membrane cells along the bottom of the circle that are active zone.
    pub active_zone_cells: u32,
    pub vesicles: u32,
    pub synapsin: u32,
    /// Vesicles start within this distance (cells) of the active zone's centre, the
    /// reserve pool; synapsin anywhere inside.
    pub pool_radius: f64,
}

/// The initial grid: outside, membrane (two cells thick), active zone at the bottom (largest
/// y), and the particles placed on distinct empty cells inside, by keyed draws from `seed`.
/// Fails if they do not fit.
pub fn initial_grid(
    width: i32,
    height: i32,
    l: &PntLayout,
    seed: u64,
) -> Result<Vec<CellState>, String> {
    let (cx, cy) = (width as f64 / 2.0, height as f64 / 2.0);
    let mut g = vec![OUTSIDE; (width * height) as usize];
    let mut membrane = Vec::new();
    for y in 0..height {
        for x in 0..width {
            let d = ((x as f64 + 0.5 - cx).powi(2) + (y as f64 + 0.5 - cy).powi(2)).sqrt();
            let i = (y * width + x) as usize;
            if d < l.radius - 2.0 {
                g[i] = EMPTY;
            } else if d < l.radius {
                g[i] = MEMBRANE;
                membrane.push((x, y));
            }
        }
    }
    // The active zone: the membrane cells closest to the bottom of the circle.
    let bottom = (cx, cy + l.radius);
    membrane.sort_by(|a, b| {
        let da = (a.0 as f64 + 0.5 - bottom.0).powi(2) + (a.1 as f64 + 0.5 - bottom.1).powi(2);
        let db = (b.0 as f64 + 0.5 - bottom.0).powi(2) + (b.1 as f64 + 0.5 - bottom.1).powi(2);
        da.total_cmp(&db).then(a.cmp(b))
    });
    if l.active_zone_cells as usize > membrane.len() {
        return Err(format!(
            "{} active-zone cells, but the membrane has {}",
            l.active_zone_cells,
            membrane.len()
        ));
    }
    for &(x, y) in &membrane[..l.active_zone_cells as usize] {
        g[(y * width + x) as usize] = ACTIVE_ZONE;
    }
    let in_pool = |i: u32| {
        let (x, y) = (
            (i as i32 % width) as f64 + 0.5,
            (i as i32 / width) as f64 + 0.5,
        );
        (x - bottom.0).powi(2) + (y - bottom.1).powi(2) < l.pool_radius * l.pool_radius
    };
    let empty: Vec<u32> = (0..g.len() as u32)
        .filter(|&i| g[i as usize] == EMPTY)
        .collect();
    let mut pool: Vec<u32> = empty.iter().copied().filter(|&i| in_pool(i)).collect();
    place(&mut g, &mut pool, l.vesicles as usize, VESICLE, seed, 0)
        .map_err(|n| format!("{} vesicles do not fit in the pool's {n} cells", l.vesicles))?;
    let mut rest: Vec<u32> = empty
        .into_iter()
        .filter(|&i| g[i as usize] == EMPTY)
        .collect();
    place(&mut g, &mut rest, l.synapsin as usize, SYNAPSIN, seed, 1).map_err(|n| {
        format!(
            "{} synapsin do not fit in the compartment's {n} free cells",
            l.synapsin
        )
    })?;
    Ok(g)
}

/// Puts `s` on `want` of the `cells` chosen by a keyed Fisher-Yates shuffle; `Err(cells)` if
/// there are too few.
fn place(
    g: &mut [CellState],
    cells: &mut [u32],
    want: usize,
    s: CellState,
    seed: u64,
    stream: u64,
) -> Result<(), usize> {
    if want > cells.len() {
        return Err(cells.len());
    }
    for k in 0..want {
        let r = super::rule::keyed(seed, [0x706c_6163, stream, k as u64, 0]);
        let j = k + (r % (cells.len() - k) as u64) as usize;
        cells.swap(k, j);
    }
    for &i in &cells[..want] {
        g[i as usize] = s;
    }
    Ok(())
}

/// When action potentials arrive: the first at `first`, then every `interval`, `count` in
/// all (0: until the run ends). Times are whole generations.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApSchedule {
    pub first: u64,
    pub interval: u64,
    #[serde(default)]
    pub count: u64,
}

impl ApSchedule {
    /// The time of action potential `k` (from 0), if there is one.
    pub fn time_of(&self, k: u64) -> Option<u64> {
        let last = match (self.count, self.interval) {
            (0, 0) => 1,
            (0, _) => u64::MAX,
            (n, _) => n,
        };
        (k < last).then(|| self.first.saturating_add(k.saturating_mul(self.interval)))
    }

    /// Action potentials at or before `t`.
    pub fn count_by(&self, t: f64) -> u64 {
        if t < self.first as f64 {
            return 0;
        }
        let k = match (t as u64 - self.first).checked_div(self.interval) {
            Some(k) => k.saturating_add(1),
            None => 1,
        };
        match self.count {
            0 if self.interval == 0 => 1,
            0 => k,
            n => k.min(n),
        }
    }
}

/// The action-potential source: an atomic model that sends `Input(1)` to the cell space at
/// each action potential.
pub struct Action {
    schedule: ApSchedule,
    sent: u64,
}

impl Action {
    pub fn new(schedule: ApSchedule) -> Self {
        Action { schedule, sent: 0 }
    }

    fn next(&self) -> f64 {
        self.schedule
            .time_of(self.sent)
            .map_or(f64::INFINITY, |t| t as f64)
    }
}

impl crate::devs::Atomic<super::CellMsg> for Action {
    fn output_ports(&self) -> Vec<String> {
        vec!["out".into()]
    }
    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }
    fn next_event_time(&self, _last: crate::devs::Time) -> crate::devs::Time {
        crate::devs::Time::new(self.next()).unwrap_or(crate::devs::Time::INFINITY)
    }
    fn output(&self, _t: crate::devs::Time, out: &mut crate::devs::Outbox<super::CellMsg>) {
        out.send(0, super::CellMsg::Input(1));
    }
    fn internal(&mut self, _t: crate::devs::Time) {
        self.sent += 1;
    }
    fn external(
        &mut self,
        _t: crate::devs::Time,
        _e: f64,
        _bag: &crate::devs::Bag<super::CellMsg>,
    ) {
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn action_potential_times_and_counts_agree() {
        for s in [
            ApSchedule {
                first: 10,
                interval: 5,
                count: 3,
            },
            ApSchedule {
                first: 10,
                interval: 5,
                count: 0,
            },
            ApSchedule {
                first: 7,
                interval: 0,
                count: 1,
            },
        ] {
            for t in 0..60u64 {
                let by_times = (0..100)
                    .filter_map(|k| s.time_of(k))
                    .filter(|&x| x <= t)
                    .count();
                assert_eq!(s.count_by(t as f64), by_times as u64, "{s:?} t = {t}");
            }
        }
    }
}
