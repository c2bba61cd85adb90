//! Cell-DEVS scene files, runs and their outputs.
//!
//! A scene with a `[celldevs]` table describes a cell space: its grid, border, delay kind and
//! block size, and either the nerve terminal (`[celldevs.pnt]`) or a rule table
//! (`[celldevs.rules]`, with `[celldevs.initial]`). A run writes `series.csv` (counts over
//! time), Figure-3-style snapshots and `stats.json` into the output folder. Unknown keys and
//! impossible values are refused naming the file, the key and the reason.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use serde_json::json;

use super::cell::CellMsg;
use super::delay::DelayKind;
use super::neighbourhood::Neighbourhood;
use super::observe::{grid, totals, Totals};
use super::pnt::{self, ApSchedule, PntLayout, PntRates, PntRule};
use super::rule::{CellState, LocalRule};
use super::space::{Border, CellSpace};
use super::table::{RowText, RuleTable};
use crate::devs::{hex16, Coupled, Engine, NoObserver, Simulator, Time};
use crate::output::{render_cell_grid, write_atomic_bytes, SeriesTable};

pub type CdResult<T> = Result<T, String>;

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    pub celldevs: SpaceSpec,
    #[serde(default)]
    pub output: OutputSpec,
}

fn default_delay() -> String {
    "transport".into()
}
fn default_block() -> [i32; 2] {
    [32, 32]
}
fn default_seed() -> u64 {
    1
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpaceSpec {
    pub width: i32,
    pub height: i32,
    /// `walled` or `wrapped`.
    pub border: String,
    /// The state of the cells beyond a wall (walled borders; PNT spaces use `outside`).
    #[serde(default)]
    pub wall_state: Option<CellState>,
    /// `transport` or `inertial`.
    #[serde(default = "default_delay")]
    pub delay: String,
    /// Cells per block along x and y.
    #[serde(default = "default_block")]
    pub block: [i32; 2],
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Simulated time to run to.
    pub until: f64,
    #[serde(default)]
    pub pnt: Option<PntSpec>,
    #[serde(default)]
    pub rules: Option<RulesSpec>,
    #[serde(default)]
    pub initial: Option<InitialSpec>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PntSpec {
    pub compartment: PntLayout,
    pub rates: PntRates,
    pub action_potentials: ApSchedule,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RulesSpec {
    /// `moore`, `von-neumann` or `offsets`.
    pub neighbourhood: String,
    #[serde(default)]
    pub radius: Option<i32>,
    #[serde(default)]
    pub offsets: Option<Vec<[i32; 2]>>,
    /// States are 0..states.
    pub states: usize,
    pub rows: Vec<RowSpec>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RowSpec {
    /// A state, or an expression (as a string).
    pub result: toml::Value,
    pub delay: f64,
    pub condition: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitialSpec {
    #[serde(default)]
    pub default: CellState,
    /// `[x, y, state]` triples.
    #[serde(default)]
    pub cells: Vec<[i64; 3]>,
}

fn default_every() -> u64 {
    10
}
fn default_scale() -> u32 {
    4
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Generations between rows of `series.csv`.
    #[serde(default = "default_every")]
    pub every: u64,
    /// Times of snapshots (whole generations).
    #[serde(default)]
    pub snapshots: Vec<u64>,
    /// Pixels per cell in snapshots.
    #[serde(default = "default_scale")]
    pub scale: u32,
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            every: default_every(),
            snapshots: Vec::new(),
            scale: default_scale(),
        }
    }
}

/// Whether a scene text is a Cell-DEVS scene (has a top-level `celldevs` table).
pub fn is_celldevs(text: &str) -> bool {
    text.parse::<toml::Table>()
        .is_ok_and(|t| t.get("celldevs").is_some_and(toml::Value::is_table))
}

/// A scene built into what a run needs.
pub struct Model {
    pub file: String,
    pub space: CellSpace,
    pub rule: Arc<dyn LocalRule>,
    pub initial: Vec<CellState>,
    /// `Some` for the nerve terminal.
    pub pnt: Option<PntSpec>,
    pub until: f64,
    pub output: OutputSpec,
}

/// Parses and checks a scene; errors name the file, the key and the reason.
pub fn parse(text: &str, file: &str) -> CdResult<SceneFile> {
    toml::from_str(text).map_err(|e| format!("{file}: {}", e.to_string().trim_end()))
}

/// Builds a parsed scene (with `seed` overriding its seed).
pub fn build(scene: &SceneFile, file: &str, seed: Option<u64>) -> CdResult<Model> {
    let c = &scene.celldevs;
    let err = |key: &str, reason: String| format!("{file}: celldevs.{key}: {reason}");
    let delay = DelayKind::parse(&c.delay)
        .ok_or_else(|| err("delay", format!("'{}': use transport or inertial", c.delay)))?;
    if !(c.until.is_finite() && c.until >= 0.0) {
        return Err(err(
            "until",
            format!("{} is not a finite time >= 0", c.until),
        ));
    }
    if c.width < 1 || c.height < 1 {
        return Err(err(
            "width",
            format!(
                "the grid is {} x {}: both sides must be at least 1",
                c.width, c.height
            ),
        ));
    }
    // The grid's size is checked before any grid is made.
    let shape = CellSpace {
        name: String::new(),
        width: c.width,
        height: c.height,
        border: Border::Wrapped,
        delay: DelayKind::Transport,
        block: (1, 1),
        inputs: Vec::new(),
        seed: 0,
    };
    shape
        .check_size(crate::scene::spec::available_memory())
        .map_err(|e| err(e.key, e.reason))?;
    let (rule, initial, wall): (Arc<dyn LocalRule>, Vec<CellState>, CellState) =
        match (&c.pnt, &c.rules) {
            (Some(_), Some(_)) => {
                return Err(err(
                    "rules",
                    "a scene has [celldevs.pnt] or [celldevs.rules], not both".into(),
                ))
            }
            (None, None) => {
                return Err(err(
                    "pnt",
                    "a scene needs [celldevs.pnt] or [celldevs.rules]".into(),
                ))
            }
            (Some(p), None) => {
                if let Some((k, v)) = p.rates.out_of_range() {
                    return Err(err(
                        &format!("pnt.rates.{k}"),
                        format!("{v} is not a probability in [0, 1]"),
                    ));
                }
                let l = &p.compartment;
                if !(l.radius.is_finite()
                    && l.radius >= 4.0
                    && 2.0 * l.radius <= c.width.min(c.height) as f64)
                {
                    return Err(err(
                        "pnt.compartment.radius",
                        format!(
                            "{} must be at least 4 and fit in the {} x {} grid",
                            l.radius, c.width, c.height
                        ),
                    ));
                }
                if p.action_potentials.interval == 0 && p.action_potentials.count != 1 {
                    return Err(err(
                        "pnt.action_potentials.interval",
                        "0 (one action potential) needs count = 1".into(),
                    ));
                }
                if c.wall_state.is_some() {
                    return Err(err(
                        "wall_state",
                        "a nerve-terminal space is walled by outside cells".into(),
                    ));
                }
                if c.width % 2 != 0 || c.height % 2 != 0 {
                    return Err(err(
                        "width",
                        format!(
                            "{} x {}: the block partition of the movement needs even sides",
                            c.width, c.height
                        ),
                    ));
                }
                let g = pnt::initial_grid(c.width, c.height, l, seed.unwrap_or(c.seed))
                    .map_err(|e| err("pnt.compartment", e))?;
                let rule = PntRule {
                    rates: p.rates,
                    width: c.width,
                    height: c.height,
                };
                (Arc::new(rule), g, pnt::OUTSIDE)
            }
            (None, Some(r)) => {
                let nb = match r.neighbourhood.as_str() {
                    "moore" => Neighbourhood::moore(r.radius.unwrap_or(1)),
                    "von-neumann" => Neighbourhood::von_neumann(r.radius.unwrap_or(1)),
                    "offsets" => {
                        let list: Vec<(i32, i32)> = r
                            .offsets
                            .as_ref()
                            .ok_or_else(|| {
                                err(
                                    "rules.offsets",
                                    "neighbourhood = \"offsets\" needs a list of [dx, dy]".into(),
                                )
                            })?
                            .iter()
                            .map(|o| (o[0], o[1]))
                            .collect();
                        Neighbourhood::offsets(&list)
                    }
                    other => {
                        return Err(err(
                            "rules.neighbourhood",
                            format!("'{other}': use moore, von-neumann or offsets"),
                        ))
                    }
                }
                .map_err(|e| err("rules.neighbourhood", e.0))?;
                if r.states < 1 || r.states > 1 << 15 {
                    return Err(err(
                        "rules.states",
                        format!("{} is outside 1..=32768", r.states),
                    ));
                }
                let rows: Vec<RowText> = r
                    .rows
                    .iter()
                    .enumerate()
                    .map(|(i, row)| {
                        let result = match &row.result {
                            toml::Value::Integer(v) => Ok(v.to_string()),
                            toml::Value::String(s) => Ok(s.clone()),
                            other => Err(err(
                                &format!("rules.rows[{i}].result"),
                                format!("{other} is neither a state nor an expression"),
                            )),
                        }?;
                        Ok(RowText {
                            result,
                            delay: row.delay,
                            condition: row.condition.clone(),
                        })
                    })
                    .collect::<CdResult<_>>()?;
                let table = RuleTable::new(nb, r.states, &rows)
                    .map_err(|e| err(&format!("rules.rows[{}].{}", e.row, e.field), e.reason))?;
                let init = c.initial.clone().unwrap_or(InitialSpec {
                    default: 0,
                    cells: Vec::new(),
                });
                let states = r.states as i64;
                if init.default as i64 >= states {
                    return Err(err(
                        "initial.default",
                        format!(
                            "state {} is out of range: states are 0..{}",
                            init.default,
                            states - 1
                        ),
                    ));
                }
                let mut g = vec![init.default; (c.width * c.height) as usize];
                for (i, &[x, y, s]) in init.cells.iter().enumerate() {
                    if !(0..c.width as i64).contains(&x) || !(0..c.height as i64).contains(&y) {
                        return Err(err(
                            &format!("initial.cells[{i}]"),
                            format!("({x}, {y}) is outside the {} x {} grid", c.width, c.height),
                        ));
                    }
                    if !(0..states).contains(&s) {
                        return Err(err(
                            &format!("initial.cells[{i}]"),
                            format!("state {s} is out of range: states are 0..{}", states - 1),
                        ));
                    }
                    g[(y * c.width as i64 + x) as usize] = s as CellState;
                }
                let wall = c.wall_state.unwrap_or(0);
                if wall as i64 >= states {
                    return Err(err(
                        "wall_state",
                        format!("state {wall} is out of range: states are 0..{}", states - 1),
                    ));
                }
                (Arc::new(table), g, wall)
            }
        };
    let border = match c.border.as_str() {
        "walled" => Border::Walled(wall),
        "wrapped" => Border::Wrapped,
        other => return Err(err("border", format!("'{other}': use walled or wrapped"))),
    };
    if c.pnt.is_some() && border == Border::Wrapped {
        return Err(err("border", "a nerve-terminal space is walled".into()));
    }
    let space = CellSpace {
        name: "space".into(),
        width: c.width,
        height: c.height,
        border,
        delay,
        block: (c.block[0], c.block[1]),
        inputs: if c.pnt.is_some() {
            vec!["action_potential".into()]
        } else {
            Vec::new()
        },
        seed: seed.unwrap_or(c.seed),
    };
    space
        .check(rule.as_ref(), crate::scene::spec::available_memory())
        .map_err(|e| err(e.key, e.reason))?;
    if scene.output.every == 0 {
        return Err(format!(
            "{file}: output.every: must be at least 1 generation"
        ));
    }
    Ok(Model {
        file: file.to_owned(),
        space,
        rule,
        initial,
        pnt: c.pnt.clone(),
        until: c.until,
        output: scene.output.clone(),
    })
}

/// The engine's threshold for a cell space: a block's transition costs its active cells'
/// rule evaluations (tens of ns each), far above the parallel phase's cost per item, so
/// phases of two or more blocks pay (`devs::parallel::threshold_for_work` with a quarter of
/// a block's cells at 40 ns).
pub fn parallel_threshold(space: &CellSpace) -> usize {
    let cells = (space.block.0 as f64) * (space.block.1 as f64);
    crate::devs::parallel::threshold_for_work(cells / 4.0 * 40.0)
}

/// The simulator of a model: the space (its blocks first in the flattened order) and, for
/// the nerve terminal, the action-potential source coupled to its input.
pub fn simulator(m: &Model, engine: Engine) -> CdResult<Simulator<CellMsg>> {
    let space = m
        .space
        .build(m.rule.clone(), &m.initial, Time::ZERO)
        .map_err(|e| format!("{}: {e}", m.file))?;
    let root = match &m.pnt {
        Some(p) => {
            let mut root = Coupled::new("pnt");
            root.add_coupled(space);
            root.add_atomic("action", pnt::Action::new(p.action_potentials));
            root.ic("action", "out", "space", "action_potential");
            root
        }
        None => space,
    };
    let engine = match engine {
        Engine::Parallel { threads, .. } => Engine::Parallel {
            threads,
            threshold: parallel_threshold(&m.space),
        },
        e => e,
    };
    let mut sim = Simulator::new(root, engine).map_err(|e| format!("{}: {e}", m.file))?;
    sim.enable_trace(false);
    // Rules with zero delays may cascade within an instant, but a cell that changes more
    // than a few times in one is a zero-time loop: stop it with the kernel's livelock error.
    sim.set_livelock_bound(4 * m.space.cells() + 1024);
    Ok(sim)
}

/// The columns of a model's `series.csv`.
pub fn series_columns(m: &Model) -> Vec<String> {
    match &m.pnt {
        Some(_) => [
            "t",
            "free_synapsin",
            "bound_synapsin",
            "synapsin_without_affinity",
            "free_vesicles",
            "vesicles_in_clusters",
            "largest_cluster",
            "docked_vesicles",
            "released_total",
            "action_potentials",
        ]
        .map(String::from)
        .to_vec(),
        None => std::iter::once("t".to_owned())
            .chain((0..m.rule.state_count()).map(|s| format!("state_{s}")))
            .collect(),
    }
}

/// Cells per content (the parity bit folded in) of a nerve-terminal space.
pub fn pnt_contents(t: &Totals) -> [u64; 16] {
    let mut c = [0u64; 16];
    for (s, n) in t.counts.iter().enumerate() {
        c[pnt::content(s as CellState) as usize] += n;
    }
    c
}

/// Vesicles released so far: entries into the fused state.
pub fn released(t: &Totals) -> u64 {
    t.entered
        .iter()
        .enumerate()
        .filter(|(s, _)| pnt::content(*s as CellState) == pnt::FUSED)
        .map(|(_, n)| n)
        .sum()
}

/// The largest cluster (vesicles in one 8-connected group of bound cells) and the vesicles
/// next to the active zone.
fn clusters_and_docked(g: &[CellState], w: i32, h: i32) -> (u64, u64) {
    let c = |x: i32, y: i32| {
        if (0..w).contains(&x) && (0..h).contains(&y) {
            pnt::content(g[(y * w + x) as usize])
        } else {
            pnt::OUTSIDE
        }
    };
    let bound = |s| s == pnt::VESICLE_BOUND || s == pnt::SYNAPSIN_BOUND;
    let mut seen = vec![false; g.len()];
    let mut largest = 0;
    let mut docked = 0;
    let mut stack = Vec::new();
    for y in 0..h {
        for x in 0..w {
            let here = c(x, y);
            if pnt::is_vesicle(here)
                && (-1..=1).any(|dy| (-1..=1).any(|dx| c(x + dx, y + dy) == pnt::ACTIVE_ZONE))
            {
                docked += 1;
            }
            let i = (y * w + x) as usize;
            if seen[i] || !bound(here) {
                continue;
            }
            seen[i] = true;
            stack.push((x, y));
            let mut vesicles = 0;
            while let Some((px, py)) = stack.pop() {
                if c(px, py) == pnt::VESICLE_BOUND {
                    vesicles += 1;
                }
                for dy in -1..=1 {
                    for dx in -1..=1 {
                        let (qx, qy) = (px + dx, py + dy);
                        if bound(c(qx, qy)) && !seen[(qy * w + qx) as usize] {
                            seen[(qy * w + qx) as usize] = true;
                            stack.push((qx, qy));
                        }
                    }
                }
            }
            largest = largest.max(vesicles);
        }
    }
    (largest, docked)
}

/// One row of `series.csv` at time `t`.
pub fn series_row(m: &Model, sim: &Simulator<CellMsg>, t: f64) -> Vec<f64> {
    let tot = totals(sim, &m.space, 0);
    match &m.pnt {
        Some(p) => {
            let c = pnt_contents(&tot);
            let g = grid(sim, &m.space, 0);
            let (largest, docked) = clusters_and_docked(&g, m.space.width, m.space.height);
            let s = &p.action_potentials;
            let aps = s.count_by(t);
            vec![
                t,
                (c[pnt::SYNAPSIN as usize] + c[pnt::SYNAPSIN_PHOSPHORYLATED as usize]) as f64,
                c[pnt::SYNAPSIN_BOUND as usize] as f64,
                c[pnt::SYNAPSIN_PHOSPHORYLATED as usize] as f64,
                c[pnt::VESICLE as usize] as f64,
                c[pnt::VESICLE_BOUND as usize] as f64,
                largest as f64,
                docked as f64,
                released(&tot) as f64,
                aps as f64,
            ]
        }
        None => std::iter::once(t)
            .chain(tot.counts.iter().map(|&n| n as f64))
            .collect(),
    }
}

/// Colours of Figure 3: vesicles black, synapsin light grey (bound darker, without affinity
/// lighter), membrane grey, active zone red, fusing vesicles orange.
fn pnt_color(s: CellState) -> [u8; 3] {
    match pnt::content(s) {
        pnt::VESICLE | pnt::VESICLE_BOUND => [0, 0, 0],
        pnt::SYNAPSIN => [185, 185, 185],
        pnt::SYNAPSIN_BOUND => [140, 140, 140],
        pnt::SYNAPSIN_PHOSPHORYLATED => [215, 215, 230],
        pnt::FUSED => [240, 140, 20],
        pnt::MEMBRANE => [90, 90, 90],
        pnt::ACTIVE_ZONE => [200, 30, 30],
        pnt::OUTSIDE => [255, 255, 255],
        _ => [250, 250, 250],
    }
}

fn table_color(s: CellState, states: usize) -> [u8; 3] {
    let v = 255 - (s as usize * 255 / states.saturating_sub(1).max(1)) as u8;
    [v, v, v]
}

/// Writes the snapshot of the space at time `t` to `path`.
pub fn write_snapshot(m: &Model, sim: &Simulator<CellMsg>, t: f64, path: &Path) -> CdResult<()> {
    let g = grid(sim, &m.space, 0);
    let states = m.rule.state_count();
    let colors: Vec<[u8; 3]> = g
        .iter()
        .map(|&s| {
            if m.pnt.is_some() {
                pnt_color(s)
            } else {
                table_color(s, states)
            }
        })
        .collect();
    render_cell_grid(
        path,
        m.space.width as u32,
        m.space.height as u32,
        &colors,
        m.output.scale,
        &format!("t = {t}"),
    )
    .map_err(|e| e.to_string())
}

/// How a run goes.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub engine: Engine,
    pub until: Option<f64>,
    pub out: Option<PathBuf>,
    pub stats: Option<PathBuf>,
    pub quiet: bool,
    pub stop: Option<Arc<AtomicBool>>,
}

/// What a run gives.
pub struct RunResult {
    pub series: SeriesTable,
    pub stats: serde_json::Value,
    pub trace_hash: u64,
    pub totals: Totals,
    pub interrupted: bool,
}

/// Runs a model to its end, sampling the series every `output.every` generations, and
/// writes its outputs if `out` is given.
pub fn run(m: &Model, o: &RunOptions) -> CdResult<RunResult> {
    let until = o.until.unwrap_or(m.until);
    if !(until.is_finite() && until >= 0.0) {
        return Err(format!("--until: {until} is not a finite time >= 0"));
    }
    let mut sim = simulator(m, o.engine)?;
    let base = totals(&sim, &m.space, 0).updates;
    let mut series = SeriesTable::new(series_columns(m));
    let mut shots: Vec<u64> = m.output.snapshots.clone();
    shots.sort_unstable();
    shots.dedup();
    let mut marks: Vec<u64> = (0..=until as u64)
        .step_by(m.output.every as usize)
        .collect();
    marks.extend(shots.iter().copied().filter(|&s| s as f64 <= until));
    marks.sort_unstable();
    marks.dedup();
    let mut snapshot_files = Vec::new();
    let start = Instant::now();
    let mut interrupted = false;
    let mut sampled = 0.0;
    for &t in &marks {
        if o.stop.as_ref().is_some_and(|s| s.load(Ordering::Relaxed)) {
            interrupted = true;
            break;
        }
        let tt = Time::new(t as f64).map_err(|e| e.to_string())?;
        sim.run_until(tt, &mut NoObserver)
            .map_err(|e| format!("{}: at t = {t}: {e}", m.file))?;
        if let Some(b) = totals(&sim, &m.space, 0).bad {
            return Err(format!(
                "{}: the rule gave cell ({}, {}) state {} at t = {}: states are 0..{}",
                m.file,
                b.x,
                b.y,
                b.state,
                b.time,
                m.rule.state_count() - 1
            ));
        }
        if t % m.output.every == 0 {
            series.push(series_row(m, &sim, t as f64));
        }
        if let (Some(out), true) = (&o.out, shots.binary_search(&t).is_ok()) {
            let path = out.join(format!("snapshot_{t:06}.png"));
            write_snapshot(m, &sim, t as f64, &path)?;
            snapshot_files.push(path.display().to_string());
        }
        sampled = t as f64;
    }
    if !interrupted && (until as u64) as f64 != until {
        let tt = Time::new(until).map_err(|e| e.to_string())?;
        sim.run_until(tt, &mut NoObserver)
            .map_err(|e| format!("{}: {e}", m.file))?;
        sampled = until;
    }
    let wall = start.elapsed().as_secs_f64();
    let tot = totals(&sim, &m.space, 0);
    let hash = sim.trace().map_or(0, |t| t.hash());
    let updates = tot.updates - base;
    let threshold = match o.engine {
        Engine::Parallel { .. } => Some(parallel_threshold(&m.space)),
        Engine::Sequential => None,
    };
    let (nx, ny) = m.space.blocks();
    let stats = json!({
        "scene": m.file,
        "engine": if threshold.is_some() { "parallel" } else { "sequential" },
        "threads": sim.threads(),
        "threshold": threshold,
        "until": sampled,
        "interrupted": interrupted,
        "grid": [m.space.width, m.space.height],
        "blocks": nx * ny,
        "cell_updates": updates,
        "cell_updates_per_second": updates as f64 / wall.max(1e-9),
        "wall_seconds": wall,
        "kernel_transitions": sim.stats().transitions(),
        "parallel_phases": sim.stats().parallel_phases,
        "trace_hash": hex16(hash),
        "change_digest": hex16(tot.change_digest),
        "counts": tot.counts,
    });
    if let Some(out) = &o.out {
        series
            .write_csv(&out.join("series.csv"))
            .map_err(|e| e.to_string())?;
        let mut s = stats.clone();
        s["snapshots"] = json!(snapshot_files);
        let text = serde_json::to_string_pretty(&s).map_err(|e| e.to_string())? + "\n";
        write_atomic_bytes(&out.join("stats.json"), text.as_bytes()).map_err(|e| e.to_string())?;
    }
    if let Some(path) = &o.stats {
        let text = serde_json::to_string_pretty(&stats).map_err(|e| e.to_string())? + "\n";
        write_atomic_bytes(path, text.as_bytes()).map_err(|e| e.to_string())?;
    }
    Ok(RunResult {
        series,
        stats,
        trace_hash: hash,
        totals: tot,
        interrupted,
    })
}
