//! DEVStone on the kernel's sequential simulator and on the `xdevs` crate (0.4), one run per
//! process, so that each side can be timed or counted by valgrind on its own.
//!
//! ```text
//! cargo run --release --example devstone_peer -- ours|par2|xdevs MODEL WIDTH DEPTH [build|run] [REPEAT]
//! ```
//!
//! `par2` is the kernel's parallel engine on two threads with every phase on the workers
//! (threshold 1); it also prints the CPU times of its phases and the CPU-time bound on
//! its speed-up they give (see `tps-devs bench celldevs`).
//!
//! `run` (the default) builds the model and runs it to the end `REPEAT` times (default 1);
//! `build` only builds it. The difference of `valgrind --tool=callgrind` counts of the two
//! is the simulation's instructions, free of the load of the machine. One JSON line per
//! run: side, model, shape, wall-clock seconds of the simulation phase.

use std::time::Instant;

use tps_devs::devs::parallel::thread_cpu_ns;
use tps_devs::devs::NoObserver;
use tps_devs::devstone::{self, DevstoneConfig, EngineKind, ModelKind};

fn xdevs_model(kind: ModelKind, w: usize, d: usize) -> xdevs::modeling::Coupled {
    use xdevs::devstone::{HOmod, HI, HO, LI};
    match kind {
        ModelKind::Li => LI::create(w, d, 0, 0),
        ModelKind::Hi => HI::create(w, d, 0, 0),
        ModelKind::Ho => HO::create(w, d, 0, 0),
        ModelKind::HoMod => HOmod::create(w, d, 0, 0),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: devstone_peer ours|par2|xdevs MODEL WIDTH DEPTH [build|run] [REPEAT]";
    if args.len() < 4 {
        eprintln!("{usage}");
        std::process::exit(2);
    }
    let side = args[0].as_str();
    let kind: ModelKind = args[1].parse().unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    });
    let num = |s: &str| -> usize {
        s.parse().unwrap_or_else(|_| {
            eprintln!("{usage}: '{s}' is not a number");
            std::process::exit(2)
        })
    };
    let (w, d) = (num(&args[2]), num(&args[3]));
    let run = args.get(4).map_or(true, |m| m != "build");
    let repeat = args.get(5).map_or(1, |r| num(r));
    for _ in 0..repeat {
        let seconds = match side {
            "ours" => {
                let cfg = DevstoneConfig {
                    trace: false,
                    ..DevstoneConfig::new(kind, w, d)
                };
                let mut sim = devstone::simulator(&cfg).expect("valid DEVStone config");
                let cpu = thread_cpu_ns();
                let start = Instant::now();
                if run {
                    sim.run(&mut NoObserver).expect("DEVStone runs");
                }
                let s = start.elapsed().as_secs_f64();
                println!("{{\"main_cpu_ns\": {}}}", thread_cpu_ns() - cpu);
                std::hint::black_box(&sim);
                s
            }
            "par2" => {
                let cfg = DevstoneConfig {
                    trace: false,
                    engine: EngineKind::Parallel,
                    threads: Some(2),
                    threshold: Some(1),
                    ..DevstoneConfig::new(kind, w, d)
                };
                let mut sim = devstone::simulator(&cfg).expect("valid DEVStone config");
                sim.profile_parallel(true);
                let cpu = thread_cpu_ns();
                let start = Instant::now();
                if run {
                    sim.run(&mut NoObserver).expect("DEVStone runs");
                }
                let s = start.elapsed().as_secs_f64();
                let main = thread_cpu_ns() - cpu;
                if let Some(p) = sim.parallel_profile() {
                    let outside = main.saturating_sub(p.caller_ns);
                    println!(
                        "{{\"main_cpu_ns\": {main}, \"outside_phases_cpu_ns\": {outside}, \
                         \"parts_cpu_ns\": {}, \"critical_cpu_ns\": {}, \"phases\": {}}}",
                        p.parts_ns, p.critical_ns, p.phases
                    );
                }
                s
            }
            "xdevs" => {
                let mut sim = xdevs::simulation::RootCoordinator::new(xdevs_model(kind, w, d));
                let start = Instant::now();
                if run {
                    sim.simulate(f64::INFINITY);
                }
                let s = start.elapsed().as_secs_f64();
                std::hint::black_box(&sim);
                s
            }
            other => {
                eprintln!("{usage}: unknown side '{other}'");
                std::process::exit(2)
            }
        };
        println!(
            "{{\"side\": \"{side}\", \"model\": \"{kind}\", \"width\": {w}, \"depth\": {d}, \
             \"run\": {run}, \"seconds\": {seconds}}}"
        );
    }
}
