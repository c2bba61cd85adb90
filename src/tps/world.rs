//! The fixed description every TPS model shares: species, space and walls, pair rules
//! (blocking distance, binding), wall binding (docking), restitution and the seed.
//! It is configuration, never state: models keep their own representation of the system.

use glam::DVec3;

use super::images::Images;
use super::physics;

/// Random impulses of a species: rate λ, memory α, temperature kT.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RandomImpulses {
    pub rate: f64,
    pub alpha: f64,
    pub kt: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Species {
    pub name: String,
    pub radius: f64,
    /// Mass; `f64::INFINITY` for an immovable species.
    pub mass: f64,
    pub ri: Option<RandomImpulses>,
    /// How many tethers one particle of the species may hold (binding valence).
    pub valence: u32,
}

impl Species {
    pub fn inv_mass(&self) -> f64 {
        if self.mass.is_infinite() {
            0.0
        } else {
            1.0 / self.mass
        }
    }
}

/// The region particles live in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Space {
    /// An axis-aligned box `[0, size)` with per-axis periodic or walled faces.
    Box { size: DVec3, periodic: [bool; 3] },
    /// A sphere with a rigid membrane (the compartment), centred at `center`.
    Sphere { center: DVec3, radius: f64 },
}

impl Space {
    pub fn periodic(&self) -> [bool; 3] {
        match self {
            Space::Box { periodic, .. } => *periodic,
            Space::Sphere { .. } => [false; 3],
        }
    }

    pub fn box_len(&self) -> DVec3 {
        match self {
            Space::Box { size, .. } => *size,
            Space::Sphere { radius, .. } => DVec3::splat(2.0 * radius),
        }
    }

    /// Lower corner of the space's bounding box.
    pub fn lo(&self) -> DVec3 {
        match self {
            Space::Box { .. } => DVec3::ZERO,
            Space::Sphere { center, radius } => *center - DVec3::splat(*radius),
        }
    }

    pub fn is_periodic(&self) -> bool {
        self.periodic().iter().any(|&p| p)
    }

    pub fn volume(&self) -> f64 {
        match self {
            Space::Box { size, .. } => size.x * size.y * size.z,
            Space::Sphere { radius, .. } => 4.0 / 3.0 * std::f64::consts::PI * radius.powi(3),
        }
    }
}

/// A fixed surface with its own blocking law.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Wall {
    /// Particles stay inside the sphere.
    SphereInside { center: DVec3, radius: f64 },
    /// A face of a walled box: particles stay on the inner side of `at` along `axis`.
    Plane { axis: usize, high: bool, at: f64 },
}

impl Wall {
    /// Time until a particle of radius `r` at `x` moving at `v` reaches this wall.
    #[inline]
    pub fn predict(&self, x: DVec3, v: DVec3, r: f64) -> Option<f64> {
        match *self {
            Wall::SphereInside { center, radius } => {
                physics::predict_sphere_inside(x - center, v, radius - r)
            }
            Wall::Plane { axis, high, at } => {
                let (lo, hi) = if high {
                    (f64::NEG_INFINITY, at - r)
                } else {
                    (at + r, f64::INFINITY)
                };
                physics::predict_plane(x[axis], v[axis], lo, hi).map(|(t, _)| t)
            }
        }
    }

    /// True if a particle of radius `r` centred at `x` pokes through this wall.
    pub fn crosses(&self, x: DVec3, r: f64) -> bool {
        match *self {
            Wall::SphereInside { center, radius } => (x - center).length() > radius - r,
            Wall::Plane { axis, high, at } => {
                if high {
                    x[axis] > at - r
                } else {
                    x[axis] < at + r
                }
            }
        }
    }

    /// Unit normal at the contact of a particle centred at `x` (either sign serves the
    /// impulse law).
    pub fn normal(&self, x: DVec3) -> DVec3 {
        match *self {
            Wall::SphereInside { center, .. } => physics::contact_normal(x - center),
            Wall::Plane { axis, .. } => {
                let mut n = DVec3::ZERO;
                n[axis] = 1.0;
                n
            }
        }
    }
}

/// Dynamic tethering between two species on a blocking collision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BindingRule {
    /// Probability that a blocking collision of two particles with free valence and
    /// affinity makes a tether.
    pub probability: f64,
    /// Tether (outer) distance d_t between centres.
    pub length: f64,
    /// Rate at which the tether breaks (0 = never).
    pub off_rate: f64,
}

/// What two species do when they meet.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairRule {
    /// Blocking (inner) distance d_b.
    pub blocking: f64,
    pub binding: Option<BindingRule>,
}

/// Docking: a particle of `species` that touches wall `wall` inside the cap of half-angle
/// `cap_angle` around direction `axis` (from the sphere centre) is tethered to that point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WallBinding {
    pub species: u16,
    pub wall: u16,
    pub axis: DVec3,
    pub cos_cap: f64,
    pub probability: f64,
    pub length: f64,
    pub off_rate: f64,
    /// Docking sites per particle apart from the species' valence (docking and priming
    /// proteins are not the sites synapsin binds); `None`: docking takes a valence site.
    pub sites: Option<u32>,
}

impl WallBinding {
    /// True if a particle centred at `x` touches `wall` inside this rule's cap (a spherical
    /// wall: within the half-angle around `axis` seen from the centre; any other wall: all
    /// of it).
    pub fn covers(&self, wall: &Wall, x: DVec3) -> bool {
        match *wall {
            Wall::SphereInside { center, .. } => {
                (x - center).normalize_or_zero().dot(self.axis) >= self.cos_cap
            }
            Wall::Plane { .. } => true,
        }
    }
}

/// Loading (from the TPS thesis): colliding particles join a group that moves at its
/// common (full, not only normal) velocity, and get their relative motion and collision
/// impulses back at a restitution time. Fewer events for a light particle rattling
/// between heavy ones, at the cost of exactness (restitution time 0 = exact).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Loading {
    /// Delay from a group's last load to its restitution.
    pub restitution_time: f64,
}

/// Compression by growing radii (Lubachevsky–Stillinger): from `start` every radius grows
/// as r0 (1 + rate (t − start)) until `stop`, the instant the packing fraction reaches its
/// target, and stays there. All radii scale alike, so a contact point keeps its ratio.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Compression {
    /// Growth rate of every radius, in units of its initial radius per unit time.
    pub rate: f64,
    pub start: crate::devs::Time,
    pub stop: crate::devs::Time,
}

/// The growth of radii at one instant: lengths now are `scale` times the initial ones and
/// grow at `rate` times the initial ones per unit time for `left` more time (then stop).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Growth {
    pub scale: f64,
    pub rate: f64,
    pub left: f64,
}

impl Compression {
    /// The growth at `t`: rate 0 once the target is reached.
    pub fn at(&self, t: crate::devs::Time) -> Growth {
        if t >= self.stop {
            Growth {
                scale: self.final_scale(),
                rate: 0.0,
                left: 0.0,
            }
        } else {
            Growth {
                scale: 1.0 + self.rate * t.since(self.start).max(0.0),
                rate: self.rate,
                left: self.stop.since(t),
            }
        }
    }

    /// The scale of every length once the growth has stopped.
    pub fn final_scale(&self) -> f64 {
        1.0 + self.rate * self.stop.since(self.start)
    }
}

/// Whether the detector's subvolumes give the small species of a scene their own finer cells
/// where a few big particles set the width of every cell (see `Fine` in the subvolume).
/// They change what a scan reads, never the trace, so `Off` and `Always` are there to check
/// that and to measure what the fine cells save.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum FineCells {
    /// Where the estimated scan cost falls by 30% or more.
    #[default]
    Auto,
    Off,
    /// Wherever the species allow it, whatever it costs.
    Always,
}

/// Everything fixed about one TPS simulation.
#[derive(Clone, Debug, PartialEq)]
pub struct World {
    pub species: Vec<Species>,
    pub space: Space,
    pub walls: Vec<Wall>,
    /// Row-major `species × species`.
    pub pairs: Vec<PairRule>,
    pub wall_bindings: Vec<WallBinding>,
    /// Coefficient of restitution of every collision (1 = elastic).
    pub restitution: f64,
    /// Loading and restitution (off unless the scene asks for it).
    pub loading: Option<Loading>,
    /// The TC model's t_c: a collision within t_c of either particle's previous one is
    /// elastic (off unless the scene asks for it; see `physics::tc_restitution`).
    pub tc: Option<f64>,
    /// Growing radii (off unless the scene asks for it): species radii and blocking
    /// distances are the initial ones, scaled by [`World::growth`].
    pub compression: Option<Compression>,
    /// The instant the simulation starts at (all trajectories begin there).
    pub start: crate::devs::Time,
    pub seed: u64,
    /// The largest interaction distance between two centres (blocking, tethers, binding).
    pub reach: f64,
    /// Whether a detector gives the small species of a scene with a few big ones their own
    /// finer cells (the trace is the same either way).
    pub fine_cells: FineCells,
    /// Per species, 1/m (0 for an immovable species), computed once so that the hot
    /// paths do not divide; particles carry only their species.
    inv_masses: Vec<f64>,
}

impl World {
    /// A world of the given species in `space`, with blocking distances r_i + r_j, no
    /// binding, elastic collisions, and the walls the space implies.
    pub fn new(species: Vec<Species>, space: Space, seed: u64) -> World {
        let n = species.len();
        let mut pairs = Vec::with_capacity(n * n);
        for a in &species {
            for b in &species {
                pairs.push(PairRule {
                    blocking: a.radius + b.radius,
                    binding: None,
                });
            }
        }
        let walls = match space {
            Space::Box { size, periodic } => {
                let mut w = Vec::new();
                for axis in 0..3 {
                    if !periodic[axis] {
                        w.push(Wall::Plane {
                            axis,
                            high: false,
                            at: 0.0,
                        });
                        w.push(Wall::Plane {
                            axis,
                            high: true,
                            at: size[axis],
                        });
                    }
                }
                w
            }
            Space::Sphere { center, radius } => vec![Wall::SphereInside { center, radius }],
        };
        let inv_masses = species.iter().map(Species::inv_mass).collect();
        let mut w = World {
            inv_masses,
            species,
            space,
            walls,
            pairs,
            wall_bindings: Vec::new(),
            restitution: 1.0,
            loading: None,
            tc: None,
            compression: None,
            start: crate::devs::Time::ZERO,
            seed,
            reach: 0.0,
            fine_cells: FineCells::Auto,
        };
        w.update_reach(0.0);
        w
    }

    /// Mass of a particle of species `s` (`f64::INFINITY` if immovable).
    #[inline]
    pub fn mass(&self, s: u16) -> f64 {
        self.species[s as usize].mass
    }

    /// Inverse mass of a particle of species `s` (0 if immovable).
    #[inline]
    pub fn inv_mass(&self, s: u16) -> f64 {
        self.inv_masses[s as usize]
    }

    /// Loading as collisions apply it: on, and with a restitution time (0 is the exact
    /// law, no groups). Every model that loads or keeps groups asks this one rule.
    #[inline]
    pub fn active_loading(&self) -> Option<Loading> {
        self.loading.filter(|l| l.restitution_time > 0.0)
    }

    #[inline]
    pub fn pair(&self, a: u16, b: u16) -> &PairRule {
        &self.pairs[a as usize * self.species.len() + b as usize]
    }

    pub fn pair_mut(&mut self, a: u16, b: u16) -> &mut PairRule {
        let n = self.species.len();
        &mut self.pairs[a as usize * n + b as usize]
    }

    /// Recomputes `reach` from the pair rules and the longest static tether.
    pub fn update_reach(&mut self, longest_tether: f64) {
        let mut r = longest_tether;
        let grown = self.compression.map_or(1.0, |c| c.final_scale());
        for p in &self.pairs {
            r = r.max(p.blocking * grown);
            if let Some(b) = p.binding {
                r = r.max(b.length);
            }
        }
        self.reach = r;
    }

    /// The growth of every radius and blocking distance at `t` (none without compression).
    #[inline]
    pub fn growth(&self, t: crate::devs::Time) -> Growth {
        match self.compression {
            Some(c) => c.at(t),
            None => Growth {
                scale: 1.0,
                rate: 0.0,
                left: 0.0,
            },
        }
    }

    /// [`Wall::predict`] for a particle of initial radius `r0` whose state `x`, `v` is taken
    /// at `t0`, with its radius growing (compression).
    #[inline]
    pub fn predict_wall(
        &self,
        wall: &Wall,
        x: DVec3,
        v: DVec3,
        r0: f64,
        t0: crate::devs::Time,
    ) -> Option<f64> {
        let g = self.growth(t0);
        if g.rate == 0.0 {
            return wall.predict(x, v, r0 * g.scale);
        }
        let Wall::Plane { axis, high, at } = *wall else {
            unreachable!("compression is refused in a sphere");
        };
        physics::predict_plane_growing(
            x[axis],
            v[axis],
            at,
            high,
            r0 * g.scale,
            r0 * g.rate,
            g.left,
        )
    }

    /// Separation x_j − x_i with the minimum image on periodic axes: the one formula every
    /// path uses, so that all of them see the same bits.
    #[inline]
    pub fn separation(&self, xi: DVec3, xj: DVec3) -> DVec3 {
        let d = xj - xi;
        match self.space {
            Space::Box { size, periodic } if periodic != [false; 3] => {
                physics::minimum_image(d, size, periodic)
            }
            _ => d,
        }
    }

    /// Separation x_j − x_i evaluated at a reference time (`raw_ref`, unwrapped), taken in
    /// the periodic image that is nearest at the current time (`raw_now`). Predictions use
    /// it: the image that matters is the one the pair is near now, while the reference-time
    /// value keeps the bits independent of when the prediction is made.
    #[inline]
    pub fn separation_in_image(&self, raw_ref: DVec3, raw_now: DVec3) -> DVec3 {
        self.images().separation_in_image(raw_ref, raw_now)
    }

    /// For a pair separated by `sep_now` (nearest image), the shift to the next-nearest
    /// image along each periodic axis where that image is within two interaction
    /// distances of being as near (0 elsewhere). In small boxes a pair can meet through
    /// that image before either particle crosses a cell and is predicted again.
    #[inline]
    pub fn other_images(&self, sep_now: DVec3) -> [f64; 3] {
        self.images().other_images(sep_now).unwrap_or([0.0; 3])
    }

    /// The periodic-image rule of this space (constants of the two functions above).
    pub fn images(&self) -> Images {
        Images::new(&self.space, self.reach)
    }

    /// Wraps a position into the primary box; returns the image shift.
    #[inline]
    pub fn wrap(&self, x: DVec3) -> (DVec3, [i32; 3]) {
        match self.space {
            Space::Box { size, periodic } if periodic != [false; 3] => {
                physics::wrap_position(x, size, periodic)
            }
            _ => (x, [0; 3]),
        }
    }

    pub fn has_binding(&self) -> bool {
        self.pairs.iter().any(|p| p.binding.is_some()) || !self.wall_bindings.is_empty()
    }
}
