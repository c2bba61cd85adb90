//! The physics laws of the Tethered Particle System, each one pure function that every
//! caller (sequential and parallel paths, particles and walls alike) uses: when a pair
//! blocks, when a tether retracts, when a particle meets a wall, what impulse results, how
//! positions fold into a periodic box, and how a random impulse sets a new velocity.
//!
//! Conventions. For a pair (i, j): Δx = x_j − x_i, Δv = v_j − v_i, n = Δx / |Δx|. A
//! prediction is a duration from the instant at which Δx and Δv were evaluated; `None`
//! means never (on the present trajectories). The squared separation at a later time t is
//! the quadratic |Δx + Δv t|² − d² = a t² + 2 b t + c with a = |Δv|², b = Δx·Δv,
//! c = |Δx|² − d², so its discriminant is b² − a c (the factor 2 is kept inside b).

use glam::DVec3;

/// Coefficients (a, b, c) of |Δx + Δv t|² − d² = a t² + 2 b t + c.
fn separation_quadratic(dx: DVec3, dv: DVec3, d: f64) -> (f64, f64, f64) {
    (dv.length_squared(), dx.dot(dv), dx.length_squared() - d * d)
}

/// The discriminant b² − a c of [`separation_quadratic`] in Lagrange's form
/// |Δv|² d² − |Δx × Δv|², which does not cancel when the pair is far apart: there b² and
/// a |Δx|² are two large, nearly equal numbers, and a graze predicted from 10^4 contact
/// distances away lost all its digits.
fn discriminant(dx: DVec3, dv: DVec3, d: f64) -> f64 {
    dv.length_squared() * (d * d) - dx.cross(dv).length_squared()
}

/// Relative approach speeds a contact cannot resolve, as a multiple of ε |Δx| |Δv|: the
/// rounding of b = Δx·Δv (a three-term dot product) and of the impulse that set Δv is a few
/// ε |Δx| |Δv|, so below 8 ε |Δx| |Δv| the sign of b is noise.
const APPROACH_RESOLUTION: f64 = 8.0 * f64::EPSILON;

/// Whether a pair found in contact (c ≤ 0) has an approach b < 0 that rises above its own
/// rounding, `b_noise` being that rounding's scale (|Δx| |Δv| for plain blocking).
///
/// Why: an inelastic cluster in contact (a sphere between a wall and a neighbour, sliding)
/// collides at one instant without end. Each collision shrinks the normal approach by a
/// factor, but once it is down to the rounding of Δx·Δv the impulse law only flips its sign
/// at random, and a zero-time collision follows forever. A contact whose approach is below
/// that resolution is at rest along its normal as far as f64 can tell: no collision. The
/// overlap this can leave grows at most by 8 ε of the pair's relative path.
fn resolved_approach(b: f64, b_noise2: f64) -> bool {
    b < 0.0 && b * b > APPROACH_RESOLUTION * APPROACH_RESOLUTION * b_noise2
}

/// The inward-crossing law shared by blocking (a ≥ 0) and blocking with growing radii
/// (a may be negative): the earliest t ≥ 0 at which f(t) = a t² + 2 b t + c falls through
/// zero, where f > 0 means apart and f < 0 overlapping. `b_noise2` is the square of the
/// scale of b's rounding (see [`resolved_approach`]).
///
/// Cases, each chosen so that no overlap is ever skipped:
/// - c ≤ 0 and b < 0: in contact or overlapping (rounding) and the overlap deepens: collide
///   now (0), unless the approach is below b's rounding: then never (see
///   [`resolved_approach`]).
/// - c > 0 and b < 0: approaching. If b² − a c < 0 (possible only for a > 0) the pair
///   misses; otherwise the smaller root c / (−b + √(b² − a c)), which has no cancellation and
///   is also right for a ≤ 0 (it is then the only non-negative root) and for a = 0 (the
///   linear case, −c / 2b).
/// - b ≥ 0 and a ≥ 0: f grows from now on (convex, not falling): never.
/// - b ≥ 0 and a < 0 (growth outpaces the relative motion): f rises, peaks at t = b/|a| and
///   then falls for ever, so contact is certain: the larger root (b + √(b² − a c))/|a| (no
///   cancellation for b ≥ 0). Here c ≥ 0: an overlapping pair with a < 0 always has b < 0
///   (|Δx| < d and |Δv| < g give Δx·Δv < d g) and so collides now; the discriminant is
///   clamped at 0 only against rounding.
fn inward_root(a: f64, b: f64, c: f64, disc: f64, b_noise2: impl FnOnce() -> f64) -> Option<f64> {
    if b < 0.0 {
        if c <= 0.0 {
            return resolved_approach(b, b_noise2()).then_some(0.0);
        }
        if disc < 0.0 {
            return None;
        }
        return Some(c / (-b + disc.sqrt()));
    }
    if a < 0.0 {
        return Some((b + disc.max(0.0).sqrt()) / -a);
    }
    None
}

/// Blocking: when an approaching pair first reaches the inner (contact) distance `d`.
///
/// Needs b = Δx·Δv < 0 and b² − a c ≥ 0, and takes the cancellation-free root
/// t = c / (−b + √(b² − a c)). A pair found overlapping (c < 0, from rounding) that
/// approaches collides now (0.0); a receding pair (b ≥ 0) is never predicted, overlapping or
/// not, so that a collision response which leaves a rounding overlap does not trigger again.
/// This is the growth-free case of [`predict_blocking_growing`].
pub fn predict_blocking(dx: DVec3, dv: DVec3, d: f64) -> Option<f64> {
    let (a, b, c) = separation_quadratic(dx, dv, d);
    // |Δx|² |Δv|² = (c + d²) a, without a square root (only on the contact branch).
    inward_root(a, b, c, discriminant(dx, dv, d), || (c + d * d) * a)
}

/// Blocking when the contact distance grows (Lubachevsky–Stillinger compression): `d` is the
/// contact distance now and `g` its growth rate (the sum of both radii's rates), so contact
/// means |Δx + Δv t| = d + g t, i.e. a t² + 2 b t + c = 0 with a = |Δv|² − g²,
/// b = Δx·Δv − d g, c = |Δx|² − d².
///
/// Here a may be zero or negative (growth outruns the relative speed); then contact is
/// certain even for a pair moving apart, and the law returns the instant the separation
/// falls through zero. An overlapping pair (c < 0) collides now if its overlap deepens
/// (b < 0, always so when a < 0) and is left alone otherwise, since it then outruns the
/// growth for good. The cases are listed on the private `inward_root`; with g = 0 this is
/// exactly [`predict_blocking`].
pub fn predict_blocking_growing(dx: DVec3, dv: DVec3, d: f64, g: f64) -> Option<f64> {
    let (a, b, c) = separation_quadratic(dx, dv, d);
    if g == 0.0 {
        return predict_blocking(dx, dv, d);
    }
    let noise2 = || {
        let s = (dx.length_squared() * dv.length_squared()).sqrt() + d * g.abs();
        s * s
    };
    let (a, b) = (a - g * g, b - d * g);
    inward_root(a, b, c, b * b - a * c, noise2)
}

/// Blocking during a compression that stops: the contact distance `d` grows at `g` for
/// `left` more time and then stays at d + g·left. Before the stop this is
/// [`predict_blocking_growing`]; a pair that does not meet by then is predicted from its
/// state at the stop by [`predict_blocking`].
pub fn predict_blocking_compressing(
    dx: DVec3,
    dv: DVec3,
    d: f64,
    g: f64,
    left: f64,
) -> Option<f64> {
    match predict_blocking_growing(dx, dv, d, g) {
        Some(t) if t <= left => Some(t),
        _ => predict_blocking(dx + dv * left, dv, d + g * left).map(|t| t + left),
    }
}

/// A plane wall at `at` (its high side if `high`, i.e. the particle stays below it) against
/// a particle at `x` moving at `v` along the wall's axis, whose radius `r` grows at `rdot`
/// for `left` more time. The surface closes on the wall at v + ṙ (high) or ṙ − v (low), so
/// this is [`predict_plane`] at that closing velocity while the radius grows, and from the
/// stop at the particle's own.
pub fn predict_plane_growing(
    x: f64,
    v: f64,
    at: f64,
    high: bool,
    r: f64,
    rdot: f64,
    left: f64,
) -> Option<f64> {
    let plane = |x: f64, v: f64, r: f64| {
        let (lo, hi) = if high {
            (f64::NEG_INFINITY, at - r)
        } else {
            (at + r, f64::INFINITY)
        };
        predict_plane(x, v, lo, hi).map(|(t, _)| t)
    };
    let closing = if high { v + rdot } else { v - rdot };
    match plane(x, closing, r) {
        Some(t) if t <= left => Some(t),
        _ => plane(x + v * left, v, r + rdot * left).map(|t| t + left),
    }
}

/// Tethering: when a tethered pair, moving apart, reaches the outer distance `d_t` and the
/// tether retracts it.
///
/// - No relative motion (a = 0): the separation never changes: `None`.
/// - Found at or beyond d_t (c ≥ 0, from rounding) and separating (b ≥ 0): retract now
///   (0.0). b = 0 counts as separating: with c ≥ 0 the separation then grows like a t².
/// - Found at or beyond d_t but coming back inside (b < 0): this is the usual state right
///   after a retraction that left a rounding excess. Returning `None` would be unsound: no
///   event may ever re-predict a lone tethered pair, which would then fly apart. So the law
///   returns the later root (−b + √(b² − a c)) / a, where the pair next crosses d_t going
///   out; it is the same expression as the b ≤ 0 branch inside, so the prediction is
///   continuous across c = 0. If b² − a c < 0 the pair, truly beyond d_t, would pass by
///   without coming inside; the rounding-excess reading is then taken at its word and c is
///   treated as 0, giving −2b/a: the instant it is back at its present separation moving
///   out, where it retracts with a normal speed equal to its present one (not a zero-impulse
///   event that would repeat at one instant).
/// - Inside (c < 0): the later root exists since b² − a c > b². For b ≤ 0 it is
///   (−b + √(b² − a c)) / a; for b > 0 (separating, possibly nearly taut) the
///   cancellation-free −c / (b + √(b² − a c)).
pub fn predict_tethering(dx: DVec3, dv: DVec3, d_t: f64) -> Option<f64> {
    let (a, b, c) = separation_quadratic(dx, dv, d_t);
    if a == 0.0 {
        return None;
    }
    if c >= 0.0 && b >= 0.0 {
        return Some(0.0);
    }
    // b² − a c itself, not the Lagrange form: inside (c < 0) it is a sum of two terms ≥ 0,
    // exact to rounding, while a d² − |Δx × Δv|² cancels to noise at the tether's length.
    // There a pair moving out at a grazing 1e-16 of its speed was given the root −c/b
    // (32 time units) instead of ~1e-7, and left its sphere wall for good.
    let disc = b * b - a * c;
    if disc < 0.0 {
        // Only reachable for c > 0 and b < 0 (see above).
        return Some(-2.0 * b / a);
    }
    if b <= 0.0 {
        Some((-b + disc.sqrt()) / a)
    } else {
        Some(-c / (b + disc.sqrt()))
    }
}

/// A particle inside a spherical wall: when its centre, at `rel` from the sphere's centre
/// with velocity `v`, reaches `radius` (the wall radius already reduced by the particle's
/// radius). Staying inside a sphere is the same constraint as staying within a tether of
/// length `radius` from a fixed point, so this is [`predict_tethering`] with Δx = rel,
/// Δv = v, with all its rounding rules.
pub fn predict_sphere_inside(rel: DVec3, v: DVec3, radius: f64) -> Option<f64> {
    predict_tethering(rel, v, radius)
}

/// A particle outside a spherical obstacle: when its centre, at `rel` from the sphere's
/// centre with velocity `v`, reaches `radius` (the obstacle radius plus the particle's
/// radius). This is [`predict_blocking`] with Δx = rel, Δv = v.
pub fn predict_sphere_outside(rel: DVec3, v: DVec3, radius: f64) -> Option<f64> {
    predict_blocking(rel, v, radius)
}

/// Which of the two faces of a slab along one axis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    /// The face at the lower limit (outward normal along −axis).
    Low,
    /// The face at the upper limit (outward normal along +axis).
    High,
}

/// A face of an axis-aligned box: axis 0, 1 or 2 and which side.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct BoxFace {
    /// 0 = x, 1 = y, 2 = z.
    pub axis: usize,
    /// Lower or upper face.
    pub side: Side,
}

impl BoxFace {
    /// The unit normal pointing out of the box through this face.
    pub fn outward_normal(self) -> DVec3 {
        let mut n = DVec3::ZERO;
        n[self.axis] = match self.side {
            Side::Low => -1.0,
            Side::High => 1.0,
        };
        n
    }
}

/// A slab wall along one axis: when a centre at `x` moving at `v` along that axis reaches
/// `lo` or `hi` (limits already reduced by the particle's radius; either may be infinite for
/// an open side). Only the face it moves towards can be hit. Found at or past that face
/// (rounding) and moving out: now (0.0); past a face but moving back in: that face is left
/// alone. v = 0, or a face that is infinitely far or unreachable in finite f64 time: `None`.
pub fn predict_plane(x: f64, v: f64, lo: f64, hi: f64) -> Option<(f64, Side)> {
    let (gap, side) = if v > 0.0 {
        (hi - x, Side::High)
    } else if v < 0.0 {
        (lo - x, Side::Low)
    } else {
        return None;
    };
    let t = (gap / v).max(0.0);
    t.is_finite().then_some((t, side))
}

/// An axis-aligned box wall [lo, hi] (per axis, already reduced by the particle's radius):
/// the earliest face reached by a centre at `pos` moving at `vel`, by [`predict_plane`] on
/// each axis. On an exact tie (a corner) the lowest axis wins, so the choice never depends on
/// anything but the inputs; the other face is then found at time 0 after the response.
pub fn predict_box(pos: DVec3, vel: DVec3, lo: DVec3, hi: DVec3) -> Option<(f64, BoxFace)> {
    let mut best: Option<(f64, BoxFace)> = None;
    for axis in 0..3 {
        if let Some((t, side)) = predict_plane(pos[axis], vel[axis], lo[axis], hi[axis]) {
            if best.map_or(true, |(tb, _)| t < tb) {
                best = Some((t, BoxFace { axis, side }));
            }
        }
    }
    best
}

/// Unit normal from i to j of a pair at separation Δx = x_j − x_i (which must not be zero).
pub fn contact_normal(dx: DVec3) -> DVec3 {
    debug_assert!(
        dx.length_squared() > 0.0,
        "coincident centres have no normal"
    );
    dx / dx.length()
}

/// The contact point of spheres i (centre `xi`, radius `ri`) and j (at `xi + dx`, radius
/// `rj`): the point on the line of centres dividing it in the ratio ri : rj, i.e. where the
/// surfaces touch when |Δx| = ri + rj. Subvolumes use it so that each collision is scheduled
/// by exactly one of them.
pub fn contact_point(xi: DVec3, dx: DVec3, ri: f64, rj: f64) -> DVec3 {
    debug_assert!(ri + rj > 0.0, "two points have no contact point");
    xi + dx * (ri / (ri + rj))
}

/// The pair impulse J = (1 + e) μ (Δv·n) n with μ = 1 / (1/m_i + 1/m_j), to be applied as
/// Δp_i = +J, Δp_j = −J. It turns the normal relative velocity Δv·n into −e Δv·n and leaves
/// the tangential part alone. `n` is the unit normal (its sign does not matter: J is even in
/// n). An inverse mass of 0 is an immovable partner; both 0 is never predicted and gives 0.
///
/// The same law serves a retracting tether: at d_t the normal relative velocity is outward
/// (Δv·n > 0) and the impulse makes it −e times that, i.e. inward.
pub fn collision_impulse(n: DVec3, dv: DVec3, inv_mass_i: f64, inv_mass_j: f64, e: f64) -> DVec3 {
    collision_impulse_growing(n, dv, inv_mass_i, inv_mass_j, e, 0.0)
}

/// [`collision_impulse`] when the contact distance grows at `dd` (Lubachevsky–Stillinger):
/// the surfaces close at Δv·n − ḋ, and the impulse turns that into −e times itself, so the
/// pair leaves faster than the growth. Here `n` must point from i to j. With ḋ = 0 it is
/// the plain law, bit for bit; both take `n` as a unit vector up to its rounding.
pub fn collision_impulse_growing(
    n: DVec3,
    dv: DVec3,
    inv_mass_i: f64,
    inv_mass_j: f64,
    e: f64,
    dd: f64,
) -> DVec3 {
    let inv_mu = inv_mass_i + inv_mass_j;
    debug_assert!(inv_mu > 0.0, "two immovable particles never collide");
    if inv_mu <= 0.0 {
        return DVec3::ZERO;
    }
    // Divided by |n|², not taken as 1: a normal computed as Δx/|Δx| is a unit vector only
    // to rounding, and its |n|² − 1 is biased (near a coordinate axis, and on either side
    // of |Δx| = 1, a binade edge). With J ∝ n/|n|² the impulse reverses the normal
    // velocity exactly for the n it uses, so an elastic collision changes the energy by
    // the unbiased rounding of the velocity updates only. Measured on
    // scenes/stiff/taut_chains.toml before: +5.6e-18 of the energy per blocking collision
    // and −1.6e-18 per tether collision (z = 119 and −29), a drift growing linearly.
    n * ((1.0 + e) * (dv.dot(n) - dd) / (inv_mu * n.length_squared()))
}

/// Relative normal speed below which a retraction at a curved constraint (a taut tether,
/// the inside of a sphere wall) slides along it rather than meets it; see
/// [`sliding_retraction`].
pub const SLIDING_SPEED_RATIO: f64 = 1e-9;

/// Whether a retraction with normal speed `normal` (≥ 0, outwards) at relative speed
/// `speed` slides along its constraint. With restitution e < 1 every retraction of a pair
/// turning on a taut tether comes e times sooner than the one before (the chord back to
/// d_t takes 2 e u_n d_t / |Δv|²), so the pair collapses onto the constraint in finite
/// time; once sliding, the chords last ~1e-15 and time crawls. A run of sliding
/// retractions of one pair is that collapse, which only the TC model can stop.
pub fn sliding_retraction(normal: f64, speed: f64) -> bool {
    normal <= SLIDING_SPEED_RATIO * speed
}

/// The TC model (Luding & McNamara, 1998) against inelastic collapse: a collision whose
/// particles last collided `since` ago (the more recent of the two) is elastic if that is
/// less than `tc`, else it has the scene's restitution `e`. Collapse needs ever faster
/// collision sequences, so it cannot happen with collisions closer than t_c made elastic.
pub fn tc_restitution(e: f64, since: f64, tc: f64) -> f64 {
    if since < tc {
        1.0
    } else {
        e
    }
}

/// The velocity after an impulse `j` on a particle of inverse mass `inv_mass`: v + j/m.
pub fn apply_impulse(v: DVec3, inv_mass: f64, j: DVec3) -> DVec3 {
    v + j * inv_mass
}

/// The pair's velocities after the impulse `j` of [`collision_impulse`]: (v_i + J/m_i,
/// v_j − J/m_j).
pub fn apply_pair_impulse(
    vi: DVec3,
    vj: DVec3,
    inv_mass_i: f64,
    inv_mass_j: f64,
    j: DVec3,
) -> (DVec3, DVec3) {
    (
        apply_impulse(vi, inv_mass_i, j),
        apply_impulse(vj, inv_mass_j, -j),
    )
}

/// The impulse on a particle (velocity `v`, inverse mass `inv_mass`) from an immovable wall
/// with unit normal `n` (either sign): [`collision_impulse`] with the wall as partner j
/// (inverse mass 0, velocity 0, so Δv = −v). Apply it with [`apply_impulse`]; the normal
/// velocity becomes −e times itself.
pub fn wall_impulse(n: DVec3, v: DVec3, inv_mass: f64, e: f64) -> DVec3 {
    collision_impulse(n, -v, inv_mass, 0.0, e)
}

/// [`wall_impulse`] for a particle whose radius grows at `rdot`, with `n` the unit normal
/// from the particle towards the wall: the surface closes at v·n + ṙ and leaves at −e times
/// that.
pub fn wall_impulse_growing(n: DVec3, v: DVec3, inv_mass: f64, e: f64, rdot: f64) -> DVec3 {
    collision_impulse_growing(n, -v, inv_mass, 0.0, e, rdot)
}

/// Minimum image of a separation `d` in a box of edge lengths `box_len`: d − L round(d/L) on
/// each periodic axis, so each such component lies in [−L/2, L/2]. At exactly ±L/2 both
/// images are equally near and `round` (half away from zero) picks one deterministically.
pub fn minimum_image(d: DVec3, box_len: DVec3, periodic: [bool; 3]) -> DVec3 {
    let mut out = d;
    for k in 0..3 {
        if periodic[k] {
            out[k] = d[k] - box_len[k] * (d[k] / box_len[k]).round();
        }
    }
    out
}

/// Folds a position into the primary box [0, L) on each periodic axis, returning the folded
/// position and the image shift s with x = folded + s L (non-periodic axes: unchanged, s = 0).
/// Rounding can land a folded coordinate on L or just below 0; both are corrected so the
/// result is always in [0, L) (a value within rounding of L becomes exactly 0). Shifts
/// beyond the i32 range saturate.
pub fn wrap_position(x: DVec3, box_len: DVec3, periodic: [bool; 3]) -> (DVec3, [i32; 3]) {
    let mut out = x;
    let mut shift = [0_i32; 3];
    for k in 0..3 {
        if !periodic[k] {
            continue;
        }
        let l = box_len[k];
        // Inside the box the general steps give back (x, 0) bit for bit (x - 0·l = x, and
        // x/l rounding up to 1 is undone exactly: x - l is exact there, and so is its sum
        // with l); zero takes them because they turn -0 into +0.
        if x[k] > 0.0 && x[k] < l {
            continue;
        }
        let s = crate::devs::time::floor(x[k] / l);
        let mut y = x[k] - s * l;
        let mut s = s as i32;
        if y < 0.0 {
            y += l;
            s = s.saturating_sub(1);
        }
        // Also catches y + l rounding up to l just above; l - l is then an exact 0.
        if y >= l {
            y -= l;
            s = s.saturating_add(1);
        }
        out[k] = y;
        shift[k] = s;
    }
    (out, shift)
}

/// The random-impulse law: a particle of mass `mass` and velocity `v` hit by a random
/// impulse with memory `alpha` in a bath at `kt` gets v' = α v + √(1 − α²) √(kT/m) ξ, where
/// ξ is standard normal per axis (drawn by RI, which knows no velocities). α = 0 is a full
/// thermalisation; the Maxwell–Boltzmann distribution is invariant under this map.
pub fn random_impulse_velocity(v: DVec3, alpha: f64, kt: f64, mass: f64, xi: DVec3) -> DVec3 {
    debug_assert!((-1.0..=1.0).contains(&alpha), "alpha must lie in [-1, 1]");
    v * alpha + xi * ((1.0 - alpha * alpha).sqrt() * (kt / mass).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tps::rng::{keyed_rng, standard_normal3, uniform01, DrawKind};
    use rand_xoshiro::Xoshiro256PlusPlus;

    const EPS: f64 = f64::EPSILON;

    fn test_rng(tag: u64) -> Xoshiro256PlusPlus {
        keyed_rng(0x5eed, DrawKind::Custom(7), tag, 0, 0)
    }

    fn uniform_in(rng: &mut Xoshiro256PlusPlus, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * uniform01(rng)
    }

    /// Distance between the pair after time t on straight-line trajectories.
    fn separation_at(dx: DVec3, dv: DVec3, t: f64) -> f64 {
        (dx + dv * t).length()
    }

    #[test]
    fn blocking_time_puts_random_approaching_pairs_at_contact() {
        let mut rng = test_rng(1);
        let mut hits = 0;
        for _ in 0..20_000 {
            let d = uniform_in(&mut rng, 0.1, 3.0);
            let dir = standard_normal3(&mut rng).normalize();
            let dx = dir * (d * uniform_in(&mut rng, 1.0, 4.0));
            // Biased towards approach so that hits, misses and grazes all occur.
            let dv = (standard_normal3(&mut rng) - dir * uniform_in(&mut rng, 0.0, 2.0))
                * uniform_in(&mut rng, 0.01, 10.0);
            match predict_blocking(dx, dv, d) {
                Some(t) => {
                    hits += 1;
                    assert!(t >= 0.0);
                    let r = separation_at(dx, dv, t);
                    assert!(((r - d) / d).abs() < 1e-12, "r = {r}, d = {d}");
                    // It is the first contact: half-way there the pair was still apart.
                    assert!(t == 0.0 || separation_at(dx, dv, 0.5 * t) > d);
                }
                None => {
                    // A miss: the closest approach (at t* = −b/a if b < 0) stays outside d.
                    let b = dx.dot(dv);
                    let tstar = (-b / dv.length_squared()).max(0.0);
                    assert!(separation_at(dx, dv, tstar) >= d * (1.0 - 1e-12));
                }
            }
        }
        assert!(
            hits > 1000,
            "the sample must contain collisions, got {hits}"
        );
    }

    #[test]
    fn receding_pairs_never_block_even_when_overlapping() {
        let dx = DVec3::new(1.0, 0.2, 0.0);
        assert_eq!(predict_blocking(dx, DVec3::new(0.5, 0.0, 0.0), 1.0), None);
        assert_eq!(predict_blocking(dx, DVec3::new(0.5, 0.0, 0.0), 2.0), None);
        // Purely tangential (b = 0) is not approaching.
        assert_eq!(predict_blocking(dx, DVec3::new(-0.2, 1.0, 0.0), 2.0), None);
        assert_eq!(predict_blocking(dx, DVec3::ZERO, 2.0), None);
    }

    #[test]
    fn overlapping_approaching_pair_collides_now() {
        let dx = DVec3::new(1.0 - 1e-13, 0.0, 0.0);
        assert_eq!(
            predict_blocking(dx, DVec3::new(-1.0, 0.3, 0.0), 1.0),
            Some(0.0)
        );
        // Touching exactly (c = 0) and approaching is also now.
        let dx = DVec3::new(0.0, 2.0, 0.0);
        assert_eq!(
            predict_blocking(dx, DVec3::new(0.0, -1.0, 0.0), 2.0),
            Some(0.0)
        );
    }

    #[test]
    fn compression_stops_growing() {
        // At rest 3 apart, d = 1 growing at 0.5: contact at t = 4 if the growth lasts.
        let dx = DVec3::new(3.0, 0.0, 0.0);
        assert_eq!(
            predict_blocking_compressing(dx, DVec3::ZERO, 1.0, 0.5, 10.0),
            Some(4.0)
        );
        // If it stops at t = 2 (d = 2), a pair at rest never meets.
        assert_eq!(
            predict_blocking_compressing(dx, DVec3::ZERO, 1.0, 0.5, 2.0),
            None
        );
        let t = predict_blocking_compressing(dx, DVec3::new(-0.25, 0.0, 0.0), 1.0, 0.5, 2.0);
        // Growing: 3 − 0.25 t = 1 + 0.5 t at t = 2.67 > 2; at the stop 2.5 apart, d = 2,
        // closing at 0.25: 2 more.
        assert_eq!(t, Some(4.0));
        // Plane walls: radius 1 growing at 0.5, centre at rest at 5 between walls 0 and 10.
        for high in [true, false] {
            let at = if high { 10.0 } else { 0.0 };
            assert_eq!(
                predict_plane_growing(5.0, 0.0, at, high, 1.0, 0.5, 100.0),
                Some(8.0)
            );
            assert_eq!(
                predict_plane_growing(5.0, 0.0, at, high, 1.0, 0.5, 2.0),
                None
            );
        }
        // Moving to the high wall at 1: growing, 5 + 1.5 t = 9 at t = 2.67 > 2; at the
        // stop at 7 with radius 2: 1 more.
        assert_eq!(
            predict_plane_growing(5.0, 1.0, 10.0, true, 1.0, 0.5, 2.0),
            Some(3.0)
        );
        // Moving away from the low wall faster than it grows: never.
        assert_eq!(
            predict_plane_growing(5.0, 1.0, 0.0, false, 1.0, 0.5, 100.0),
            None
        );
    }

    #[test]
    fn growing_impulse_reverses_the_surface_velocity() {
        let mut rng = test_rng(12);
        for _ in 0..1000 {
            let n = standard_normal3(&mut rng).normalize();
            let dv = standard_normal3(&mut rng);
            let (ii, ij) = (
                uniform_in(&mut rng, 0.1, 2.0),
                uniform_in(&mut rng, 0.1, 2.0),
            );
            let e = uniform_in(&mut rng, 0.0, 1.0);
            let dd = uniform_in(&mut rng, 0.0, 0.5);
            let j = collision_impulse_growing(n, dv, ii, ij, e, dd);
            let (vi, vj) = apply_pair_impulse(DVec3::ZERO, dv, ii, ij, j);
            let after = (vj - vi).dot(n) - dd;
            assert!((after + e * (dv.dot(n) - dd)).abs() < 1e-13, "{after}");
            // Without growth, the plain law bit for bit.
            assert_eq!(
                collision_impulse_growing(n, dv, ii, ij, e, 0.0),
                collision_impulse(n, dv, ii, ij, e)
            );
            // A wall: the surface leaves at −e times its closing speed.
            let rdot = dd;
            let v = standard_normal3(&mut rng);
            let jw = wall_impulse_growing(n, v, ii, e, rdot);
            let v2 = apply_impulse(v, ii, jw);
            assert!((v2.dot(n) + rdot + e * (v.dot(n) + rdot)).abs() < 1e-13);
        }
    }

    #[test]
    fn contact_with_an_approach_below_rounding_does_not_collide() {
        // In contact, sliding at unit speed, approaching at 1e-17 (below 8 ε |Δx| |Δv| =
        // 1.8e-15): the sign of Δx·Δv is noise there, so no collision, touching or
        // overlapping by rounding. At 1e-13 the approach is resolved: collide now.
        for dx in [DVec3::new(1.0, 0.0, 0.0), DVec3::new(1.0 - 1e-15, 0.0, 0.0)] {
            assert_eq!(
                predict_blocking(dx, DVec3::new(-1e-17, 1.0, 0.0), 1.0),
                None
            );
            assert_eq!(
                predict_blocking(dx, DVec3::new(-1e-13, 1.0, 0.0), 1.0),
                Some(0.0)
            );
            assert_eq!(
                predict_blocking_growing(dx, DVec3::new(1e-13, 1.0, 0.0), 1.0, 1e-12),
                Some(0.0),
                "growth makes a sliding contact approach"
            );
        }
        // Apart, the unresolved approach does not matter: the pair misses (disc < 0).
        let dx = DVec3::new(1.0 + 1e-12, 0.0, 0.0);
        assert_eq!(
            predict_blocking(dx, DVec3::new(-1e-17, 1.0, 0.0), 1.0),
            None
        );
    }

    #[test]
    fn grazing_pairs() {
        // Moving along −x with impact parameter exactly d: disc = 0, contact at t = 3.
        let dv = DVec3::new(-1.0, 0.0, 0.0);
        assert_eq!(
            predict_blocking(DVec3::new(3.0, 1.0, 0.0), dv, 1.0),
            Some(3.0)
        );
        // Impact parameter a hair larger: a miss.
        assert_eq!(
            predict_blocking(DVec3::new(3.0, 1.0 + 1e-9, 0.0), dv, 1.0),
            None
        );
        // A hair smaller: a hit, within √(2·1e-9) of the grazing time, landing on d.
        let dx = DVec3::new(3.0, 1.0 - 1e-9, 0.0);
        let t = predict_blocking(dx, dv, 1.0).unwrap();
        assert!(t < 3.0 && 3.0 - t < 5e-5, "t = {t}");
        assert!((separation_at(dx, dv, t) - 1.0).abs() < 4.0 * EPS);
    }

    /// The smaller root of a t² + 2 b t + c (b < 0, 0 < q = ac/b² ≪ 1) from the series
    /// t = (c/|b|) (1/2 + q/8 + q²/16 + 5q³/128 + …), independent of either closed form.
    fn series_root(a: f64, b: f64, c: f64) -> f64 {
        let q = a * c / (b * b);
        assert!(q < 1e-6);
        c / b.abs() * (0.5 + q / 8.0 + q * q / 16.0 + 5.0 * q * q * q / 128.0)
    }

    #[test]
    fn cancellation_free_root_beats_the_naive_one_near_contact() {
        // Huge |Δx| ≈ 5.2e6 at contact distance 5·2^20, only 1/16 beyond it: c is tiny next
        // to |Δx|². All inputs are dyadic with few bits, so a, b, c below are exact and
        // the only rounding is in the root formula itself.
        let s = (1u64 << 20) as f64;
        let cases = [
            (DVec3::new(3.0, 4.0 + 2f64.powi(-20), 0.0), 5.0),
            (DVec3::new(3.0 * s, 4.0 * s + 0.0625, 0.0), 5.0 * s),
        ];
        let dv = DVec3::new(-1.0, -1.0, 0.0);
        for (dx, d) in cases {
            let (a, b, c) = separation_quadratic(dx, dv, d);
            let reference = series_root(a, b, c);
            let stable = predict_blocking(dx, dv, d).unwrap();
            let naive = (-b - (b * b - a * c).sqrt()) / a;
            let err_stable = ((stable - reference) / reference).abs();
            let err_naive = ((naive - reference) / reference).abs();
            assert!(err_stable < 4.0 * EPS, "stable error {err_stable:e}");
            assert!(
                err_naive > 100.0 * err_stable.max(EPS),
                "the naive root should lose digits here: {err_naive:e}"
            );
        }
    }

    #[test]
    fn growing_radii_contact_at_the_grown_distance() {
        let mut rng = test_rng(2);
        let mut receding_hits = 0;
        for _ in 0..20_000 {
            let d = uniform_in(&mut rng, 0.5, 2.0);
            let g = uniform_in(&mut rng, 0.0, 2.0);
            let dx = standard_normal3(&mut rng).normalize() * (d * uniform_in(&mut rng, 1.0, 3.0));
            let dv = standard_normal3(&mut rng) * uniform_in(&mut rng, 0.1, 2.0);
            let Some(t) = predict_blocking_growing(dx, dv, d, g) else {
                // Never: then the relative speed beats growth (a ≥ 0) and the pair does not
                // approach faster than the contact distance grows.
                assert!(dv.length_squared() >= g * g);
                continue;
            };
            if dx.dot(dv) >= 0.0 {
                receding_hits += 1;
            }
            let r = separation_at(dx, dv, t);
            let reach = d + g * t;
            assert!(
                ((r - reach) / reach).abs() < 1e-11,
                "r = {r}, reach = {reach}"
            );
            assert!(t == 0.0 || separation_at(dx, dv, 0.5 * t) > d + g * 0.5 * t);
        }
        assert!(receding_hits > 100, "growth must catch receding pairs too");
    }

    #[test]
    fn growing_radii_cases() {
        let dx = DVec3::new(2.0, 0.0, 0.0);
        // At rest, d = 1 growing at g = 0.5: contact when 1 + 0.5 t = 2.
        assert_eq!(
            predict_blocking_growing(dx, DVec3::ZERO, 1.0, 0.5),
            Some(2.0)
        );
        // a = 0 exactly (|Δv| = g): the linear case. Closing at 0.5: separation 2 − 0.5 t
        // meets reach 1 + 0.5 t at t = 1. Opening at 0.5: separation 2 + 0.5 t, reach
        // 1 + 0.5 t: never.
        let t = predict_blocking_growing(dx, DVec3::new(-0.5, 0.0, 0.0), 1.0, 0.5).unwrap();
        assert!((t - 1.0).abs() < 2.0 * EPS);
        assert_eq!(
            predict_blocking_growing(dx, DVec3::new(0.5, 0.0, 0.0), 1.0, 0.5),
            None
        );
        // Overlapping and the overlap deepens (b − d g < 0): now.
        let t = predict_blocking_growing(DVec3::new(0.9, 0.0, 0.0), DVec3::ZERO, 1.0, 0.1);
        assert_eq!(t, Some(0.0));
        // Overlapping, slower than the growth (a < 0): always deepening, so now.
        let mut rng = test_rng(10);
        for _ in 0..1000 {
            let d = uniform_in(&mut rng, 0.5, 2.0);
            let g = uniform_in(&mut rng, 0.1, 1.0);
            let dx = standard_normal3(&mut rng).normalize() * (d * uniform01(&mut rng));
            let dv = standard_normal3(&mut rng).normalize() * (g * uniform01(&mut rng));
            assert_eq!(predict_blocking_growing(dx, dv, d, g), Some(0.0));
        }
        // Overlapping, receding faster than the growth: left alone.
        let t = predict_blocking_growing(
            DVec3::new(0.9, 0.0, 0.0),
            DVec3::new(0.5, 0.0, 0.0),
            1.0,
            0.1,
        );
        assert_eq!(t, None);
        // g = 0 is exactly the plain blocking law.
        let mut rng = test_rng(3);
        for _ in 0..1000 {
            let dx = standard_normal3(&mut rng) * 3.0;
            let dv = standard_normal3(&mut rng);
            assert_eq!(
                predict_blocking_growing(dx, dv, 1.0, 0.0),
                predict_blocking(dx, dv, 1.0)
            );
        }
    }

    #[test]
    fn tether_root_lands_at_outer_distance_inside() {
        let mut rng = test_rng(4);
        let (mut inward, mut outward) = (0, 0);
        for _ in 0..20_000 {
            let d_t = uniform_in(&mut rng, 0.5, 3.0);
            let dx =
                standard_normal3(&mut rng).normalize() * (d_t * uniform_in(&mut rng, 0.0, 1.0));
            let dv = standard_normal3(&mut rng) * uniform_in(&mut rng, 0.01, 10.0);
            let t =
                predict_tethering(dx, dv, d_t).expect("a moving pair inside always reaches d_t");
            if dx.dot(dv) <= 0.0 {
                inward += 1;
            } else {
                outward += 1;
            }
            assert!(t > 0.0);
            let r = separation_at(dx, dv, t);
            assert!(((r - d_t) / d_t).abs() < 1e-12, "r = {r}, d_t = {d_t}");
            // Separating there, and it is the later root: inside shortly before.
            assert!((dx + dv * t).dot(dv) > 0.0);
            assert!(separation_at(dx, dv, 0.99 * t) < d_t);
        }
        assert!(inward > 1000 && outward > 1000);
    }

    #[test]
    fn nearly_taut_separating_tether() {
        // c ≈ −1e-12: a separating pair a hair inside d_t retracts after ≈ −c / 2b.
        let mut rng = test_rng(5);
        for _ in 0..1000 {
            let d_t = uniform_in(&mut rng, 0.5, 2.0);
            let dir = standard_normal3(&mut rng).normalize();
            let dx = dir * (d_t * d_t - 1e-12).sqrt();
            let mut dv = standard_normal3(&mut rng);
            if dv.dot(dx) < 0.0 {
                dv = -dv;
            }
            let (a, b, c) = separation_quadratic(dx, dv, d_t);
            if c >= 0.0 || b < 1e-3 {
                continue; // rounding put it outside, or too tangential for the estimate
            }
            let t = predict_tethering(dx, dv, d_t).unwrap();
            assert!(t > 0.0);
            // First-order theory: t ≈ −c/(2b), up to a relative O(a|c|/b²).
            let linear = -c / (2.0 * b);
            assert!(((t - linear) / linear).abs() < 1e-6 + 2.0 * a * c.abs() / (b * b));
            let r = separation_at(dx, dv, t);
            assert!((r - d_t).abs() < 4.0 * EPS * d_t, "r − d_t = {:e}", r - d_t);
        }
    }

    #[test]
    fn grazing_tether_a_hair_inside_retracts_at_once() {
        // Tangential motion a hair inside d_t, moving out at ~1e-16 of the speed: the
        // separation reaches d_t after ≈ √(−c/a), whatever the sign of the tiny b. The
        // Lagrange form of the discriminant cancelled to 0 here and gave −c/b = 32
        // (a particle on a sphere wall then left its compartment).
        let mut rng = test_rng(11);
        let mut checked = 0;
        for _ in 0..1000 {
            let d_t = uniform_in(&mut rng, 0.5, 8.0);
            let dir = standard_normal3(&mut rng).normalize();
            let dx = dir * d_t * (1.0 - 4.0 * EPS);
            let g = standard_normal3(&mut rng);
            let tangent = (g - dir * g.dot(dir)).normalize() * uniform_in(&mut rng, 0.1, 3.0);
            let dv = tangent + dir * (tangent.length() * 1e-16);
            let (a, b, c) = separation_quadratic(dx, dv, d_t);
            if c >= 0.0 || b <= 0.0 {
                continue;
            }
            let t = predict_tethering(dx, dv, d_t).unwrap();
            let graze = (-c / a).sqrt();
            assert!(
                t > 0.0 && t <= 1.01 * graze,
                "t = {t:e}, √(−c/a) = {graze:e}"
            );
            checked += 1;
        }
        assert!(checked > 100, "{checked}");
    }

    #[test]
    fn tether_found_beyond_outer_distance() {
        let d_t = 1.0;
        let beyond = DVec3::new(1.0 + 1e-12, 0.0, 0.0);
        // Separating (or tangential) beyond d_t: retract now.
        assert_eq!(
            predict_tethering(beyond, DVec3::new(1.0, 0.0, 0.0), d_t),
            Some(0.0)
        );
        assert_eq!(
            predict_tethering(beyond, DVec3::new(0.0, 1.0, 0.0), d_t),
            Some(0.0)
        );
        // At rest: the separation never changes.
        assert_eq!(predict_tethering(beyond, DVec3::ZERO, d_t), None);
        // Coming back in radially at unit speed: the pair crosses d_t inwards, passes
        // through zero separation and reaches d_t on the other side, |x − t| = d_t at the
        // later root t = x + d_t.
        let t = predict_tethering(beyond, DVec3::new(-1.0, 0.0, 0.0), d_t).unwrap();
        assert!((t - (beyond.x + d_t)).abs() < 4.0 * EPS, "t = {t}");
        // Beyond and passing by without coming in (disc < 0): back at its present
        // separation moving out at t = −2b/a.
        let far = DVec3::new(1.1, 0.0, 0.0);
        let dv = DVec3::new(-0.01, 1.0, 0.0);
        let t = predict_tethering(far, dv, d_t).unwrap();
        assert!((separation_at(far, dv, t) - 1.1).abs() < 1e-12);
        assert!((far + dv * t).dot(dv) > 0.0);
    }

    #[test]
    fn sphere_walls() {
        // Inside a sphere of (reduced) radius 2 from the centre, moving along +x at 0.5.
        let t = predict_sphere_inside(DVec3::ZERO, DVec3::new(0.5, 0.0, 0.0), 2.0);
        assert_eq!(t, Some(4.0));
        // Outside an obstacle of (enlarged) radius 1, approaching from x = 3 at unit speed.
        let t = predict_sphere_outside(DVec3::new(3.0, 0.0, 0.0), DVec3::new(-1.0, 0.0, 0.0), 1.0);
        assert_eq!(t, Some(2.0));
        assert_eq!(
            predict_sphere_outside(DVec3::new(3.0, 0.0, 0.0), DVec3::new(1.0, 0.0, 0.0), 1.0),
            None
        );
    }

    #[test]
    fn box_walls() {
        let lo = DVec3::splat(0.0);
        let hi = DVec3::new(10.0, 4.0, f64::INFINITY);
        // Reaches y = 4 at t = 2 before x = 10 at t = 9.
        let (t, face) =
            predict_box(DVec3::new(1.0, 2.0, 5.0), DVec3::new(1.0, 1.0, 3.0), lo, hi).unwrap();
        assert_eq!(t, 2.0);
        assert_eq!(
            face,
            BoxFace {
                axis: 1,
                side: Side::High
            }
        );
        assert_eq!(face.outward_normal(), DVec3::new(0.0, 1.0, 0.0));
        // The open +z side is never hit; the low x face at t = 0.5.
        let (t, face) = predict_box(
            DVec3::new(1.0, 2.0, 5.0),
            DVec3::new(-2.0, 0.0, 3.0),
            lo,
            hi,
        )
        .unwrap();
        assert_eq!(
            (t, face),
            (
                0.5,
                BoxFace {
                    axis: 0,
                    side: Side::Low
                }
            )
        );
        assert_eq!(face.outward_normal(), DVec3::new(-1.0, 0.0, 0.0));
        // Past a face (rounding) and moving out: now; moving back in: not that face.
        assert_eq!(
            predict_plane(-1e-15, -1.0, 0.0, 1.0),
            Some((0.0, Side::Low))
        );
        assert_eq!(
            predict_plane(-1e-15, 1.0, 0.0, 1.0),
            Some((1.0 + 1e-15, Side::High))
        );
        assert_eq!(predict_plane(0.5, 0.0, 0.0, 1.0), None);
        assert_eq!(predict_plane(0.5, 1.0, 0.0, f64::INFINITY), None);
        // A corner at one instant: the lower axis wins.
        let (t, face) = predict_box(
            DVec3::splat(1.0),
            DVec3::new(1.0, 1.0, 0.0),
            lo,
            DVec3::splat(2.0),
        )
        .unwrap();
        assert_eq!((t, face.axis), (1.0, 0));
        assert_eq!(predict_box(DVec3::splat(1.0), DVec3::ZERO, lo, hi), None);
    }

    #[test]
    fn contact_point_divides_in_ratio_of_radii() {
        let xi = DVec3::new(1.0, 1.0, 1.0);
        let dx = DVec3::new(3.0, 0.0, 0.0);
        let p = contact_point(xi, dx, 1.0, 2.0);
        assert!((p - DVec3::new(2.0, 1.0, 1.0)).length() < 4.0 * EPS);
        assert_eq!(
            contact_normal(DVec3::new(0.0, 0.0, -2.0)),
            DVec3::new(0.0, 0.0, -1.0)
        );
    }

    fn momentum(m_i: f64, vi: DVec3, m_j: f64, vj: DVec3) -> DVec3 {
        vi * m_i + vj * m_j
    }

    fn energy(m_i: f64, vi: DVec3, m_j: f64, vj: DVec3) -> f64 {
        0.5 * (m_i * vi.length_squared() + m_j * vj.length_squared())
    }

    #[test]
    fn impulse_conserves_momentum_and_reverses_normal_velocity() {
        let mut rng = test_rng(6);
        for k in 0..5000 {
            // Mass ratios up to 10^4 either way.
            let m_i = 10f64.powf(uniform_in(&mut rng, -2.0, 2.0));
            let m_j = 10f64.powf(uniform_in(&mut rng, -2.0, 2.0));
            let e = if k % 2 == 0 {
                1.0
            } else {
                uniform_in(&mut rng, 0.0, 1.0)
            };
            let n = standard_normal3(&mut rng).normalize();
            let vi = standard_normal3(&mut rng);
            let vj = standard_normal3(&mut rng);
            let dv = vj - vi;
            let j = collision_impulse(n, dv, 1.0 / m_i, 1.0 / m_j, e);
            let (vi2, vj2) = apply_pair_impulse(vi, vj, 1.0 / m_i, 1.0 / m_j, j);

            let p0 = momentum(m_i, vi, m_j, vj);
            let p1 = momentum(m_i, vi2, m_j, vj2);
            let scale = m_i * vi.length() + m_j * vj.length();
            assert!(
                (p1 - p0).length() < 1e-14 * scale,
                "momentum drift {:e}",
                (p1 - p0).length() / scale
            );

            let dv2 = vj2 - vi2;
            let vn = dv.dot(n);
            assert!((dv2.dot(n) + e * vn).abs() < 1e-13 * dv.length().max(1.0));
            // Tangential relative velocity untouched.
            let tang = |w: DVec3| w - n * w.dot(n);
            assert!((tang(dv2) - tang(dv)).length() < 1e-13 * dv.length().max(1.0));

            let e0 = energy(m_i, vi, m_j, vj);
            let e1 = energy(m_i, vi2, m_j, vj2);
            if e == 1.0 {
                assert!(
                    ((e1 - e0) / e0).abs() < 1e-12,
                    "energy drift {:e}",
                    (e1 - e0) / e0
                );
            } else {
                // Loss is (1 − e²) μ (Δv·n)² / 2.
                let mu = 1.0 / (1.0 / m_i + 1.0 / m_j);
                let loss = 0.5 * (1.0 - e * e) * mu * vn * vn;
                assert!((e0 - e1 - loss).abs() < 1e-12 * e0);
            }
        }
    }

    #[test]
    fn impulse_with_an_immovable_partner_and_walls() {
        let n = DVec3::new(1.0, 0.0, 0.0);
        let vi = DVec3::new(2.0, 1.0, 0.0); // i moves towards j at +x
        let vj = DVec3::ZERO;
        let j = collision_impulse(n, vj - vi, 0.5, 0.0, 1.0);
        let (vi2, vj2) = apply_pair_impulse(vi, vj, 0.5, 0.0, j);
        assert_eq!(vj2, vj, "an immovable partner never moves");
        assert_eq!(vi2, DVec3::new(-2.0, 1.0, 0.0));
        // A wall, either sign of normal, e = 0.5: normal velocity −e times itself.
        for n in [n, -n] {
            let jw = wall_impulse(n, vi, 0.5, 0.5);
            assert_eq!(apply_impulse(vi, 0.5, jw), DVec3::new(-1.0, 1.0, 0.0));
        }
    }

    #[test]
    fn tether_impulse_turns_separation_into_approach() {
        let n = DVec3::new(0.0, 1.0, 0.0);
        let (vi, vj) = (DVec3::new(0.0, -1.0, 0.3), DVec3::new(0.0, 2.0, 0.0));
        let j = collision_impulse(n, vj - vi, 1.0, 0.25, 1.0);
        let (vi2, vj2) = apply_pair_impulse(vi, vj, 1.0, 0.25, j);
        assert!((vj - vi).dot(n) > 0.0);
        assert!(((vj2 - vi2).dot(n) + 3.0).abs() < 4.0 * EPS);
    }

    #[test]
    fn minimum_image_and_wrap_round_trip() {
        let l = DVec3::new(10.0, 7.5, 3.0);
        let periodic = [true, true, false];
        let mut rng = test_rng(8);
        for _ in 0..10_000 {
            let x = standard_normal3(&mut rng) * 40.0;
            let (w, s) = wrap_position(x, l, periodic);
            for k in 0..2 {
                assert!((0.0..l[k]).contains(&w[k]), "axis {k}: {}", w[k]);
                let back = w[k] + f64::from(s[k]) * l[k];
                assert!((back - x[k]).abs() < 1e-13 * (1.0 + x[k].abs()));
            }
            assert_eq!((w.z, s[2]), (x.z, 0), "non-periodic axes are untouched");

            // Minimum image of a separation: within half a box on periodic axes, and the
            // same whether taken of raw or of wrapped positions.
            let y = standard_normal3(&mut rng) * 40.0;
            let (wy, _) = wrap_position(y, l, periodic);
            let d1 = minimum_image(y - x, l, periodic);
            let d2 = minimum_image(wy - w, l, periodic);
            for k in 0..2 {
                assert!(d1[k].abs() <= 0.5 * l[k] * (1.0 + 1e-15));
                let diff = (d1[k] - d2[k]).abs();
                // Equal, or the two images of a separation lying on ±L/2.
                assert!(diff < 1e-12 || (diff - l[k]).abs() < 1e-12);
            }
            assert_eq!(d1.z, y.z - x.z);
        }
        // Rounding edge cases stay inside [0, L).
        let (w, s) = wrap_position(DVec3::new(-1e-17, 0.0, 0.0), l, periodic);
        assert!((0.0..10.0).contains(&w.x) && s[0] <= 0);
        let (w, s) = wrap_position(DVec3::new(30.0 - 4e-15, 0.0, 0.0), l, periodic);
        assert!((0.0..10.0).contains(&w.x) && (s[0] == 2 || s[0] == 3));
    }

    #[test]
    fn random_impulse_velocity_matches_ornstein_uhlenbeck_moments() {
        let (alpha, kt, m) = (0.6, 2.0, 0.5);
        let v = DVec3::new(1.0, -3.0, 0.5);
        let n = 200_000;
        let mut rng = test_rng(9);
        let (mut sum, mut sum2) = (DVec3::ZERO, DVec3::ZERO);
        for _ in 0..n {
            let w = random_impulse_velocity(v, alpha, kt, m, standard_normal3(&mut rng));
            sum += w;
            sum2 += w * w;
        }
        let nf = n as f64;
        let mean = sum / nf;
        let var = sum2 / nf - mean * mean;
        // Theory: mean α v, variance (1 − α²) kT/m per axis. The sample mean has standard
        // error σ/√n and the sample variance σ²√(2/n) for a normal; 5 standard errors keep
        // a correct code failing with probability < 1e-6 per check (and the seed is fixed).
        let sigma2 = (1.0 - alpha * alpha) * kt / m;
        for k in 0..3 {
            assert!((mean[k] - alpha * v[k]).abs() < 5.0 * (sigma2 / nf).sqrt());
            assert!((var[k] - sigma2).abs() < 5.0 * sigma2 * (2.0 / nf).sqrt());
        }
    }
}

/// Loading (TPS thesis): the common velocity of a loaded group, Σ m v / Σ m over its
/// members given as (inverse mass, velocity). A group holding an immovable member
/// (inverse mass 0) is held still by it.
pub fn group_velocity(members: &[(f64, DVec3)]) -> DVec3 {
    let mut p = DVec3::ZERO;
    let mut m = 0.0;
    for &(inv, v) in members {
        if inv == 0.0 {
            return DVec3::ZERO;
        }
        p += v / inv;
        m += 1.0 / inv;
    }
    if m > 0.0 {
        p / m
    } else {
        DVec3::ZERO
    }
}

#[cfg(test)]
mod loading_tests {
    use super::*;

    #[test]
    fn group_velocity_conserves_momentum_and_an_anchor_holds_the_group() {
        let members = [
            (2.0, DVec3::new(1.0, 0.0, 0.0)),
            (0.1, DVec3::new(0.0, -1.0, 0.5)),
            (1.0, DVec3::new(3.0, 2.0, 1.0)),
        ];
        let v = group_velocity(&members);
        let before: DVec3 = members.iter().map(|&(inv, u)| u / inv).sum();
        let total_mass: f64 = members.iter().map(|&(inv, _)| 1.0 / inv).sum();
        assert!((v * total_mass - before).length() < 1e-12);
        assert_eq!(
            group_velocity(&[(0.0, DVec3::ZERO), (1.0, DVec3::X)]),
            DVec3::ZERO
        );
    }
}
