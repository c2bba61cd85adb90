//! The presynaptic nerve terminal (Figure 12): a coupled model `PNT` of `action`, `kinase`,
//! `fusion` and the TPS model, its settings from a scene's `[pnt]` table, the observables a
//! neuroscientist plots (Figure 15), and the run that writes them.

pub mod membrane;
pub mod models;
pub mod observe;
pub mod parallel;
pub mod resume;
pub mod sweep;

use glam::DVec3;
use serde::Deserialize;

use crate::devs::{Atomic, Coupled, Time};
use crate::scene::{Scene, SceneError};
use crate::tps::msg::Msg;
use crate::tps::world::Space;
use models::{Action, Fusion, Kinase, Recycle};

/// The default scene, embedded in the binary (`tps-devs scene pnt` prints it).
pub const DEFAULT_SCENE: &str = include_str!("../../scenes/pnt-default.toml");

/// The compact terminal (`scenes/pnt-compact.toml`): vesicles packed at the active zone
/// from the start; the work-precision suites and the benchmarks of the event core run it.
pub const COMPACT_SCENE: &str = include_str!("../../scenes/pnt-compact.toml");

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TrainSpec {
    pub start: f64,
    pub interval: f64,
    pub count: i64,
}

/// The `[pnt]` table of a scene.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct PntSpec {
    pub vesicle: String,
    #[serde(default)]
    pub synapsin: Option<String>,
    pub until: f64,
    #[serde(default = "default_sample")]
    pub sample_interval: f64,
    #[serde(default)]
    pub action_potentials: Option<TrainSpec>,
    #[serde(default)]
    pub action_potential_times: Vec<f64>,
    #[serde(default = "half")]
    pub release_probability: f64,
    #[serde(default)]
    pub fusion_delay: f64,
    #[serde(default)]
    pub affinity_recovery_rate: f64,
    #[serde(default)]
    pub snapshots: Vec<f64>,
    #[serde(default = "default_time_label")]
    pub time_label: String,
    /// The unit of the scene's time as figures print it (e.g. `τ`); none if absent.
    #[serde(default)]
    pub time_unit: Option<String>,
    /// Real seconds per unit of the scene's time: figures then show real time (the series
    /// stays in the scene's units).
    #[serde(default)]
    pub seconds_per_time_unit: Option<f64>,
    /// Write `trajectory.xyz` with one frame every this much simulated time (none if absent).
    #[serde(default)]
    pub trajectory_interval: Option<f64>,
    /// Released vesicles come back (recycling) this long after their fusion.
    #[serde(default)]
    pub recycle_delay: Option<f64>,
    /// A deformable membrane: a shell of tethered particles (see [`membrane`]).
    #[serde(default)]
    pub membrane: Option<membrane::MembraneSpec>,
}

fn default_sample() -> f64 {
    10.0
}
fn half() -> f64 {
    0.5
}
fn default_time_label() -> String {
    "time".into()
}

/// A validated PNT: the scene and its settings in the form the models need.
#[derive(Debug, Clone)]
pub struct Pnt {
    pub scene: Scene,
    pub spec: PntSpec,
    pub vesicle: u16,
    pub synapsin: Option<u16>,
    pub action_potentials: Vec<f64>,
    pub center: DVec3,
    pub radius: f64,
    /// Centre of the active zone on the membrane.
    pub active_zone: DVec3,
    pub active_zone_radius: f64,
    /// The species of the deformable membrane's particles, if the scene has one.
    pub membrane: Option<u16>,
}

impl Pnt {
    /// Reads the `[pnt]` table of `scene` and checks it against the scene.
    pub fn from_scene(scene: Scene) -> Result<Pnt, SceneError> {
        let spec: PntSpec = scene.pnt_table()?;
        let vesicle = scene.species_index(&spec.vesicle).ok_or_else(|| {
            scene.error("pnt.vesicle", format!("unknown species '{}'", spec.vesicle))
        })?;
        let synapsin =
            match &spec.synapsin {
                None => None,
                Some(s) => Some(scene.species_index(s).ok_or_else(|| {
                    scene.error("pnt.synapsin", format!("unknown species '{s}'"))
                })?),
            };
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(scene.error(key, format!("must be positive, got {v}")))
            }
        };
        let nonneg = |key: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(v)
            } else {
                Err(scene.error(key, format!("must not be negative, got {v}")))
            }
        };
        positive("pnt.until", spec.until)?;
        positive("pnt.sample_interval", spec.sample_interval)?;
        nonneg("pnt.fusion_delay", spec.fusion_delay)?;
        if let Some(d) = spec.recycle_delay {
            nonneg("pnt.recycle_delay", d)?;
        }
        nonneg("pnt.affinity_recovery_rate", spec.affinity_recovery_rate)?;
        if !(0.0..=1.0).contains(&spec.release_probability) {
            return Err(scene.error(
                "pnt.release_probability",
                format!(
                    "is a probability and must lie in [0, 1], got {}",
                    spec.release_probability
                ),
            ));
        }
        let mut aps = Vec::new();
        for (k, &t) in spec.action_potential_times.iter().enumerate() {
            aps.push(nonneg(&format!("pnt.action_potential_times[{k}]"), t)?);
        }
        if let Some(tr) = &spec.action_potentials {
            nonneg("pnt.action_potentials.start", tr.start)?;
            positive("pnt.action_potentials.interval", tr.interval)?;
            if tr.count < 0 {
                return Err(scene.error(
                    "pnt.action_potentials.count",
                    format!("must not be negative, got {}", tr.count),
                ));
            }
            for k in 0..tr.count.min(1_000_000) {
                aps.push(tr.start + k as f64 * tr.interval);
            }
        }
        aps.sort_by(f64::total_cmp);
        for (k, &t) in spec.snapshots.iter().enumerate() {
            nonneg(&format!("pnt.snapshots[{k}]"), t)?;
        }
        if let Some(dt) = spec.trajectory_interval {
            positive("pnt.trajectory_interval", dt)?;
        }
        if let Some(s) = spec.seconds_per_time_unit {
            positive("pnt.seconds_per_time_unit", s)?;
        }
        let Space::Sphere { center, radius } = scene.system.world.space else {
            return Err(scene.error(
                "space",
                "a nerve terminal needs a spherical compartment (space.sphere)",
            ));
        };
        let (axis, cap) = scene
            .spec
            .docking
            .iter()
            .find(|d| d.species == spec.vesicle)
            .map(|d| (DVec3::from_array(d.axis).normalize(), d.cap_radius))
            .unwrap_or((DVec3::NEG_Z, 0.0));
        if let Some(m) = spec.membrane.clone() {
            return Pnt::with_membrane(scene, m, center, radius, axis, cap);
        }
        let mut scene = scene;
        scene.system.within_upper_models = true;
        Ok(Pnt {
            vesicle,
            synapsin,
            action_potentials: aps,
            center,
            radius,
            active_zone: center + axis * radius,
            active_zone_radius: cap,
            membrane: None,
            spec,
            scene,
        })
    }

    /// Adds the membrane's particles and tethers to the scene (after its listed particles,
    /// before generated ones, so that generated particles avoid them) and reads it again.
    fn with_membrane(
        scene: Scene,
        m: membrane::MembraneSpec,
        center: DVec3,
        radius: f64,
        axis: DVec3,
        cap: f64,
    ) -> Result<Pnt, SceneError> {
        let key = |k: &str| format!("pnt.membrane.{k}");
        let species = scene.species_index(&m.species).ok_or_else(|| {
            scene.error(key("species"), format!("unknown species '{}'", m.species))
        })?;
        let r = scene.system.world.species[species as usize].radius;
        let finite_at_least = |k: &str, v: f64, min: f64, what: &str| {
            if v.is_finite() && v >= min {
                Ok(v)
            } else {
                Err(scene.error(key(k), format!("must be {what}, got {v}")))
            }
        };
        finite_at_least("slack", m.slack, 1.0, "at least 1")?;
        finite_at_least("depth", m.depth, 0.0, "non-negative")?;
        finite_at_least("spacing", m.spacing, f64::MIN_POSITIVE, "positive")?;
        if m.depth + 2.0 * r >= radius {
            return Err(scene.error(
                key("depth"),
                format!("the shell (depth {} + diameter {}) does not fit in the sphere of radius {radius}", m.depth, 2.0 * r),
            ));
        }
        let n = membrane::shell_point_count(membrane::shell_radius(&m, r, radius), m.spacing);
        if n > membrane::MAX_MEMBRANE_PARTICLES {
            return Err(scene.error(
                key("spacing"),
                format!(
                    "a spacing of {} makes a membrane of about {n:.3e} particles, more than the {} this program builds; raise the spacing",
                    m.spacing,
                    membrane::MAX_MEMBRANE_PARTICLES
                ),
            ));
        }
        let first = scene.spec.particles.len();
        let (parts, tethers) = membrane::expand(&m, r, center, radius, axis, cap, first);
        let blocking = 2.0 * r;
        if let Some(t) = tethers.iter().find(|t| t.length / m.slack < blocking) {
            return Err(scene.error(
                key("spacing"),
                format!(
                    "neighbouring membrane particles start {} apart, closer than their blocking distance {blocking}; raise the spacing",
                    t.length / m.slack
                ),
            ));
        }
        finite_at_least("anchor", m.anchor, f64::MIN_POSITIVE, "positive")?;
        let mut links = vec![0u32; parts.len()];
        for t in &tethers {
            links[t.a as usize - first] += 1;
            links[t.b as usize - first] += 1;
        }
        let valence = scene.system.world.species[species as usize].valence;
        let most = links.iter().copied().max().unwrap_or(0);
        if valence <= most {
            return Err(scene.error(
                key("species"),
                format!(
                    "species '{}' has valence {valence}; a membrane particle holds up to {most} tethers to neighbours and one anchor, so give it a valence of at least {}",
                    m.species,
                    most + 1
                ),
            ));
        }
        let mut spec = scene.spec.clone();
        let added = parts.len() as i64;
        // The anchors: a membrane particle touching the rigid sphere anywhere stays there.
        spec.docking.push(crate::scene::spec::DockingSpec {
            species: m.species.clone(),
            axis: axis.to_array(),
            cap_radius: std::f64::consts::PI * radius,
            probability: 1.0,
            length: m.anchor,
            off_rate: 0.0,
            sites: None,
        });
        for t in &mut spec.tethers {
            // Indices past the listed particles name generated ones, which now come later.
            for end in [&mut t.a, &mut t.b] {
                if *end >= first as i64 {
                    *end += added;
                }
            }
        }
        spec.particles.extend(parts);
        spec.tethers.extend(tethers);
        if let Some(toml::Value::Table(t)) = &mut spec.pnt {
            t.remove("membrane");
        }
        let text = toml::to_string(&spec).map_err(|e| scene.error("", e.to_string()))?;
        let expanded = crate::scene::parse_scene(&text, &scene.file)?;
        let mut pnt = Pnt::from_scene(expanded)?;
        // Provenance names the file as written, not its expansion.
        pnt.scene.hash = scene.hash.clone();
        pnt.spec.membrane = Some(m);
        pnt.membrane = Some(species);
        Ok(pnt)
    }

    /// Distance of a vesicle centre at `x` from the active zone's centre, in compartment
    /// diameters: the quantity whose mean over remaining vesicles Figure 15 plots.
    pub fn normalized_distance(&self, x: DVec3) -> f64 {
        (x - self.active_zone).length() / (2.0 * self.radius)
    }

    /// Time `t` of the scene as a person reads it on a figure: `600 τ (12 s)` with a unit
    /// and a real-time scale, `600 τ` with a unit, `600` with neither.
    pub fn time_text(&self, t: f64) -> String {
        let mut s = crate::output::number_text(t);
        if let Some(u) = &self.spec.time_unit {
            s = format!("{s} {u}");
        }
        if let Some(sec) = self.spec.seconds_per_time_unit {
            s = format!("{s} ({})", crate::output::seconds_text(t * sec));
        }
        s
    }

    /// The ball recycled vesicles come back in: the compartment less a vesicle radius.
    pub fn recycling_ball(&self) -> (DVec3, f64) {
        let vesicle_radius = self.scene.system.world.species[self.vesicle as usize].radius;
        (self.center, self.radius - vesicle_radius)
    }

    /// The PNT coupled model of Figure 12 with its own `action` model, which fires the
    /// scene's action potentials.
    pub fn build(&self) -> Coupled<Msg> {
        self.build_from(self.scene.system.build("TPS"), self.uppers())
    }

    /// The upper models (action, kinase, fusion, recycle) as they start.
    pub fn uppers(&self) -> Uppers {
        let times = self
            .action_potentials
            .iter()
            .map(|&t| Time::new(t).expect("validated"))
            .collect();
        let sys = &self.scene.system;
        let seed = sys.world.seed;
        let is_vesicle = sys
            .particles
            .iter()
            .map(|p| p.species == self.vesicle)
            .collect();
        let kinase = self.synapsin.map(|s| {
            let ids = sys
                .particles
                .iter()
                .enumerate()
                .filter(|(_, p)| p.species == s)
                .map(|(i, _)| i as u32)
                .collect();
            Kinase::new(seed, s, ids, self.spec.affinity_recovery_rate)
        });
        let recycle = self.spec.recycle_delay.map(|delay| {
            let (center, radius) = self.recycling_ball();
            Recycle::new(delay, center, radius)
        });
        Uppers {
            action: Action::new(times),
            kinase,
            fusion: Fusion::new(
                seed,
                is_vesicle,
                self.spec.release_probability,
                self.spec.fusion_delay,
            ),
            recycle,
        }
    }

    /// The PNT coupled model continuing from a checkpoint's state at its boundary time:
    /// TPS from `state.tps`, the upper models from `state.upper`.
    pub fn build_from_state(&self, state: &resume::PntModelState) -> Result<Coupled<Msg>, String> {
        self.check_state(state)?;
        let tps = self
            .scene
            .system
            .build_from_state("TPS", [1, 1, 1], &state.tps, None)?;
        let mut u = self.uppers();
        u.restore(&state.upper);
        Ok(self.build_from(tps, u))
    }

    /// Checks that this nerve terminal can continue from `state` (see
    /// [`crate::tps::state::TpsState::check`]).
    pub fn check_state(&self, state: &resume::PntModelState) -> Result<(), String> {
        let sys = &self.scene.system;
        state.tps.check(sys.world.species.len())?;
        state
            .upper
            .check(sys.particles.len(), self.action_potentials.len())
    }

    /// The PNT coupled model with `stimulus` in the place of `action`: any atomic model with
    /// an output port `ap` that sends `Signal::ActionPotential(k)`, numbered from 0.
    /// Couplings: `action -> fusion`, `action -> kinase -> TPS.transition`,
    /// `fusion -> TPS.remove`, TPS attachment/detachment/escape -> fusion.
    pub fn build_with(&self, stimulus: impl Atomic<Msg> + 'static) -> Coupled<Msg> {
        self.build_replacing(Some(Box::new(stimulus)), None)
            .expect("replacing only action")
    }

    /// The PNT coupled model with other models in the place of built-in ones, each `None`
    /// keeping the scene's own: `action` as in [`Pnt::build_with`], and `kinase`, any
    /// atomic model with an input port `ap` (from `action`) and an output port
    /// `transition` (to TPS: affinity signals). Fails for a kinase in a scene without
    /// synapsin, which has none to replace.
    pub fn build_replacing(
        &self,
        action: Option<Box<dyn Atomic<Msg>>>,
        kinase: Option<Box<dyn Atomic<Msg>>>,
    ) -> Result<Coupled<Msg>, String> {
        let u = self.uppers();
        let kinase = match (kinase, u.kinase) {
            (Some(_), None) => {
                return Err(format!(
                    "{}: the scene has no synapsin (pnt.synapsin), so no kinase to replace",
                    self.scene.file
                ))
            }
            (Some(k), Some(_)) => Some(k),
            (None, k) => boxed(k),
        };
        let mut pnt = Coupled::new("PNT");
        pnt.add_coupled(self.scene.system.build("TPS"));
        match action {
            Some(a) => pnt.add_boxed("action", a),
            None => pnt.add_atomic("action", u.action),
        };
        couple_uppers(&mut pnt, "TPS", kinase, u.fusion, u.recycle);
        pnt.output("escape").output("fusion");
        pnt.eoc("TPS", "escape", "escape");
        Ok(pnt)
    }

    /// The PNT coupled model around `tps` (a TPS coupled model named `TPS`, e.g. built from
    /// a state) with the upper models `u` as they stand.
    pub fn build_from(&self, tps: Coupled<Msg>, u: Uppers) -> Coupled<Msg> {
        let mut pnt = Coupled::new("PNT");
        pnt.output("escape").output("fusion");
        pnt.add_coupled(tps);
        pnt.add_atomic("action", u.action);
        couple_uppers(&mut pnt, "TPS", boxed(u.kinase), u.fusion, u.recycle);
        pnt.eoc("TPS", "escape", "escape");
        pnt
    }

    /// The upper models alone, coupled as in the PNT, with the TPS model's ports as the
    /// coupled model's own: inputs `attachment`, `detachment`, `escape`; outputs
    /// `transition`, `remove`, `insert`. The sector engine runs the upper hierarchy on it.
    pub fn build_upper(&self, u: Uppers) -> Coupled<Msg> {
        let mut up = Coupled::new("UPPER");
        for p in ["attachment", "detachment", "escape"] {
            up.input(p);
        }
        for p in ["transition", "remove", "insert"] {
            up.output(p);
        }
        up.add_atomic("action", u.action);
        couple_uppers(&mut up, "", boxed(u.kinase), u.fusion, u.recycle);
        up
    }
}

/// The PNT's models above TPS, as they stand at a boundary.
#[derive(Clone)]
pub struct Uppers {
    pub action: Action,
    pub kinase: Option<Kinase>,
    pub fusion: Fusion,
    pub recycle: Option<Recycle>,
}

impl Uppers {
    /// Clones of the upper models a simulator holds (named `*.action`, `*.fusion`, ...):
    /// a PNT model's or the sector engine's upper simulator. Fails for a stimulus other
    /// than the scene's own `action` model (a sweep's), which could not be rebuilt.
    pub fn take(sim: &crate::devs::Simulator<Msg>) -> Result<Uppers, String> {
        let flat = sim.flat();
        let find = |name: &str| (0..flat.len()).find(|&i| flat.name(i).ends_with(name));
        let action = find(".action")
            .and_then(|i| sim.model::<Action>(i))
            .ok_or("the PNT model has no standard action model")?
            .clone();
        let fusion = find(".fusion")
            .and_then(|i| sim.model::<Fusion>(i))
            .ok_or("the PNT model has no fusion model")?
            .clone();
        let kinase = find(".kinase").and_then(|i| sim.model::<Kinase>(i).cloned());
        let recycle = find(".recycle").and_then(|i| sim.model::<Recycle>(i).cloned());
        Ok(Uppers {
            action,
            kinase,
            fusion,
            recycle,
        })
    }

    /// The upper models' dynamic state, at an instant boundary.
    pub fn export(&self) -> Result<resume::UpperState, String> {
        Ok(resume::UpperState {
            fired: self.action.fired(),
            kinase: self
                .kinase
                .as_ref()
                .map_or(Ok(Vec::new()), Kinase::export)?,
            fusion: self.fusion.export()?,
            recycle: self
                .recycle
                .as_ref()
                .map_or(Ok(Vec::new()), Recycle::export)?,
        })
    }

    /// Continues from a state [`Uppers::export`] took.
    pub fn restore(&mut self, s: &resume::UpperState) {
        self.action.restore(s.fired);
        if let Some(k) = self.kinase.as_mut() {
            k.restore(&s.kinase);
        }
        self.fusion.restore(&s.fusion);
        if let Some(r) = self.recycle.as_mut() {
            r.restore(&s.recycle);
        }
    }
}

fn boxed(kinase: Option<Kinase>) -> Option<Box<dyn Atomic<Msg>>> {
    kinase.map(|k| Box::new(k) as Box<dyn Atomic<Msg>>)
}

/// Adds kinase, fusion and recycle to `c` (which holds `action`) and couples them with
/// the TPS model `tps`, or with `c`'s own ports when `tps` is empty (the upper model alone).
fn couple_uppers(
    c: &mut Coupled<Msg>,
    tps: &str,
    kinase: Option<Box<dyn Atomic<Msg>>>,
    fusion: Fusion,
    recycle: Option<Recycle>,
) {
    // A coupling to or from TPS: an internal coupling, or one with c's own port.
    let to_tps = |c: &mut Coupled<Msg>, from: &str, port: &str, tps_port: &str| {
        if tps.is_empty() {
            c.eoc(from, port, tps_port);
        } else {
            c.ic(from, port, tps, tps_port);
        }
    };
    let from_tps = |c: &mut Coupled<Msg>, tps_port: &str, to: &str, port: &str| {
        if tps.is_empty() {
            c.eic(tps_port, to, port);
        } else {
            c.ic(tps, tps_port, to, port);
        }
    };
    c.add_atomic("fusion", fusion);
    c.ic("action", "ap", "fusion", "ap");
    to_tps(c, "fusion", "remove", "remove");
    for p in ["attachment", "detachment", "escape"] {
        from_tps(c, p, "fusion", p);
    }
    if let Some(k) = kinase {
        c.add_boxed("kinase", k);
        c.ic("action", "ap", "kinase", "ap");
        to_tps(c, "kinase", "transition", "transition");
    }
    if let Some(r) = recycle {
        c.add_atomic("recycle", r);
        from_tps(c, "escape", "recycle", "escape");
        to_tps(c, "recycle", "insert", "insert");
    }
}
