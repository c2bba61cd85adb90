//! DEVStone (Glinsky & Wainer 2005; HOmod from Risco-Martín et al. 2017): the synthetic
//! benchmark family LI, HI, HO and HOmod, built over the kernel in `devs/`, with optional
//! busy-work per transition, and [`run_devstone`], which runs one and reports its counts,
//! wall-clock time and kernel trace hash (what `tps-devs devstone` prints).

mod build;
mod models;

use std::fmt;
use std::str::FromStr;
use std::time::Instant;

use serde::Serialize;

use crate::devs::{DevsError, Engine, NoObserver, Simulator};

pub use build::build;
pub use models::{busy_work, Atom, Msg, Seeder};

/// The four DEVStone structures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ModelKind {
    Li,
    Hi,
    Ho,
    HoMod,
}

impl ModelKind {
    pub const ALL: [ModelKind; 4] = [
        ModelKind::Li,
        ModelKind::Hi,
        ModelKind::Ho,
        ModelKind::HoMod,
    ];

    /// The name DEVStone papers use: `LI`, `HI`, `HO`, `HOmod`.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Li => "LI",
            ModelKind::Hi => "HI",
            ModelKind::Ho => "HO",
            ModelKind::HoMod => "HOmod",
        }
    }

    /// Atomic models of the benchmark proper (the seeder not included).
    pub fn atoms(self, width: usize, depth: usize) -> u128 {
        let (w, d) = (width as u128, depth as u128);
        let per_level = match self {
            ModelKind::Li | ModelKind::Hi | ModelKind::Ho => w.saturating_sub(1),
            ModelKind::HoMod => w.saturating_sub(1) + w * w.saturating_sub(1) / 2,
        };
        per_level * d.saturating_sub(1) + 1
    }
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ModelKind {
    type Err = DevstoneError;

    /// Case-insensitive: `li`, `HI`, `ho`, `HOmod`, `homod`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ModelKind::ALL
            .into_iter()
            .find(|k| k.name().eq_ignore_ascii_case(s))
            .ok_or_else(|| DevstoneError::UnknownModel(s.to_owned()))
    }
}

/// Which kernel engine runs the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EngineKind {
    #[default]
    Sequential,
    Parallel,
}

impl EngineKind {
    pub fn name(self) -> &'static str {
        match self {
            EngineKind::Sequential => "sequential",
            EngineKind::Parallel => "parallel",
        }
    }
}

impl FromStr for EngineKind {
    type Err = DevstoneError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "sequential" | "seq" => Ok(EngineKind::Sequential),
            "parallel" | "par" => Ok(EngineKind::Parallel),
            _ => Err(DevstoneError::UnknownEngine(s.to_owned())),
        }
    }
}

/// Depth beyond which the kernel's recursive flattening could exhaust a thread's stack.
pub const MAX_DEPTH: usize = 1000;
/// Atoms beyond which a model would not fit in memory with its names and routes.
pub const MAX_ATOMS: u128 = 20_000_000;
/// More threads than this is a typo, not a machine.
pub const MAX_THREADS: usize = 1024;

/// What to run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DevstoneConfig {
    pub model: ModelKind,
    pub width: usize,
    pub depth: usize,
    pub engine: EngineKind,
    /// Threads of the parallel engine; `None` is the machine's available cores.
    pub threads: Option<usize>,
    /// Active-set size from which the parallel engine uses its workers; `None` picks the
    /// kernel's default, weighed by the busy-work (see [`DevstoneConfig::kernel_engine`]).
    pub threshold: Option<usize>,
    /// Busy-work iterations per internal and per external transition.
    pub int_work: u64,
    pub ext_work: u64,
    /// Record the kernel trace (its hash goes in the report).
    pub trace: bool,
}

impl DevstoneConfig {
    pub fn new(model: ModelKind, width: usize, depth: usize) -> Self {
        DevstoneConfig {
            model,
            width,
            depth,
            engine: EngineKind::Sequential,
            threads: None,
            threshold: None,
            int_work: 0,
            ext_work: 0,
            trace: true,
        }
    }

    /// Checks the shape and engine settings; every failure is a [`DevstoneError`].
    pub fn validate(&self) -> Result<(), DevstoneError> {
        if self.width == 0 {
            return Err(DevstoneError::ZeroWidth);
        }
        if self.depth == 0 {
            return Err(DevstoneError::ZeroDepth);
        }
        if self.depth > MAX_DEPTH {
            return Err(DevstoneError::TooDeep(self.depth));
        }
        let atoms = self.model.atoms(self.width, self.depth);
        if atoms > MAX_ATOMS {
            return Err(DevstoneError::TooLarge {
                model: self.model,
                width: self.width,
                depth: self.depth,
                atoms,
            });
        }
        match self.threads {
            Some(0) => return Err(DevstoneError::BadThreads(0)),
            Some(n) if n > MAX_THREADS => return Err(DevstoneError::BadThreads(n)),
            _ => {}
        }
        Ok(())
    }

    /// The kernel engine this configuration asks for. Without an explicit threshold the
    /// parallel engine's threshold is weighed by the busy-work per transition, since heavier
    /// transitions pay for the workers at smaller active sets (none at all without work, on
    /// the reference machine: see `devs::parallel::threshold_for_work`).
    pub fn kernel_engine(&self) -> Engine {
        match self.engine {
            EngineKind::Sequential => Engine::Sequential,
            EngineKind::Parallel => {
                let threads = self.threads.unwrap_or_else(devs_sync::default_threads);
                let work = self.int_work.max(self.ext_work);
                let threshold = self.threshold.unwrap_or_else(|| {
                    crate::devs::parallel::threshold_for_work(work as f64 * WORK_NS_PER_ITER)
                });
                Engine::Parallel { threads, threshold }
            }
        }
    }

    /// The parallel engine's threshold for λ phases: the explicit threshold if one is given
    /// (so that a test can force every phase onto the workers), else never, because a
    /// DEVStone λ only emits a number and does no busy-work, so it never pays for threads.
    pub fn output_threshold(&self) -> usize {
        self.threshold.unwrap_or(usize::MAX)
    }
}

/// Nanoseconds per busy-work iteration on the reference machine (1.15 ns measured as the
/// difference of HO 100x100 runs with 0 and 100 iterations); only used to weigh the
/// parallel threshold, never for results.
pub const WORK_NS_PER_ITER: f64 = 1.15;

/// Why a DEVStone run could not start or finish.
#[derive(Debug, Clone, PartialEq)]
pub enum DevstoneError {
    ZeroWidth,
    ZeroDepth,
    TooDeep(usize),
    TooLarge {
        model: ModelKind,
        width: usize,
        depth: usize,
        atoms: u128,
    },
    BadThreads(usize),
    UnknownModel(String),
    UnknownEngine(String),
    Devs(DevsError),
}

impl fmt::Display for DevstoneError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DevstoneError::ZeroWidth => write!(f, "width must be at least 1"),
            DevstoneError::ZeroDepth => write!(f, "depth must be at least 1"),
            DevstoneError::TooDeep(d) => write!(f, "depth {d} is above the limit of {MAX_DEPTH}"),
            DevstoneError::TooLarge {
                model,
                width,
                depth,
                atoms,
            } => write!(
                f,
                "{model} {width}x{depth} has {atoms} atomic models, above the limit of {MAX_ATOMS}"
            ),
            DevstoneError::BadThreads(n) => {
                write!(f, "thread count {n} is not in 1..={MAX_THREADS}")
            }
            DevstoneError::UnknownModel(s) => write!(
                f,
                "unknown DEVStone model '{s}' (expected one of LI, HI, HO, HOmod)"
            ),
            DevstoneError::UnknownEngine(s) => write!(
                f,
                "unknown engine '{s}' (expected 'sequential' or 'parallel')"
            ),
            DevstoneError::Devs(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for DevstoneError {}

impl From<DevsError> for DevstoneError {
    fn from(e: DevsError) -> Self {
        DevstoneError::Devs(e)
    }
}

/// The counts DEVStone defines, summed over its atoms (the seeder not included). A
/// confluent transition counts as one internal plus one external, as in the papers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Counts {
    pub internal_transitions: u64,
    pub external_transitions: u64,
    pub events: u64,
}

/// One run's result; [`DevstoneReport::to_json_line`] is what the command line prints.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DevstoneReport {
    pub model: String,
    pub width: usize,
    pub depth: usize,
    pub engine: String,
    pub threads: usize,
    /// Active-set sizes from which the parallel engine ran transitions and λ on its workers;
    /// null if there is none (the sequential engine, or a threshold that turned them off).
    pub threshold: Option<usize>,
    pub output_threshold: Option<usize>,
    /// The parallel engine's use of its workers: when they run, or why they never did.
    pub workers: Option<String>,
    pub int_work: u64,
    pub ext_work: u64,
    pub atoms: u64,
    pub internal_transitions: u64,
    pub external_transitions: u64,
    /// Input values received by the atoms.
    pub events: u64,
    /// Steps (time, micro-step) the kernel ran, and how many of their phases ran on workers.
    pub steps: u64,
    pub parallel_phases: u64,
    /// Wall-clock seconds of the simulation phase only (not building or flattening).
    pub seconds: f64,
    /// Kernel trace hash (16 hex digits), null when tracing was off.
    pub trace_hash: Option<String>,
}

impl DevstoneReport {
    pub fn to_json_line(&self) -> String {
        // A struct of plain fields always serialises.
        serde_json::to_string(self).expect("a DevstoneReport serialises")
    }
}

/// Builds, flattens and initialises the model of `cfg`, ready to run (tracing if asked).
pub fn simulator(cfg: &DevstoneConfig) -> Result<Simulator<Msg>, DevstoneError> {
    cfg.validate()?;
    let root = build(cfg.model, cfg.width, cfg.depth, cfg.int_work, cfg.ext_work);
    let mut sim = Simulator::new(root, cfg.kernel_engine())?;
    sim.set_parallel_output_threshold(cfg.output_threshold());
    if cfg.trace {
        sim.enable_trace(false);
    }
    Ok(sim)
}

/// DEVStone's counts read off the atoms of a simulator built by [`simulator`].
pub fn counts(sim: &Simulator<Msg>) -> Counts {
    let mut c = Counts::default();
    for i in 0..sim.flat().len() {
        if let Some(a) = sim.model::<Atom>(i) {
            c.internal_transitions += a.internals;
            c.external_transitions += a.externals;
            c.events += a.events;
        }
    }
    c
}

/// Runs one DEVStone model to the end and reports it.
pub fn run_devstone(cfg: &DevstoneConfig) -> Result<DevstoneReport, DevstoneError> {
    let mut sim = simulator(cfg)?;
    let start = Instant::now();
    sim.run(&mut NoObserver)?;
    let seconds = start.elapsed().as_secs_f64();
    let c = counts(&sim);
    let threshold = match cfg.kernel_engine() {
        Engine::Parallel { threshold, .. } => Some(threshold),
        Engine::Sequential => None,
    };
    let output_threshold = threshold.map(|_| cfg.output_threshold());
    let never = |t: Option<usize>| t.filter(|&t| t != usize::MAX);
    let work = cfg.int_work.max(cfg.ext_work);
    let workers = match (threshold, cfg.threshold) {
        (None, _) => None,
        (Some(_), _) if sim.threads() == 1 => Some("off: one thread".to_owned()),
        (Some(usize::MAX), Some(_)) => Some("off: the threshold given is never reached".into()),
        (Some(usize::MAX), None) => Some(format!(
            "off: the measured threshold turned them off: transitions with {work} busy-work \
             iterations (about {:.0} ns) gain nothing on two threads of the reference machine \
             (devs::parallel::threshold_for_work); give --threshold to force them",
            work as f64 * WORK_NS_PER_ITER
        )),
        (Some(t), _) => Some(format!(
            "transition phases of {t} or more active models (λ phases: {})",
            never(output_threshold).map_or(
                "never: a DEVStone λ does no busy-work".to_owned(),
                |o| format!("{o} or more")
            )
        )),
    };
    Ok(DevstoneReport {
        model: cfg.model.name().to_owned(),
        width: cfg.width,
        depth: cfg.depth,
        engine: cfg.engine.name().to_owned(),
        threads: sim.threads(),
        threshold: never(threshold),
        output_threshold: never(output_threshold),
        workers,
        int_work: cfg.int_work,
        ext_work: cfg.ext_work,
        atoms: cfg.model.atoms(cfg.width, cfg.depth) as u64,
        internal_transitions: c.internal_transitions,
        external_transitions: c.external_transitions,
        events: c.events,
        steps: sim.stats().steps,
        parallel_phases: sim.stats().parallel_phases,
        seconds,
        trace_hash: sim.trace().map(|t| t.hash_hex()),
    })
}
