//! A time-stepped Brownian-dynamics baseline: Euler–Maruyama steps x' = x + √(2 D0 Δt) ξ for
//! hard spheres in a cubic periodic box, a move rejected when it would overlap any other
//! sphere (the method step-based particle simulators use). It is a baseline for the
//! work-precision reports, not part of the engine, so it keeps its own cell list.
//!
//! The rejection rule never lets an overlap in, but it also stops a particle that would
//! have slid past a neighbour, so the diffusion it gives near contact is too slow by an
//! amount that shrinks with the step: that is the error the `brownian` suite measures.

use glam::DVec3;
use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;

use crate::tps::rng::standard_normal3;

/// Hard spheres of one diameter under Brownian motion in a cubic periodic box.
pub struct BrownianBox {
    /// Box side.
    pub box_len: f64,
    /// Sphere diameter (the blocking distance).
    pub sigma: f64,
    /// Free diffusion coefficient.
    pub d0: f64,
    /// Unwrapped positions (for displacements).
    unwrapped: Vec<DVec3>,
    /// The same positions wrapped into [0, L)³ (for overlaps).
    wrapped: Vec<DVec3>,
    cells: CellList,
    rng: Xoshiro256PlusPlus,
    /// Moves tried and moves rejected.
    pub attempts: u64,
    pub rejections: u64,
    /// Simulated time.
    pub time: f64,
}

impl BrownianBox {
    /// Spheres of diameter `sigma` at `positions` (any image) in a periodic box of side
    /// `box_len`. Fails if two of them overlap.
    pub fn new(
        positions: &[DVec3],
        box_len: f64,
        sigma: f64,
        d0: f64,
        seed: u64,
    ) -> Result<BrownianBox, String> {
        if !(box_len > 0.0 && sigma > 0.0 && d0 > 0.0) {
            return Err(format!(
                "Brownian box needs positive side, diameter and D0 (got {box_len}, {sigma}, {d0})"
            ));
        }
        let wrapped: Vec<DVec3> = positions.iter().map(|&x| wrap(x, box_len)).collect();
        let cells = CellList::new(&wrapped, box_len, sigma);
        let b = BrownianBox {
            box_len,
            sigma,
            d0,
            unwrapped: positions.to_vec(),
            wrapped,
            cells,
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
            attempts: 0,
            rejections: 0,
            time: 0.0,
        };
        if let Some((i, j, d)) = b.closest_overlap() {
            return Err(format!(
                "spheres {i} and {j} overlap at start (distance {d}, diameter {sigma})"
            ));
        }
        Ok(b)
    }

    pub fn len(&self) -> usize {
        self.wrapped.len()
    }

    pub fn is_empty(&self) -> bool {
        self.wrapped.is_empty()
    }

    /// Unwrapped positions now.
    pub fn positions(&self) -> &[DVec3] {
        &self.unwrapped
    }

    /// One Euler–Maruyama sweep of length `dt`: each sphere in index order proposes
    /// x + √(2 D0 dt) ξ, which is taken unless it overlaps another sphere where that one
    /// stands now.
    pub fn step(&mut self, dt: f64) {
        let scale = (2.0 * self.d0 * dt).sqrt();
        for i in 0..self.wrapped.len() {
            let dx = standard_normal3(&mut self.rng) * scale;
            let y = wrap(self.wrapped[i] + dx, self.box_len);
            self.attempts += 1;
            if self.overlaps_any(i, y) {
                self.rejections += 1;
                continue;
            }
            self.cells.relocate(i, self.wrapped[i], y);
            self.wrapped[i] = y;
            self.unwrapped[i] += dx;
        }
        self.time += dt;
    }

    fn overlaps_any(&self, i: usize, y: DVec3) -> bool {
        let s2 = self.sigma * self.sigma;
        let mut hit = false;
        self.cells.for_near(y, |j| {
            if j != i && min_image(self.wrapped[j] - y, self.box_len).length_squared() < s2 {
                hit = true;
            }
            !hit
        });
        hit
    }

    /// The most overlapping pair, if any pair is closer than σ (all pairs checked).
    pub fn closest_overlap(&self) -> Option<(usize, usize, f64)> {
        let mut worst: Option<(usize, usize, f64)> = None;
        for i in 0..self.wrapped.len() {
            for j in i + 1..self.wrapped.len() {
                let d = min_image(self.wrapped[j] - self.wrapped[i], self.box_len).length();
                if d < self.sigma && worst.map_or(true, |w| d < w.2) {
                    worst = Some((i, j, d));
                }
            }
        }
        worst
    }
}

fn wrap(x: DVec3, l: f64) -> DVec3 {
    let w = |c: f64| {
        let r = c.rem_euclid(l);
        // rem_euclid may round up to l itself for tiny negative c.
        if r >= l {
            0.0
        } else {
            r
        }
    };
    DVec3::new(w(x.x), w(x.y), w(x.z))
}

fn min_image(d: DVec3, l: f64) -> DVec3 {
    d - (d / l).round() * l
}

/// A cell list over a cube, periodic (the Brownian box) or bounded (a compartment's
/// bounding cube, [`super::bd_pnt`]): cells at least the largest blocking distance wide, so
/// every sphere a proposal can touch is in its own cell or the 26 around it.
pub(crate) struct CellList {
    /// Cells per axis.
    n: usize,
    side: f64,
    /// Lower corner of the cube.
    origin: DVec3,
    periodic: bool,
    cells: Vec<Vec<u32>>,
}

impl CellList {
    fn new(wrapped: &[DVec3], box_len: f64, sigma: f64) -> CellList {
        let mut c = CellList::empty(DVec3::ZERO, box_len, sigma, wrapped.len(), true);
        for (i, &x) in wrapped.iter().enumerate() {
            c.insert(i, x);
        }
        c
    }

    /// An empty list over the cube [origin, origin + len)³ for about `n` spheres whose
    /// blocking distances are at most `reach`; positions outside the cube file into its
    /// border cells, which stays correct (only slower) for a bounded cube.
    pub(crate) fn empty(origin: DVec3, len: f64, reach: f64, n: usize, periodic: bool) -> CellList {
        // Fewer than three cells per axis would visit a cell twice; one cell then holds all.
        // Wider cells than σ are still correct; a few per sphere is enough.
        let cap = ((8 * n.max(1)) as f64).cbrt().ceil();
        let n = (len / reach).floor().min(cap).max(1.0) as usize;
        let n = if n < 3 { 1 } else { n };
        CellList {
            n,
            side: len / n as f64,
            origin,
            periodic,
            cells: vec![Vec::new(); n * n * n],
        }
    }

    fn coord(&self, x: f64) -> usize {
        // `as` saturates: a position below the cube files into cell 0.
        ((x / self.side) as usize).min(self.n - 1)
    }

    fn index(&self, x: DVec3) -> usize {
        let r = x - self.origin;
        (self.coord(r.z) * self.n + self.coord(r.y)) * self.n + self.coord(r.x)
    }

    /// Files sphere `i` at `x`.
    pub(crate) fn insert(&mut self, i: usize, x: DVec3) {
        let k = self.index(x);
        self.cells[k].push(i as u32);
    }

    /// Takes sphere `i`, filed at `x`, out.
    pub(crate) fn remove(&mut self, i: usize, x: DVec3) {
        let at = self.index(x);
        let cell = &mut self.cells[at];
        let k = cell
            .iter()
            .position(|&m| m as usize == i)
            .expect("a sphere is filed in the cell of its position");
        cell.swap_remove(k);
    }

    pub(crate) fn relocate(&mut self, i: usize, from: DVec3, to: DVec3) {
        if self.index(from) != self.index(to) {
            self.remove(i, from);
            self.insert(i, to);
        }
    }

    /// Calls `f` with every sphere in the cells around `x` until it returns false.
    pub(crate) fn for_near(&self, x: DVec3, mut f: impl FnMut(usize) -> bool) {
        if self.n == 1 {
            for &j in &self.cells[0] {
                if !f(j as usize) {
                    return;
                }
            }
            return;
        }
        let n = self.n as isize;
        let r = x - self.origin;
        let (cx, cy, cz) = (
            self.coord(r.x) as isize,
            self.coord(r.y) as isize,
            self.coord(r.z) as isize,
        );
        let axis = |c: isize| -> Option<usize> {
            if self.periodic {
                Some(c.rem_euclid(n) as usize)
            } else {
                (0..n).contains(&c).then_some(c as usize)
            }
        };
        for dz in -1..=1 {
            let Some(z) = axis(cz + dz) else { continue };
            for dy in -1..=1 {
                let Some(y) = axis(cy + dy) else { continue };
                for dx in -1..=1 {
                    let Some(xx) = axis(cx + dx) else { continue };
                    for &j in &self.cells[(z * self.n + y) * self.n + xx] {
                        if !f(j as usize) {
                            return;
                        }
                    }
                }
            }
        }
    }
}
