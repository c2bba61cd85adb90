//! The `tps-devs` command line: parses arguments and calls the library, nothing more.
//!
//! Each subcommand is one variant of [`Command`] and one arm in [`run`]. Exit status: 0 on
//! success (and when stdout's reader has gone away, as `| head` does), 1 for a run that
//! fails (a bad scene or checkpoint file, an error while running or writing), 2 for a wrong
//! command line, 130 for a run stopped by Ctrl-C or SIGTERM. Errors go to stderr.

use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

use tps_devs::devstone::{self, DevstoneConfig, EngineKind, ModelKind};

/// The system allocator with huge pages for the large particle arrays of 10^6-particle
/// scenes (the `huge-pages` crate says why and what it measured).
#[global_allocator]
static ALLOCATOR: huge_pages::HugePageAlloc = huge_pages::HugePageAlloc;

#[derive(Parser)]
#[command(
    name = "tps-devs",
    version,
    about = "A Parallel DEVS engine and the models built on it"
)]
struct Cli {
    /// Without a subcommand, runs the default nerve-terminal scene into `out/`.
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Runs a DEVStone benchmark model and prints its counts and time as one JSON line.
    Devstone(DevstoneArgs),
    /// Runs a scene file (TPS, PNT if it has a [pnt] table, Cell-DEVS if it has a
    /// [celldevs] table) and writes its outputs.
    Run(RunCli),
    /// Continues a run (TPS or PNT) from a checkpoint file to its goal (or the one given);
    /// stats cover the whole run.
    Resume(ResumeCli),
    /// Writes a scene to stdout: `gas` (periodic hard spheres) or `pnt` (the default PNT).
    #[command(subcommand)]
    Scene(SceneCmd),
    /// Times a scene: `gas`, `pnt` or `celldevs`, printing one JSON line.
    #[command(subcommand)]
    Bench(BenchCmd),
    /// Runs a PNT scene for each value of one key and several seeds; writes sweep.csv
    /// (docked vesicles before the first action potential, release at each of the first ten
    /// action potentials and per action potential, synapsin binding: means and 95% intervals
    /// over at least two seeds) and a plot; for a Cell-DEVS scene,
    /// sweep.csv (release per action potential) and release.png (cumulative release).
    Sweep(SweepCli),
    /// Work-precision report: error against run time for a knob (restitution, overdamped,
    /// brownian, window, brownian-pnt); writes accuracy.csv and log–log plots.
    Accuracy(AccuracyCli),
}

#[derive(Args)]
struct AccuracyCli {
    /// restitution, overdamped, brownian, window or brownian-pnt.
    suite: String,
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: std::path::PathBuf,
    /// Small systems and short runs (seconds per suite).
    #[arg(long)]
    quick: bool,
    /// No progress lines on stderr.
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct SweepCli {
    /// The scene file (TOML, with a [pnt] table).
    scene: std::path::PathBuf,
    /// Dotted path into the scene, list entries by index: `generate.1.count`.
    #[arg(long)]
    param: String,
    /// Comma-separated values: `100,300,600`.
    #[arg(long)]
    values: String,
    /// Seeds per value: the scene's seed plus 0..K−1.
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// Simulated time of each run [default: the scene's pnt.until]; a warning says when no
    /// action potential fires before it.
    #[arg(long, allow_negative_numbers = true)]
    until: Option<f64>,
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: std::path::PathBuf,
    /// Worker threads [default: available cores].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
    threads: Option<u32>,
    /// No progress lines on stderr (warnings still).
    #[arg(long)]
    quiet: bool,
}

#[derive(Args)]
struct RunCli {
    /// The scene file (TOML).
    scene: std::path::PathBuf,
    #[command(flatten)]
    opts: RunOpts,
}

#[derive(Args)]
struct RunOpts {
    /// sequential; parallel (the sector engine, same trace); auto (the sector engine where
    /// it pays, else sequential, saying why).
    #[arg(long, default_value = "sequential", value_parser = ["sequential", "parallel", "auto"])]
    engine: String,
    /// Worker threads of the parallel engine [default: available cores].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
    threads: Option<u32>,
    /// Simulated time to run after warm-up [PNT default: the scene's pnt.until].
    #[arg(long, allow_negative_numbers = true, conflicts_with = "events")]
    until: Option<f64>,
    /// Physics events to run after warm-up (TPS scenes) [default: 100000 without --until].
    #[arg(long)]
    events: Option<u64>,
    /// Physics events to simulate before statistics start (TPS scenes).
    #[arg(long, default_value_t = 0)]
    warmup: u64,
    /// Overrides the scene's seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: std::path::PathBuf,
    /// Also write the stats JSON here.
    #[arg(long)]
    stats: Option<std::path::PathBuf>,
    /// Write the physics trace (binary, documented in tps::observe) here.
    #[arg(long)]
    trace: Option<std::path::PathBuf>,
    /// No progress bar or summary on stderr.
    #[arg(long)]
    quiet: bool,
    /// PNT scenes: write trajectory.xyz with a frame every T of simulated time.
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    xyz_every: Option<f64>,
    /// Write a checkpoint at every multiple of T of simulated time (TPS and PNT scenes).
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    checkpoint_every: Option<f64>,
    /// Folder of the checkpoints [default: OUT/checkpoints].
    #[arg(long, value_name = "DIR")]
    checkpoint: Option<std::path::PathBuf>,
    /// Run even if the outputs asked for are estimated to fill more than 10 GiB or 90% of
    /// the free disk.
    #[arg(long)]
    force: bool,
}

#[derive(Args)]
struct ResumeCli {
    /// The checkpoint file.
    checkpoint_file: std::path::PathBuf,
    /// Simulated time after warm-up the whole run goes to (as `run --until`).
    #[arg(long, conflicts_with = "events", allow_negative_numbers = true)]
    until: Option<f64>,
    /// Physics events after warm-up the whole run goes to (as `run --events`).
    #[arg(long)]
    events: Option<u64>,
    /// Output folder [default: the run's].
    #[arg(long)]
    out: Option<std::path::PathBuf>,
    /// Also write the stats JSON here.
    #[arg(long)]
    stats: Option<std::path::PathBuf>,
    /// Write further checkpoints at every T of simulated time from the resume.
    #[arg(long, value_name = "T", allow_negative_numbers = true)]
    checkpoint_every: Option<f64>,
    /// Folder of further checkpoints [default: the run's].
    #[arg(long, value_name = "DIR")]
    checkpoint: Option<std::path::PathBuf>,
    /// No progress bar or summary on stderr.
    #[arg(long)]
    quiet: bool,
    /// Run even if the outputs asked for are estimated to fill more than 10 GiB or 90% of
    /// the free disk.
    #[arg(long)]
    force: bool,
}

impl RunOpts {
    fn args(&self) -> tps_devs::app::RunArgs {
        tps_devs::app::RunArgs {
            stop: None,
            engine: self.engine.clone(),
            threads: self.threads.map(|t| t as usize),
            until: self.until,
            events: self.events,
            warmup: self.warmup,
            seed: self.seed,
            out: self.out.clone(),
            stats: self.stats.clone(),
            trace: self.trace.clone(),
            quiet: self.quiet,
            xyz_every: self.xyz_every,
            checkpoint_every: self.checkpoint_every,
            checkpoint: self.checkpoint.clone(),
            force: self.force,
        }
    }
}

#[derive(Args)]
struct GasCli {
    /// Number of particles.
    #[arg(long)]
    n: usize,
    /// Packing fraction η = πρσ³/6, in (0, 0.74).
    #[arg(long, allow_negative_numbers = true)]
    eta: f64,
    /// The scene's seed: it keys every random draw (placement, velocities, impulses).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// random or fcc (fcc needs N = 4k³).
    #[arg(long, default_value = "random", value_parser = ["random", "fcc"])]
    lattice: String,
    /// Temperature kT of the Maxwell–Boltzmann start velocities (and of the impulses).
    #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
    kt: f64,
    /// Random-impulse rate λ (none by default).
    #[arg(long, allow_negative_numbers = true)]
    ri_rate: Option<f64>,
    /// Random-impulse memory α.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    ri_alpha: f64,
}

impl GasCli {
    fn options(&self) -> Result<tps_devs::scene::gas::GasOptions, String> {
        use tps_devs::scene::spec::Lattice;
        let lattice = match self.lattice.as_str() {
            "random" => Lattice::Random,
            "fcc" => Lattice::Fcc,
            o => return Err(format!("--lattice must be random or fcc, got '{o}'")),
        };
        Ok(tps_devs::scene::gas::GasOptions {
            n: self.n,
            eta: self.eta,
            seed: self.seed,
            lattice,
            kt: self.kt,
            ri_rate: self.ri_rate,
            ri_alpha: self.ri_alpha,
        })
    }
}

#[derive(Subcommand)]
enum SceneCmd {
    /// A periodic hard-sphere gas (σ = m = 1, Maxwell–Boltzmann velocities at kT).
    Gas(GasCli),
    /// The default nerve-terminal scene, to edit.
    Pnt,
}

#[derive(Subcommand)]
enum BenchCmd {
    /// A hard-sphere gas: events per second, memory per particle.
    Gas {
        #[command(flatten)]
        gas: GasCli,
        /// Physics events to time.
        #[arg(long, default_value_t = 1_000_000)]
        events: u64,
        /// sequential, parallel, auto, or both (sequential then parallel, compared).
        #[arg(long, default_value = "sequential",
              value_parser = ["sequential", "parallel", "auto", "both"])]
        engine: String,
        /// Worker threads of the parallel engine [default: available cores].
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
        threads: Option<u32>,
        /// With --engine both: time each engine this many times, alternating, and report
        /// the median speed-up (a shared machine's speed drifts between runs).
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        #[command(flatten)]
        sector: SectorCli,
    },
    /// A PNT scene (the default one unless --scene).
    Pnt {
        /// The PNT scene file to time [default: the embedded default scene].
        #[arg(long)]
        scene: Option<std::path::PathBuf>,
        /// sequential, parallel (the sector engine) or both (one JSON line comparing them).
        #[arg(long, default_value = "sequential", value_parser = ["sequential", "parallel", "both"])]
        engine: String,
        /// Worker threads of the parallel engine [default: available cores].
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
        threads: Option<u32>,
        /// Simulated time to run to (default: the scene's `pnt.until`).
        #[arg(long, allow_negative_numbers = true)]
        until: Option<f64>,
        /// With --engine both: time each engine this many times, alternating, and report
        /// the median speed-up.
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        #[command(flatten)]
        sector: SectorCli,
    },
    /// The Cell-DEVS nerve-terminal rule on a SIZE x SIZE grid: cell updates per second per
    /// engine, speed-up and whether the kernel traces match, as one JSON line.
    Celldevs {
        /// Cells along each side of the grid.
        #[arg(long, default_value_t = 512, value_parser = clap::value_parser!(i32).range(1..))]
        size: i32,
        /// sequential, parallel (the simultaneous-event engine) or both.
        #[arg(long, default_value = "sequential", value_parser = ["sequential", "parallel", "both"])]
        engine: String,
        /// Worker threads of the parallel engine [default: available cores].
        #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
        threads: Option<u32>,
        /// Generations to time (an action potential at half of them).
        #[arg(long, default_value_t = 40)]
        until: u64,
        /// Times each engine this many times, alternating; medians are reported.
        #[arg(long, default_value_t = 1)]
        repeat: usize,
    },
}

/// Knobs of the sector-parallel engine (defaults are adaptive).
#[derive(Args)]
struct SectorCli {
    /// Sectors (slabs) [default: one per thread].
    #[arg(long)]
    sectors: Option<usize>,
    /// Displacement allowance near sector boundaries, in units of the reach [default: 0.35].
    #[arg(long, allow_negative_numbers = true)]
    sector_delta: Option<f64>,
    /// A fixed window length in simulated time [default: adaptive].
    #[arg(long, allow_negative_numbers = true)]
    sector_window: Option<f64>,
    /// Rebuild a failed window's sector models instead of continuing in forks of them
    /// (to measure what the forks save).
    #[arg(long)]
    sector_no_forks: bool,
}

impl SectorCli {
    fn options(&self, threads: Option<u32>) -> tps_devs::tps::sector::SectorOptions {
        tps_devs::tps::sector::SectorOptions {
            threads: threads.map(|t| t as usize),
            sectors: self.sectors,
            delta: self.sector_delta,
            window: self.sector_window,
            forks: Some(!self.sector_no_forks),
            take_in: None,
        }
    }
}

#[derive(Args)]
struct DevstoneArgs {
    /// LI, HI, HO or HOmod (any case).
    #[arg(long, value_parser = |s: &str| s.parse::<ModelKind>().map_err(|e| e.to_string()))]
    model: ModelKind,
    /// Atoms per level (at least 1).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    width: u32,
    /// Nesting levels (at least 1).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    depth: u32,
    /// sequential or parallel.
    #[arg(long, default_value = "sequential",
          value_parser = |s: &str| s.parse::<EngineKind>().map_err(|e| e.to_string()))]
    engine: EngineKind,
    /// Threads of the parallel engine [default: available cores].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
    threads: Option<u32>,
    /// Active-set size from which the parallel engine uses its workers [default: measured].
    #[arg(long)]
    threshold: Option<usize>,
    /// Busy-work iterations per internal transition.
    #[arg(long, default_value_t = 0)]
    int_work: u64,
    /// Busy-work iterations per external transition.
    #[arg(long, default_value_t = 0)]
    ext_work: u64,
    /// Do not record the kernel trace (trace_hash is then null).
    #[arg(long)]
    no_trace: bool,
}

impl DevstoneArgs {
    fn config(&self) -> DevstoneConfig {
        DevstoneConfig {
            engine: self.engine,
            threads: self.threads.map(|n| n as usize),
            threshold: self.threshold,
            int_work: self.int_work,
            ext_work: self.ext_work,
            trace: !self.no_trace,
            ..DevstoneConfig::new(self.model, self.width as usize, self.depth as usize)
        }
    }
}

fn run(command: Option<Command>) -> Result<ExitCode, Box<dyn std::error::Error>> {
    use tps_devs::app::{self, RunEnd};
    // Runs stop cleanly on Ctrl-C or SIGTERM: outputs whole, stats saying so, status 130.
    let exit = |end| match end {
        RunEnd::Completed => ExitCode::SUCCESS,
        RunEnd::Interrupted => ExitCode::from(tps_devs::interrupt::EXIT_INTERRUPTED),
    };
    match command {
        None => {
            let args = app::RunArgs {
                stop: Some(tps_devs::interrupt::install()?),
                ..app::RunArgs::default()
            };
            return Ok(exit(app::run_default(&args)?));
        }
        Some(Command::Devstone(args)) => app::emit(&format!(
            "{}\n",
            devstone::run_devstone(&args.config())?.to_json_line()
        ))?,
        Some(Command::Run(r)) => {
            let args = app::RunArgs {
                stop: Some(tps_devs::interrupt::install()?),
                ..r.opts.args()
            };
            return Ok(exit(app::run_file(&r.scene, &args)?));
        }
        Some(Command::Resume(r)) => {
            let args = app::ResumeArgs {
                until: r.until,
                events: r.events,
                out: r.out,
                stats: r.stats,
                checkpoint_every: r.checkpoint_every,
                checkpoint: r.checkpoint,
                quiet: r.quiet,
                force: r.force,
                stop: Some(tps_devs::interrupt::install()?),
            };
            return Ok(exit(app::resume_file(&r.checkpoint_file, &args)?));
        }
        Some(Command::Scene(SceneCmd::Gas(g))) => app::emit(&app::scene_gas(&g.options()?)?)?,
        Some(Command::Scene(SceneCmd::Pnt)) => app::emit(tps_devs::pnt::DEFAULT_SCENE)?,
        Some(Command::Bench(BenchCmd::Gas {
            gas,
            events,
            engine,
            threads,
            repeat,
            sector,
        })) => {
            let sector = sector.options(threads);
            let line = app::bench_gas(&gas.options()?, events, &engine, &sector, repeat)?;
            app::emit(&format!("{line}\n"))?
        }
        Some(Command::Bench(BenchCmd::Pnt {
            scene,
            engine,
            threads,
            until,
            repeat,
            sector,
        })) => {
            let sector = sector.options(threads);
            let line = app::bench_pnt(scene.as_deref(), &engine, &sector, until, repeat)?;
            app::emit(&format!("{line}\n"))?
        }
        Some(Command::Bench(BenchCmd::Celldevs {
            size,
            engine,
            threads,
            until,
            repeat,
        })) => {
            let threads = threads.map(|t| t as usize);
            let line = app::bench_celldevs(size, &engine, threads, until, repeat)?;
            app::emit(&format!("{line}\n"))?
        }
        Some(Command::Accuracy(a)) => app::accuracy(&a.suite, &a.out, a.quick, a.quiet)?,
        Some(Command::Sweep(s)) => app::sweep(&app::SweepArgs {
            scene: &s.scene,
            key: &s.param,
            values: &s.values,
            seeds: s.seeds,
            until: s.until,
            out: &s.out,
            threads: s.threads.map(|t| t as usize),
            quiet: s.quiet,
        })?,
    }
    Ok(ExitCode::SUCCESS)
}

/// Says where the outputs went that could not be written where asked, if any did: the run
/// then fails (status 1), its results kept.
fn report_fallbacks(code: ExitCode) -> ExitCode {
    let moved = tps_devs::output::limits::redirected();
    if moved.is_empty() {
        return code;
    }
    eprintln!(
        "error: {} output file(s) could not be written where asked and are here instead:",
        moved.len()
    );
    for (asked, written) in &moved {
        eprintln!("  {} -> {}", asked.display(), written.display());
    }
    ExitCode::FAILURE
}

fn main() -> ExitCode {
    // An output that cannot be written where asked (after the checks before the run) goes
    // here, so that a long run's results are not lost.
    tps_devs::output::limits::set_fallback(
        std::env::temp_dir().join(format!("tps-devs-fallback-{}", std::process::id())),
    );
    match run(Cli::parse().command) {
        Ok(code) => report_fallbacks(code),
        // The reader of stdout has gone (`| head`): the outputs are written, and what is
        // left to print has nobody to read it.
        Err(e) if tps_devs::app::is_broken_pipe(e.as_ref()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(tps_devs::app::exit_status(e.as_ref()))
        }
    }
}
