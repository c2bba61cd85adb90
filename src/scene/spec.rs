//! The scene file format and its validation into a TPS [`System`].

use std::collections::HashMap;
use std::fmt;
use std::path::Path;
use std::sync::Arc;

use glam::DVec3;
use serde::{Deserialize, Serialize};

pub use super::draw::{maxwell_velocity, uniform_point, Lattice};
use crate::devs::Fnv64;
use crate::tps::build::{ParticleInit, System, TetherInit};
use crate::tps::kinetics::{binding_probability, on_rate, tether_off_rate, Mobility};
use crate::tps::msg::TetherEnd;
use crate::tps::world::{BindingRule, RandomImpulses, Space, Species, WallBinding, World};

/// A scene error: which file, which key, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneError {
    pub file: String,
    pub key: String,
    pub reason: String,
}

impl fmt::Display for SceneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.key.is_empty() {
            write!(f, "{}: {}", self.file, self.reason)
        } else {
            write!(f, "{}: {}: {}", self.file, self.key, self.reason)
        }
    }
}

impl std::error::Error for SceneError {}

/// Deserializes a fixed-size array, rejecting extra elements (serde's own array impl
/// stops after N and silently ignores the rest).
fn exact<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    let v: Vec<T> = Vec::deserialize(d)?;
    let n = v.len();
    v.try_into().map_err(|_| {
        serde::de::Error::custom(format!(
            "invalid length {n}, expected an array of length {N}"
        ))
    })
}

/// [`exact`] for an optional field.
fn exact_opt<'de, D, T, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error>
where
    D: serde::Deserializer<'de>,
    T: Deserialize<'de>,
{
    exact(d).map(Some)
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SpaceSpec {
    /// Edge lengths of a box `[0, size)`.
    #[serde(
        rename = "box",
        default,
        deserialize_with = "exact_opt",
        skip_serializing_if = "Option::is_none"
    )]
    pub box_size: Option<[f64; 3]>,
    /// Which box axes are periodic (default: none, i.e. walls).
    #[serde(
        default,
        deserialize_with = "exact_opt",
        skip_serializing_if = "Option::is_none"
    )]
    pub periodic: Option<[bool; 3]>,
    /// A spherical compartment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sphere: Option<SphereSpec>,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SphereSpec {
    pub radius: f64,
    #[serde(default, deserialize_with = "exact")]
    pub center: [f64; 3],
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RiSpec {
    pub rate: f64,
    #[serde(default)]
    pub alpha: f64,
    #[serde(default = "one")]
    pub kt: f64,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SpeciesSpec {
    pub name: String,
    pub radius: f64,
    #[serde(default = "one")]
    pub mass: f64,
    #[serde(default)]
    pub immovable: bool,
    #[serde(default)]
    pub valence: u32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ri: Option<RiSpec>,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct ParticleSpec {
    pub species: String,
    #[serde(deserialize_with = "exact")]
    pub position: [f64; 3],
    #[serde(default, deserialize_with = "exact")]
    pub velocity: [f64; 3],
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GenerateSpec {
    pub species: String,
    pub count: i64,
    #[serde(default = "random_lattice")]
    pub lattice: Lattice,
    /// Maxwell–Boltzmann velocities at this kT (default: at rest).
    #[serde(default)]
    pub kt: f64,
    /// Restrict random placement to a sphere (centre, radius) inside the space.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub within: Option<SphereSpec>,
}

fn random_lattice() -> Lattice {
    Lattice::Random
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TetherSpec {
    pub a: i64,
    pub b: i64,
    pub length: f64,
}

/// Dynamic binding between two species. The on side is given as one of `probability` (per
/// collision), `k_on` (length³ per time) or `kd` (length⁻³, with `k_off`); the off side as
/// `off_rate` (per tether) or the measured `k_off`, or from `kd` and `k_on`. See
/// `tps::kinetics`.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct BindingSpec {
    #[serde(deserialize_with = "exact")]
    pub species: [String; 2],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probability: Option<f64>,
    pub length: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub off_rate: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_on: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_off: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kd: Option<f64>,
}

#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct DockingSpec {
    pub species: String,
    /// Direction from the sphere's centre to the middle of the docking cap.
    #[serde(deserialize_with = "exact")]
    pub axis: [f64; 3],
    /// Radius of the cap, measured on the sphere.
    pub cap_radius: f64,
    pub probability: f64,
    pub length: f64,
    #[serde(default)]
    pub off_rate: f64,
    /// Docking sites per particle of its own, apart from the species' valence; absent:
    /// docking takes one of the valence sites.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sites: Option<i64>,
}

/// Loading and restitution (off when absent).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LoadingSpec {
    /// Delay from a group's last load to its restitution (0 = exact collisions).
    pub restitution_time: f64,
}

/// Compression by growing radii (Lubachevsky–Stillinger; off when absent).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CompressionSpec {
    /// Growth of every radius, in units of its initial radius per unit time.
    pub growth_rate: f64,
    /// Packing fraction at which the radii stop growing.
    pub target_eta: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// A scene file as written.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "one")]
    pub restitution: f64,
    /// Simulated time at which the run starts (default 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub start_time: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub loading: Option<LoadingSpec>,
    /// The TC model's t_c against inelastic collapse (absent: off).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tc: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub compression: Option<CompressionSpec>,
    pub space: SpaceSpec,
    pub species: Vec<SpeciesSpec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub particles: Vec<ParticleSpec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub generate: Vec<GenerateSpec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tethers: Vec<TetherSpec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub binding: Vec<BindingSpec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub docking: Vec<DockingSpec>,
    /// The PNT layer's settings, if this scene is a nerve terminal.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pnt: Option<toml::Value>,
}

/// A validated scene: the TPS system and what the layers above need.
#[derive(Debug, Clone)]
pub struct Scene {
    pub file: String,
    pub spec: SceneSpec,
    pub system: System,
    /// FNV-1a-64 of the scene text, as 16 hex digits.
    pub hash: String,
    /// The scene text, so that errors found above this layer can name their line.
    pub text: Arc<str>,
}

impl Scene {
    pub fn species_index(&self, name: &str) -> Option<u16> {
        self.spec
            .species
            .iter()
            .position(|s| s.name == name)
            .map(|i| i as u16)
    }

    /// The `[pnt]` table read as `T`. Its errors name the line in the scene text, as the
    /// scene's own do (the parsed table keeps no positions, so a failure is read again from
    /// the text).
    pub fn pnt_table<T: serde::de::DeserializeOwned>(&self) -> Result<T, SceneError> {
        // Read only for its error, which carries a position.
        #[derive(Deserialize)]
        #[allow(dead_code)]
        struct Doc<T> {
            pnt: T,
        }
        let Some(table) = self.spec.pnt.clone() else {
            return Err(self.error(
                "pnt",
                "this scene has no [pnt] table; it is not a nerve terminal",
            ));
        };
        table.try_into().map_err(
            |e: toml::de::Error| match toml::from_str::<Doc<T>>(&self.text) {
                Err(located) if located.span().is_some() => {
                    located_error(&self.text, &self.file, &located)
                }
                _ => self.error("pnt", e.message().to_owned()),
            },
        )
    }

    /// An error unless the scene has a particle: what a run needs (a scene without any is
    /// valid to build models from, but a run of it measures nothing).
    pub fn require_particles(&self) -> Result<(), SceneError> {
        if self.system.n() > 0 {
            return Ok(());
        }
        let key = if self.spec.generate.is_empty() {
            "particles"
        } else {
            "generate"
        };
        Err(self.error(
            key,
            "the scene has no particles: give [[particles]] or a [[generate]] table with a \
             count above 0",
        ))
    }

    pub fn error(&self, key: impl Into<String>, reason: impl Into<String>) -> SceneError {
        SceneError {
            file: self.file.clone(),
            key: key.into(),
            reason: reason.into(),
        }
    }
}

/// Reads and validates a scene file.
pub fn load_scene(path: &Path) -> Result<Scene, SceneError> {
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| SceneError {
        file: file.clone(),
        key: String::new(),
        reason: format!("cannot read: {e}"),
    })?;
    parse_scene(&text, &file)
}

/// Parses and validates scene text; `file` names it in errors.
pub fn parse_scene(text: &str, file: &str) -> Result<Scene, SceneError> {
    parse_scene_with_seed(text, file, None)
}

/// As [`parse_scene`], with the scene's seed replaced by `seed` if given. Errors still name
/// the lines of `text`; the hash is of the text with the seed written in.
pub fn parse_scene_with_seed(
    text: &str,
    file: &str,
    seed: Option<u64>,
) -> Result<Scene, SceneError> {
    let mut spec: SceneSpec = toml::from_str(text).map_err(|e| located_error(text, file, &e))?;
    let mut h = Fnv64::new();
    match seed {
        Some(s) => {
            spec.seed = s;
            let seeded = toml::to_string(&spec).map_err(|e| SceneError {
                file: file.to_owned(),
                key: "seed".into(),
                reason: e.to_string(),
            })?;
            h.write(seeded.as_bytes());
        }
        None => h.write(text.as_bytes()),
    }
    let system = validate(&spec, file)?;
    Ok(Scene {
        file: file.to_owned(),
        spec,
        system,
        hash: crate::devs::hex16(h.finish()),
        text: text.into(),
    })
}

/// A TOML error in `text` as a scene error naming its key and line.
fn located_error(text: &str, file: &str, e: &toml::de::Error) -> SceneError {
    let msg = e.message().to_owned();
    let (key, reason) = match e.span() {
        Some(s) => {
            let missing = msg
                .strip_prefix("missing field `")
                .and_then(|m| m.split('`').next());
            // An empty span at the start is the whole document (a missing top-level key).
            let key = if s.start == 0 && s.end == 0 {
                missing.unwrap_or_default().to_owned()
            } else {
                super::locate::key_path(text, s.start, missing)
            };
            let line = super::locate::line_of(text, s.start);
            (key, format!("line {line}: {msg}"))
        }
        None => (String::new(), msg),
    };
    SceneError {
        file: file.to_owned(),
        key,
        reason,
    }
}

/// `v` if it is finite and `ok`, else an error naming the file and key with `rule`.
fn check(file: &str, key: &str, v: f64, ok: bool, rule: &str) -> Result<f64, SceneError> {
    if v.is_finite() && ok {
        Ok(v)
    } else {
        let rule = if v.is_finite() {
            rule
        } else {
            "must be a finite number"
        };
        Err(SceneError {
            file: file.into(),
            key: key.into(),
            reason: format!("{rule}, got {v}"),
        })
    }
}

fn check_finite(file: &str, key: &str, v: f64) -> Result<f64, SceneError> {
    check(file, key, v, true, "must be a finite number")
}

fn check_positive(file: &str, key: &str, v: f64) -> Result<f64, SceneError> {
    check(file, key, v, v > 0.0, "must be positive")
}

fn check_nonneg(file: &str, key: &str, v: f64) -> Result<f64, SceneError> {
    check(file, key, v, v >= 0.0, "must not be negative")
}

fn check_probability(file: &str, key: &str, v: f64) -> Result<f64, SceneError> {
    check(
        file,
        key,
        v,
        (0.0..=1.0).contains(&v),
        "is a probability and must lie in [0, 1]",
    )
}

fn vec3(file: &str, key: &str, a: [f64; 3]) -> Result<DVec3, SceneError> {
    for (k, v) in a.iter().enumerate() {
        check_finite(file, &format!("{key}[{k}]"), *v)?;
    }
    Ok(DVec3::from_array(a))
}

/// Memory one particle costs in a run, measured with `tps-devs bench gas` (about 360 bytes
/// at N = 10^5 with one subvolume) with headroom for subvolume overlap, the tracker's
/// per-particle memberships of a cut detector, and outputs.
pub const BYTES_PER_PARTICLE: u64 = 800;

/// Bytes of memory available to this process (Linux `MemAvailable`), if known.
pub fn available_memory() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Refuses `particles` if they would need more than `available` bytes.
pub fn check_memory(particles: i64, available: Option<u64>) -> Result<(), String> {
    let need = (particles.max(0) as u64).saturating_mul(BYTES_PER_PARTICLE);
    let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
    match available {
        Some(avail) if need > avail => Err(format!(
            "{particles} particles need about {:.1} GiB; this machine has {:.1} GiB available",
            gib(need),
            gib(avail)
        )),
        _ => Ok(()),
    }
}

/// Upper bound on particles a scene may ask for, so that a typo cannot exhaust memory.
pub const MAX_PARTICLES: i64 = 50_000_000;

fn validate(spec: &SceneSpec, file: &str) -> Result<System, SceneError> {
    let err = |key: String, reason: String| SceneError {
        file: file.to_owned(),
        key,
        reason,
    };
    check_probability(file, "restitution", spec.restitution)?;
    // Space.
    let space = match (&spec.space.box_size, &spec.space.sphere) {
        (Some(b), None) => {
            for (k, v) in b.iter().enumerate() {
                check_positive(file, &format!("space.box[{k}]"), *v)?;
            }
            Space::Box {
                size: DVec3::from_array(*b),
                periodic: spec.space.periodic.unwrap_or([false; 3]),
            }
        }
        (None, Some(s)) => {
            if spec.space.periodic.is_some() {
                return Err(err(
                    "space.periodic".into(),
                    "a sphere cannot be periodic".into(),
                ));
            }
            Space::Sphere {
                center: vec3(file, "space.sphere.center", s.center)?,
                radius: check_positive(file, "space.sphere.radius", s.radius)?,
            }
        }
        _ => {
            return Err(err(
                "space".into(),
                "give exactly one of `box = [x, y, z]` or `sphere = { radius = R }`".into(),
            ))
        }
    };
    // Species.
    if spec.species.is_empty() {
        return Err(err(
            "species".into(),
            "at least one species is needed".into(),
        ));
    }
    let mut names = HashMap::new();
    let mut species = Vec::new();
    for (i, s) in spec.species.iter().enumerate() {
        let key = |f: &str| format!("species[{i}].{f}");
        if names.insert(s.name.clone(), i as u16).is_some() {
            return Err(err(
                key("name"),
                format!("species '{}' is defined twice", s.name),
            ));
        }
        check_nonneg(file, &key("radius"), s.radius)?;
        let mass = if s.immovable {
            f64::INFINITY
        } else {
            check_positive(file, &key("mass"), s.mass)?
        };
        let ri = match &s.ri {
            None => None,
            Some(r) => {
                check_nonneg(file, &key("ri.rate"), r.rate)?;
                check_finite(file, &key("ri.alpha"), r.alpha)?;
                if !(-1.0..=1.0).contains(&r.alpha) {
                    return Err(err(
                        key("ri.alpha"),
                        format!("must lie in [-1, 1], got {}", r.alpha),
                    ));
                }
                check_positive(file, &key("ri.kt"), r.kt)?;
                if s.immovable {
                    return Err(err(
                        key("ri"),
                        "an immovable species cannot get random impulses".into(),
                    ));
                }
                (r.rate > 0.0).then_some(RandomImpulses {
                    rate: r.rate,
                    alpha: r.alpha,
                    kt: r.kt,
                })
            }
        };
        species.push(Species {
            name: s.name.clone(),
            radius: s.radius,
            mass,
            ri,
            valence: s.valence,
        });
    }
    let species_of = |key: String, name: &str| -> Result<u16, SceneError> {
        names
            .get(name)
            .copied()
            .ok_or_else(|| err(key, format!("unknown species '{name}'")))
    };
    let mut world = World::new(species, space, spec.seed);
    world.restitution = spec.restitution;
    world.start = crate::devs::Time::new(check_nonneg(file, "start_time", spec.start_time)?)
        .map_err(|e| err("start_time".into(), e.to_string()))?;
    if let Some(tc) = spec.tc {
        world.tc = Some(check_nonneg(file, "tc", tc)?);
    }
    if let Some(l) = &spec.loading {
        world.loading = Some(crate::tps::world::Loading {
            restitution_time: check_nonneg(file, "loading.restitution_time", l.restitution_time)?,
        });
    }
    // Binding rules.
    for (k, b) in spec.binding.iter().enumerate() {
        let key = |f: &str| format!("binding[{k}].{f}");
        let a = species_of(key("species[0]"), &b.species[0])?;
        let c = species_of(key("species[1]"), &b.species[1])?;
        let blocking = world.pair(a, c).blocking;
        let (probability, off_rate) = binding_rates(&world, a, c, blocking, b, file, &key)?;
        let rule = BindingRule {
            probability,
            length: check_positive(file, &key("length"), b.length)?,
            off_rate,
        };
        if rule.length <= blocking {
            return Err(err(
                key("length"),
                format!(
                    "tether length {} must exceed the blocking distance {blocking}",
                    rule.length
                ),
            ));
        }
        if world.pair(a, c).binding.is_some() {
            let first = spec.binding[..k]
                .iter()
                .position(|o| {
                    let (x, y) = (&o.species[0], &o.species[1]);
                    (x == &b.species[0] && y == &b.species[1])
                        || (x == &b.species[1] && y == &b.species[0])
                })
                .unwrap_or(0);
            return Err(err(
                key("species"),
                format!(
                    "binding[{first}] already gives the rule for ('{}', '{}')",
                    b.species[0], b.species[1]
                ),
            ));
        }
        for (n, &sp) in [a, c].iter().enumerate() {
            if world.species[sp as usize].valence == 0 && rule.probability > 0.0 {
                return Err(err(
                    key(&format!("species[{n}]")),
                    format!(
                        "species '{}' has valence 0, so this rule can never make a tether; \
                         set species[{sp}].valence",
                        world.species[sp as usize].name
                    ),
                ));
            }
        }
        world.pair_mut(a, c).binding = Some(rule);
        world.pair_mut(c, a).binding = Some(rule);
    }
    // Docking.
    for (k, d) in spec.docking.iter().enumerate() {
        let key = |f: &str| format!("docking[{k}].{f}");
        let Space::Sphere { radius, .. } = space else {
            return Err(err(
                key("species"),
                "docking needs a spherical compartment".into(),
            ));
        };
        let s = species_of(key("species"), &d.species)?;
        let sites = match d.sites {
            None => None,
            Some(n) if (1..=i64::from(u32::MAX)).contains(&n) => Some(n as u32),
            Some(n) => {
                return Err(err(
                    key("sites"),
                    format!("docking sites per particle must be a positive count, got {n}"),
                ))
            }
        };
        if let Some((j, other)) = spec.docking[..k]
            .iter()
            .enumerate()
            .find(|(_, o)| o.species == d.species && o.sites != d.sites)
        {
            return Err(err(
                key("sites"),
                format!(
                    "docking[{j}] of species '{}' gives sites = {:?} and this rule {:?}; \
                     a species' docking rules must give the same sites (or none)",
                    d.species, other.sites, d.sites
                ),
            ));
        }
        if world.species[s as usize].valence == 0 && sites.is_none() && d.probability > 0.0 {
            return Err(err(
                key("species"),
                format!(
                    "species '{}' has valence 0, so it can never dock; set species[{s}].valence",
                    d.species
                ),
            ));
        }
        let axis = vec3(file, &key("axis"), d.axis)?;
        if axis.length() == 0.0 {
            return Err(err(key("axis"), "must not be the zero vector".into()));
        }
        let cap = check_positive(file, &key("cap_radius"), d.cap_radius)?;
        if cap > std::f64::consts::PI * radius {
            return Err(err(
                key("cap_radius"),
                format!(
                    "a cap of radius {cap} is larger than the membrane (sphere radius {radius})"
                ),
            ));
        }
        world.wall_bindings.push(WallBinding {
            species: s,
            wall: 0,
            axis: axis.normalize(),
            cos_cap: (cap / radius).cos(),
            probability: check_probability(file, &key("probability"), d.probability)?,
            length: check_positive(file, &key("length"), d.length)?,
            off_rate: check_nonneg(file, &key("off_rate"), d.off_rate)?,
            sites,
        });
    }
    // Particles: first what they will cost, so that a scene too big for the machine fails
    // now and says so, rather than after minutes of swapping.
    // Saturating: counts near i64::MAX must not wrap into a small (accepted) total.
    let requested: i64 = spec
        .generate
        .iter()
        .fold(spec.particles.len() as i64, |n, g| {
            n.saturating_add(g.count.max(0))
        });
    check_memory(requested, available_memory()).map_err(|reason| err("generate".into(), reason))?;
    let mut particles = Vec::new();
    for (k, p) in spec.particles.iter().enumerate() {
        let key = |f: &str| format!("particles[{k}].{f}");
        let species = species_of(key("species"), &p.species)?;
        let velocity = vec3(file, &key("velocity"), p.velocity)?;
        if world.species[species as usize].mass.is_infinite() && velocity != DVec3::ZERO {
            return Err(err(
                key("velocity"),
                format!(
                    "particle {k} is of the immovable species '{}' and cannot move",
                    p.species
                ),
            ));
        }
        particles.push(ParticleInit {
            species,
            position: vec3(file, &key("position"), p.position)?,
            velocity,
        });
    }
    for (k, g) in spec.generate.iter().enumerate() {
        let key = |f: &str| format!("generate[{k}].{f}");
        if g.count < 0 {
            return Err(err(
                key("count"),
                format!("must not be negative, got {}", g.count),
            ));
        }
        if g.count.saturating_add(particles.len() as i64) > MAX_PARTICLES {
            return Err(err(
                key("count"),
                format!("more than {MAX_PARTICLES} particles in all"),
            ));
        }
        let s = species_of(key("species"), &g.species)?;
        check_nonneg(file, &key("kt"), g.kt)?;
        let within = match &g.within {
            None => None,
            Some(w) => {
                let c = vec3(file, &key("within.center"), w.center)?;
                let rad = check_positive(file, &key("within.radius"), w.radius)?;
                let r = world.species[s as usize].radius;
                if let Some(why) = region_misses_space(&world.space, c, rad, r) {
                    return Err(err(key("within"), why));
                }
                Some((c, rad))
            }
        };
        super::gas::generate(
            &world,
            s,
            g.count as usize,
            g.lattice,
            g.kt,
            within,
            k as u64,
            &mut particles,
        )
        .map_err(|reason| err(key("count"), reason))?;
    }
    // Tethers.
    let mut tethers = Vec::new();
    let mut longest = 0.0f64;
    let mut tethered: HashMap<(i64, i64), usize> = HashMap::new();
    for (k, t) in spec.tethers.iter().enumerate() {
        let key = |f: &str| format!("tethers[{k}].{f}");
        let n = particles.len() as i64;
        for (f, v) in [("a", t.a), ("b", t.b)] {
            if v < 0 || v >= n {
                return Err(err(key(f), format!("no particle {v} (there are {n})")));
            }
        }
        if t.a == t.b {
            return Err(err(
                key("b"),
                "a particle cannot be tethered to itself".into(),
            ));
        }
        let length = check_positive(file, &key("length"), t.length)?;
        let (pa, pb) = (particles[t.a as usize], particles[t.b as usize]);
        let blocking = world.pair(pa.species, pb.species).blocking;
        if length <= blocking {
            return Err(err(
                key("length"),
                format!("tether length {length} must exceed the blocking distance {blocking}"),
            ));
        }
        let d = world.separation(pa.position, pb.position).length();
        if d > length * (1.0 + 1e-12) {
            return Err(err(
                key("length"),
                format!(
                    "particles {} and {} start {d} apart, beyond the tether length {length}",
                    t.a, t.b
                ),
            ));
        }
        if let Some(first) = tethered.insert((t.a.min(t.b), t.a.max(t.b)), k) {
            return Err(err(
                key("b"),
                format!(
                    "particles {} and {} are already tethered by tethers[{first}]",
                    t.a, t.b
                ),
            ));
        }
        longest = longest.max(length);
        tethers.push(TetherInit {
            a: t.a as u32,
            other: TetherEnd::Particle(t.b as u32),
            length,
        });
    }
    if let Some(c) = &spec.compression {
        world.compression = Some(compression(spec, c, &world, &particles, file)?);
    }
    world.update_reach(longest);
    for w in &world.wall_bindings {
        world.reach = world.reach.max(w.length);
    }
    check_placement(&world, &particles, &spec.generate, file)?;
    if let Space::Box { size, periodic } = world.space {
        for a in 0..3 {
            if periodic[a] && size[a] < 2.0 * world.reach {
                return Err(err(
                    format!("space.box[{a}]"),
                    format!("a periodic box must be at least twice the largest interaction distance ({})", world.reach),
                ));
            }
        }
    }
    Ok(System {
        world: Arc::new(world),
        particles,
        tethers,
        within_upper_models: false,
    })
}

/// The growth law of a `[compression]` table: radii grow from the start time until the
/// packing fraction η = Σ (4/3) π r³ / V reaches `target_eta`, i.e. for
/// ((η_target / η_0)^(1/3) − 1) / rate. Only free spheres in a box grow: tethers, binding,
/// docking and loading have lengths that would not grow with them, and a spherical
/// compartment has no growing-wall law.
fn compression(
    spec: &SceneSpec,
    c: &CompressionSpec,
    world: &World,
    particles: &[ParticleInit],
    file: &str,
) -> Result<crate::tps::world::Compression, SceneError> {
    let err = |key: &str, reason: String| SceneError {
        file: file.to_owned(),
        key: key.to_owned(),
        reason,
    };
    let rate = check_positive(file, "compression.growth_rate", c.growth_rate)?;
    let target = check_positive(file, "compression.target_eta", c.target_eta)?;
    let with = [
        (!spec.tethers.is_empty(), "tethers"),
        (!spec.binding.is_empty(), "binding"),
        (!spec.docking.is_empty(), "docking"),
        (spec.loading.is_some(), "loading"),
        (
            matches!(world.space, Space::Sphere { .. }),
            "a spherical compartment",
        ),
    ];
    if let Some((_, what)) = with.iter().find(|w| w.0) {
        return Err(err(
            "compression",
            format!("growing radii work with free spheres in a box only, not with {what}"),
        ));
    }
    let volume: f64 = particles
        .iter()
        .map(|p| {
            4.0 / 3.0 * std::f64::consts::PI * world.species[p.species as usize].radius.powi(3)
        })
        .sum();
    let eta0 = volume / world.space.volume();
    // The densest sphere packing, π / √18.
    let densest = std::f64::consts::PI / 18f64.sqrt();
    if !(target > eta0 && target < densest) {
        return Err(err(
            "compression.target_eta",
            format!(
                "must lie between the start packing fraction {eta0:.6} and the densest packing {densest:.6}, got {target}"
            ),
        ));
    }
    let duration = ((target / eta0).cbrt() - 1.0) / rate;
    Ok(crate::tps::world::Compression {
        rate,
        start: world.start,
        stop: world.start.plus(duration),
    })
}

/// The per-collision probability and tether off-rate of a binding rule, from whichever of
/// `probability`, `k_on`, `kd`, `off_rate`, `k_off` the scene gives (one way for each side),
/// converted by `tps::kinetics`: `probability` and `off_rate` are TPS's own (per collision,
/// per tether); `k_on`, `k_off` and `kd` are what a binding assay measures.
fn binding_rates(
    world: &World,
    a: u16,
    c: u16,
    sigma: f64,
    b: &BindingSpec,
    file: &str,
    key: &dyn Fn(&str) -> String,
) -> Result<(f64, f64), SceneError> {
    let err = |k: &str, reason: String| SceneError {
        file: file.to_owned(),
        key: key(k),
        reason,
    };
    let opt = |k: &str, v: Option<f64>| v.map(|x| check_nonneg(file, &key(k), x)).transpose();
    let (p, k_on, kd) = (
        opt("probability", b.probability)?,
        opt("k_on", b.k_on)?,
        opt("kd", b.kd)?,
    );
    let (off_rate, k_off) = (opt("off_rate", b.off_rate)?, opt("k_off", b.k_off)?);
    if let Some(p) = p {
        check_probability(file, &key("probability"), p)?;
    }
    if kd == Some(0.0) {
        return Err(err("kd", "must be positive".into()));
    }
    let given: Vec<&str> = [
        ("probability", b.probability),
        ("k_on", b.k_on),
        ("kd", b.kd),
        ("off_rate", b.off_rate),
        ("k_off", b.k_off),
    ]
    .iter()
    .filter(|g| g.1.is_some())
    .map(|g| g.0)
    .collect();
    let over = |k: &str| {
        err(
            k,
            format!(
                "{} over-determine the binding: give the on side as `probability`, `k_on` or `kd`, and the off side as `off_rate` or `k_off` (or `kd` with `k_on`)",
                given.join(", ")
            ),
        )
    };
    if off_rate.is_some() && k_off.is_some() {
        return Err(over("k_off"));
    }
    // What the scene gives: the on side as p or a measured k_on; the off side as the
    // tether's own rate or a measured k_off.
    enum On {
        P(f64),
        Rate(f64),
    }
    let (on, measured_off) = match (p, k_on, kd) {
        (Some(p), None, None) => (On::P(p), k_off),
        (None, Some(k), None) => (On::Rate(k), k_off),
        (None, None, Some(kd)) => match (k_off, off_rate) {
            (Some(off), _) => (On::Rate(off / kd), Some(off)),
            _ => {
                return Err(err(
                    "kd",
                    "kd = k_off / k_on needs the measured `k_off` or `k_on` beside it".into(),
                ))
            }
        },
        (None, Some(k), Some(kd)) if k_off.is_none() && off_rate.is_none() => {
            (On::Rate(k), Some(k * kd))
        }
        (None, None, None) => {
            return Err(err(
                "probability",
                "give the on side: `probability` per collision, `k_on`, or `kd` with `k_off`"
                    .into(),
            ))
        }
        _ => return Err(over(given.last().copied().unwrap_or("kd"))),
    };
    if let (On::P(p), None) = (&on, measured_off) {
        return Ok((*p, off_rate.unwrap_or(0.0)));
    }
    let key_rate = match (&on, b.k_on.is_some()) {
        (On::P(_), _) => "k_off",
        (On::Rate(_), true) => "k_on",
        (On::Rate(_), false) => "kd",
    };
    let mobility = |s: u16| -> Result<Mobility, SceneError> {
        let sp = &world.species[s as usize];
        let ri = sp.ri.ok_or_else(|| {
            err(
                key_rate,
                format!(
                    "converting a rate needs the temperature and diffusion of species '{}': give it random impulses (ri)",
                    sp.name
                ),
            )
        })?;
        Ok(Mobility {
            mass: sp.mass,
            kt: ri.kt,
            diffusion: crate::tps::theory::ri_diffusion_coefficient(
                ri.kt, sp.mass, ri.rate, ri.alpha,
            ),
        })
    };
    let (ma, mc) = (mobility(a)?, mobility(c)?);
    let (p, k_on) = match on {
        On::P(p) => (p, on_rate(p, sigma, ma, mc)),
        On::Rate(k) => {
            let p = binding_probability(k, sigma, ma, mc).map_err(|max| {
                err(
                    key_rate,
                    format!(
                        "k_on = {k} is faster than these species can meet: at most {max} (one tether per collision)"
                    ),
                )
            })?;
            (p, k)
        }
    };
    let off = match measured_off {
        Some(k_off) => tether_off_rate(k_off, k_on, sigma, ma, mc),
        None => off_rate.unwrap_or(0.0),
    };
    Ok((p, off))
}

/// Why no particle of radius `r` can have its centre both in the region of centre `c` and
/// radius `rad` (a generator's `within`) and inside `space`, if none can.
fn region_misses_space(space: &Space, c: DVec3, rad: f64, r: f64) -> Option<String> {
    if rad < r {
        return Some(format!(
            "the region's radius {rad} is smaller than the particles' radius {r}"
        ));
    }
    // The nearest centre the space allows, and what the space is, for the message.
    let (nearest, what) = match *space {
        Space::Sphere { center, radius } => {
            let d = c - center;
            let room = (radius - r).max(0.0);
            let p = if d.length() <= room {
                c
            } else {
                center + d.normalize_or_zero() * room
            };
            (
                p,
                format!(
                    "the compartment (a sphere of centre {} and radius {radius})",
                    show(center)
                ),
            )
        }
        Space::Box { size, periodic } => {
            let p = DVec3::from_array(std::array::from_fn(|a| {
                if periodic[a] {
                    c[a]
                } else {
                    c[a].clamp(r, (size[a] - r).max(r))
                }
            }));
            (p, format!("the box (of size {})", show(size)))
        }
    };
    ((nearest - c).length() > rad - r).then(|| {
        format!(
            "the region (centre {}, radius {rad}) lies outside {what}: no particle of \
             radius {r} fits in both",
            show(c)
        )
    })
}

/// A point as a scene file writes it.
fn show(v: DVec3) -> String {
    format!("[{}, {}, {}]", v.x, v.y, v.z)
}

/// Rejects particles outside the walls and overlapping pairs.
fn check_placement(
    world: &World,
    particles: &[ParticleInit],
    generate: &[GenerateSpec],
    file: &str,
) -> Result<(), SceneError> {
    let err = |key: String, reason: String| SceneError {
        file: file.to_owned(),
        key,
        reason,
    };
    // Particle i of the system comes from `[[particles]]` entry i, or else from a
    // generator, which is the key to name.
    let explicit = particles.len() - generate.iter().map(|g| g.count as usize).sum::<usize>();
    let source = |i: usize| -> String {
        if i < explicit {
            return format!("particles[{i}].position");
        }
        let mut first = explicit;
        for (g, spec) in generate.iter().enumerate() {
            if i < first + spec.count as usize {
                return format!("generate[{g}]");
            }
            first += spec.count as usize;
        }
        unreachable!("particle {i} has a source")
    };
    for (i, p) in particles.iter().enumerate() {
        let sp = &world.species[p.species as usize];
        let r = sp.radius;
        // A mobile particle that fills its compartment along an axis touches both walls at
        // once: any motion is a wall collision now, for ever (and at a sphere's centre the
        // wall has no normal).
        let room = match world.space {
            Space::Box { size, periodic } => (0..3)
                .filter(|&a| !periodic[a])
                .map(|a| size[a] - 2.0 * r)
                .fold(f64::INFINITY, f64::min),
            Space::Sphere { radius, .. } => radius - r,
        };
        if !sp.mass.is_infinite() && room <= 0.0 {
            return Err(err(
                source(i),
                format!(
                    "particle {i} of species '{}' (radius {r}) fills the space and has no room to move",
                    sp.name
                ),
            ));
        }
        let inside = match world.space {
            Space::Box { size, periodic } => {
                (0..3).all(|a| periodic[a] || (p.position[a] >= r && p.position[a] <= size[a] - r))
            }
            Space::Sphere { center, radius } => (p.position - center).length() <= radius - r,
        };
        if !inside {
            return Err(err(
                source(i),
                format!("particle {i} at {} is outside the walls", p.position),
            ));
        }
    }
    // Overlaps, with a spatial hash so that large scenes validate in linear time.
    let wrapped: Vec<DVec3> = particles.iter().map(|p| world.wrap(p.position).0).collect();
    let mut near = super::hash::NeighbourHash::new(world, world.reach);
    for (i, x) in wrapped.iter().enumerate() {
        near.insert(i, *x);
    }
    let mut found = None;
    for (i, x) in wrapped.iter().enumerate() {
        near.for_near(*x, |j| {
            if j > i {
                let d = world
                    .pair(particles[i].species, particles[j].species)
                    .blocking;
                let sep = world.separation(*x, wrapped[j]).length();
                if sep < d * (1.0 - 1e-12) {
                    found = Some((i, j, sep, d));
                    return false;
                }
            }
            true
        });
        if let Some((i, j, sep, d)) = found {
            return Err(err(
                source(j),
                format!("particles {i} and {j} overlap: {sep} apart, blocking distance {d}"),
            ));
        }
    }
    Ok(())
}
