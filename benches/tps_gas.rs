//! Sequential TPS throughput on the hard-sphere gas of `tps-devs bench gas` (η = 0.40, fcc
//! start melted by N events first), through the DEVS models: physics events per second at
//! N = 4000 and N = 32000. Each sample runs a batch of events on one long-lived system, so
//! building and melting are outside the timing.
//!
//! `cargo bench --bench tps_gas`

use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use tps_devs::devs::Engine;
use tps_devs::scene::gas::{gas_scene, GasOptions};
use tps_devs::scene::parse_scene;
use tps_devs::scene::spec::Lattice;
use tps_devs::tps::run::TpsRun;

/// Events per timed batch.
const BATCH: u64 = 20_000;

fn melted_gas(n: usize) -> TpsRun {
    let text = gas_scene(&GasOptions {
        n,
        eta: 0.4,
        seed: 1,
        lattice: Lattice::Fcc,
        kt: 1.0,
        ri_rate: None,
        ri_alpha: 0.0,
    })
    .expect("valid gas");
    let scene = parse_scene(&text, "<gas>").expect("valid scene");
    let mut run =
        TpsRun::new(scene.system.build("TPS"), Engine::Sequential, false).expect("builds");
    run.run_events(n as u64, |_| {}).expect("melts");
    run
}

fn gas(c: &mut Criterion) {
    let mut g = c.benchmark_group("tps_gas_eta0.40");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3))
        .throughput(Throughput::Elements(BATCH));
    for n in [4000usize, 32000] {
        let mut run = melted_gas(n);
        g.bench_function(BenchmarkId::from_parameter(n), |b| {
            b.iter_custom(|iters| {
                let start = Instant::now();
                for _ in 0..iters {
                    run.run_events(BATCH, |_| {}).expect("runs");
                }
                start.elapsed()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, gas);
criterion_main!(benches);
