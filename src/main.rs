//! The `tps-devs` command line: parses arguments and calls the library, nothing more.
//!
//! Each subcommand is one variant of [`Command`] and one arm in [`run`]; errors go to stderr
//! with a non-zero exit code.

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
    /// Continues a TPS run from a checkpoint file to its goal (or the one given); stats
    /// cover the whole run.
    Resume(ResumeCli),
    /// Writes a scene to stdout: `gas` (periodic hard spheres) or `pnt` (the default PNT).
    #[command(subcommand)]
    Scene(SceneCmd),
    /// Times a scene: `gas`, `pnt` or `celldevs`, printing one JSON line.
    #[command(subcommand)]
    Bench(BenchCmd),
    /// Runs a PNT scene for each value of one key and several seeds; writes sweep.csv
    /// (docked vesicles before the first action potential, release per action potential,
    /// synapsin binding: means and 95% intervals) and a plot; for a Cell-DEVS scene,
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
    /// Output folder.
    #[arg(long, default_value = "out")]
    out: std::path::PathBuf,
    /// Worker threads [default: available cores].
    #[arg(long)]
    threads: Option<usize>,
    /// No progress lines on stderr.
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
    /// sequential or parallel.
    #[arg(long, default_value = "sequential")]
    engine: String,
    /// Worker threads of the parallel engine [default: available cores].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1024))]
    threads: Option<u32>,
    /// Simulated time to run after warm-up.
    #[arg(long)]
    until: Option<f64>,
    /// Physics events to run after warm-up.
    #[arg(long)]
    events: Option<u64>,
    /// Physics events to simulate before statistics start.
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
    #[arg(long, value_name = "T")]
    xyz_every: Option<f64>,
    /// TPS scenes: write a checkpoint at every multiple of T of simulated time.
    #[arg(long, value_name = "T")]
    checkpoint_every: Option<f64>,
    /// Folder of the checkpoints [default: OUT/checkpoints].
    #[arg(long, value_name = "DIR")]
    checkpoint: Option<std::path::PathBuf>,
}

#[derive(Args)]
struct ResumeCli {
    /// The checkpoint file.
    checkpoint_file: std::path::PathBuf,
    /// Simulated time after warm-up the whole run goes to (as `run --until`).
    #[arg(long, conflicts_with = "events")]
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
    #[arg(long, value_name = "T")]
    checkpoint_every: Option<f64>,
    /// Folder of further checkpoints [default: the run's].
    #[arg(long, value_name = "DIR")]
    checkpoint: Option<std::path::PathBuf>,
    /// No progress bar or summary on stderr.
    #[arg(long)]
    quiet: bool,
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
        }
    }
}

#[derive(Args)]
struct GasCli {
    /// Number of particles.
    #[arg(long)]
    n: usize,
    /// Packing fraction η = πρσ³/6.
    #[arg(long)]
    eta: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// random or fcc (fcc needs N = 4k³).
    #[arg(long, default_value = "random")]
    lattice: String,
    #[arg(long, default_value_t = 1.0)]
    kt: f64,
    /// Random-impulse rate λ (none by default).
    #[arg(long)]
    ri_rate: Option<f64>,
    /// Random-impulse memory α.
    #[arg(long, default_value_t = 0.0)]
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
        #[arg(long, default_value = "sequential")]
        engine: String,
        #[arg(long)]
        threads: Option<usize>,
        /// With --engine both: time each engine this many times, alternating, and report
        /// the median speed-up (a shared machine's speed drifts between runs).
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        #[command(flatten)]
        sector: SectorCli,
    },
    /// A PNT scene (the default one unless --scene).
    Pnt {
        #[arg(long)]
        scene: Option<std::path::PathBuf>,
        /// sequential, parallel (the sector engine) or both (one JSON line comparing them).
        #[arg(long, default_value = "sequential")]
        engine: String,
        #[arg(long)]
        threads: Option<usize>,
        /// Simulated time to run to (default: the scene's `pnt.until`).
        #[arg(long)]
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
        #[arg(long, default_value_t = 512)]
        size: i32,
        /// sequential, parallel (the simultaneous-event engine) or both.
        #[arg(long, default_value = "sequential")]
        engine: String,
        #[arg(long)]
        threads: Option<usize>,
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
    #[arg(long)]
    sector_delta: Option<f64>,
    /// A fixed window length in simulated time [default: adaptive].
    #[arg(long)]
    sector_window: Option<f64>,
    /// Rebuild a failed window's sector models instead of continuing in forks of them
    /// (to measure what the forks save).
    #[arg(long)]
    sector_no_forks: bool,
}

impl SectorCli {
    fn options(&self, threads: Option<usize>) -> tps_devs::tps::sector::SectorOptions {
        tps_devs::tps::sector::SectorOptions {
            threads,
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
        Some(Command::Devstone(args)) => {
            println!("{}", devstone::run_devstone(&args.config())?.to_json_line())
        }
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
                stop: Some(tps_devs::interrupt::install()?),
            };
            return Ok(exit(app::resume_file(&r.checkpoint_file, &args)?));
        }
        Some(Command::Scene(SceneCmd::Gas(g))) => print!("{}", app::scene_gas(&g.options()?)?),
        Some(Command::Scene(SceneCmd::Pnt)) => print!("{}", tps_devs::pnt::DEFAULT_SCENE),
        Some(Command::Bench(BenchCmd::Gas {
            gas,
            events,
            engine,
            threads,
            repeat,
            sector,
        })) => {
            let sector = sector.options(threads);
            println!(
                "{}",
                app::bench_gas(&gas.options()?, events, &engine, &sector, repeat)?
            )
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
            println!(
                "{}",
                app::bench_pnt(scene.as_deref(), &engine, &sector, until, repeat)?
            )
        }
        Some(Command::Bench(BenchCmd::Celldevs {
            size,
            engine,
            threads,
            until,
            repeat,
        })) => println!(
            "{}",
            app::bench_celldevs(size, &engine, threads, until, repeat)?
        ),
        Some(Command::Accuracy(a)) => app::accuracy(&a.suite, &a.out, a.quick, a.quiet)?,
        Some(Command::Sweep(s)) => app::sweep(
            &s.scene, &s.param, &s.values, s.seeds, &s.out, s.threads, s.quiet,
        )?,
    }
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    match run(Cli::parse().command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
