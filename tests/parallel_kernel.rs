//! The parallel engine commits the sequential engine's trace: for DEVStone of every type and
//! for random hierarchies of coupled models (property test), at 1, 2, 3 and 8 threads, with
//! thresholds low enough that the workers really run.

use proptest::prelude::*;

use tps_devs::devs::{
    Atomic, Bag, Coupled, Engine, KernelRecord, KernelStats, NoObserver, Outbox, Simulator, Time,
};
use tps_devs::devstone::{self, DevstoneConfig, EngineKind, ModelKind};

const THREADS: [usize; 4] = [1, 2, 3, 8];

#[test]
fn devstone_traces_match_at_every_thread_count() {
    let shapes = [
        (ModelKind::Li, 12, 6),
        (ModelKind::Hi, 9, 6),
        (ModelKind::Ho, 9, 6),
        (ModelKind::HoMod, 6, 4),
    ];
    for (kind, w, d) in shapes {
        let seq = devstone::run_devstone(&DevstoneConfig::new(kind, w, d)).unwrap();
        for threads in THREADS {
            let cfg = DevstoneConfig {
                engine: EngineKind::Parallel,
                threads: Some(threads),
                threshold: Some(1),
                int_work: 3,
                ext_work: 5,
                ..DevstoneConfig::new(kind, w, d)
            };
            let par = devstone::run_devstone(&cfg).unwrap();
            assert_eq!(
                par.trace_hash, seq.trace_hash,
                "{kind} {w}x{d} at {threads} threads"
            );
            assert_eq!(
                (
                    par.internal_transitions,
                    par.external_transitions,
                    par.events
                ),
                (
                    seq.internal_transitions,
                    seq.external_transitions,
                    seq.events
                )
            );
            assert_eq!(par.threads, threads);
            if threads > 1 {
                assert!(
                    par.parallel_phases > 0,
                    "{kind} at {threads} threads ran inline"
                );
            }
        }
    }
}

#[test]
fn default_threshold_keeps_small_steps_inline() {
    // HI 4x4 has at most 4 active models per step, far below any sensible threshold.
    let cfg = DevstoneConfig {
        engine: EngineKind::Parallel,
        threads: Some(2),
        ..DevstoneConfig::new(ModelKind::Hi, 4, 4)
    };
    let r = devstone::run_devstone(&cfg).unwrap();
    assert_eq!(r.parallel_phases, 0);
}

/// splitmix64: a tiny deterministic generator for building models from a seed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix(self.0)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A deterministic model whose state folds in everything it sees, in order: bag contents
/// and order, elapsed time, transition kind. Time advances are multiples of 1/4 (many ties)
/// and, a bounded number of times, 0 (zero-time cascades).
#[derive(Debug, Clone, PartialEq)]
struct RandAtom {
    state: u64,
    ins: usize,
    outs: usize,
    zero_budget: u32,
    sigma: f64,
    own_conf: bool,
}

impl RandAtom {
    fn pick_ta(&mut self) {
        self.sigma = match self.state % 9 {
            0 if self.zero_budget > 0 => {
                self.zero_budget -= 1;
                0.0
            }
            0 | 1 => f64::INFINITY,
            k => 0.25 * (k - 1) as f64,
        };
    }
    fn fold(&mut self, x: u64) {
        self.state = mix(self.state ^ x);
    }
}

impl Atomic<u64> for RandAtom {
    fn input_ports(&self) -> Vec<String> {
        (0..self.ins).map(|p| format!("i{p}")).collect()
    }
    fn output_ports(&self) -> Vec<String> {
        (0..self.outs).map(|p| format!("o{p}")).collect()
    }
    fn time_advance(&self) -> f64 {
        self.sigma
    }
    fn output(&self, _t: Time, out: &mut Outbox<u64>) {
        if self.outs == 0 {
            return;
        }
        for j in 0..(self.state >> 5) % 4 {
            let port = ((self.state >> 9).wrapping_add(j) % self.outs as u64) as u16;
            out.send(port, mix(self.state ^ j));
        }
    }
    fn internal(&mut self, t: Time) {
        self.fold(0x1111 ^ t.epoch() as u64);
        self.pick_ta();
    }
    fn external(&mut self, _t: Time, e: f64, bag: &Bag<u64>) {
        self.fold(0x2222 ^ e.to_bits());
        for &(p, m) in bag {
            self.fold(((p as u64) << 48) ^ m);
        }
        self.pick_ta();
    }
    fn fork(&self) -> Option<Box<dyn Atomic<u64>>> {
        Some(Box::new(self.clone()))
    }
    fn confluent(&mut self, t: Time, bag: &Bag<u64>) {
        if self.own_conf {
            self.fold(0x3333);
            for &(p, m) in bag {
                self.fold(((p as u64) << 40) ^ m);
            }
            self.pick_ta();
        } else {
            self.internal(t);
            self.external(t, 0.0, bag);
        }
    }
}

/// Ports of a child, as its parent sees them.
struct Ports {
    name: String,
    ins: usize,
    outs: usize,
}

/// A random coupled model: 1..=4 children (atomic, or coupled while `depth < 3`), random
/// EIC, IC (never a child to itself) and EOC.
/// Returns the model with its numbers of input and output ports.
fn random_coupled(
    rng: &mut Rng,
    name: String,
    depth: u32,
    next_id: &mut u64,
) -> (Coupled<u64>, usize, usize) {
    let mut c = Coupled::new(name);
    let (ins, outs) = (1 + rng.below(2) as usize, 1 + rng.below(2) as usize);
    for p in 0..ins {
        c.input(format!("i{p}"));
    }
    for p in 0..outs {
        c.output(format!("o{p}"));
    }
    let mut kids = Vec::new();
    for k in 0..1 + rng.below(4) {
        let name = format!("m{k}");
        if depth < 3 && rng.below(10) < 4 {
            let (sub, ins, outs) = random_coupled(rng, name.clone(), depth + 1, next_id);
            kids.push(Ports { name, ins, outs });
            c.add_coupled(sub);
        } else {
            *next_id += 1;
            let a = RandAtom {
                state: mix(*next_id ^ rng.next()),
                ins: 1 + rng.below(2) as usize,
                outs: rng.below(3) as usize,
                zero_budget: 4,
                // Every atom starts with a finite time, so every run has transitions.
                sigma: 0.25 * (1 + rng.below(4)) as f64,
                own_conf: rng.below(2) == 0,
            };
            kids.push(Ports {
                name: name.clone(),
                ins: a.ins,
                outs: a.outs,
            });
            c.add_atomic(name, a);
        }
    }
    let n = kids.len() as u64;
    for p in 0..ins {
        for _ in 0..1 + rng.below(2) {
            let k = &kids[rng.below(n) as usize];
            if k.ins > 0 {
                let kp = format!("i{}", rng.below(k.ins as u64));
                c.eic(&format!("i{p}"), &k.name, &kp);
            }
        }
    }
    for _ in 0..rng.below(2 * n + 1) {
        let (a, b) = (rng.below(n) as usize, rng.below(n) as usize);
        let (ka, kb) = (&kids[a], &kids[b]);
        if a != b && ka.outs > 0 && kb.ins > 0 {
            let (pa, pb) = (rng.below(ka.outs as u64), rng.below(kb.ins as u64));
            c.ic(&ka.name, &format!("o{pa}"), &kb.name, &format!("i{pb}"));
        }
    }
    for p in 0..outs {
        for _ in 0..rng.below(3) {
            let k = &kids[rng.below(n) as usize];
            if k.outs > 0 {
                let kp = format!("o{}", rng.below(k.outs as u64));
                c.eoc(&k.name, &kp, &format!("o{p}"));
            }
        }
    }
    (c, ins, outs)
}

struct Outcome {
    result: Result<(), String>,
    records: Vec<KernelRecord>,
    hash: u64,
    stats: KernelStats,
    states: Vec<RandAtom>,
}

fn simulate(seed: u64, engine: Engine) -> Outcome {
    let mut rng = Rng(seed);
    let mut ids = 0;
    let (root, n_in, _) = random_coupled(&mut rng, "root".into(), 0, &mut ids);
    let mut sim = Simulator::new(root, engine).expect("generated wiring is valid");
    sim.enable_trace(true);
    sim.set_livelock_bound(20_000);
    for _ in 0..4 {
        let at = Time::new(0.25 * rng.below(40) as f64).unwrap();
        let port = rng.below(n_in as u64) as u16;
        sim.inject(at, port, rng.next()).unwrap();
    }
    run_to_end(sim)
}

/// The trace records and model states of `sim` after it runs to t = 12.
fn run_to_end(mut sim: Simulator<u64>) -> Outcome {
    let result = sim
        .run_until(Time::new(12.0).unwrap(), &mut NoObserver)
        .map_err(|e| e.to_string());
    let trace = sim.trace().unwrap();
    Outcome {
        result,
        records: trace.records().unwrap().to_vec(),
        hash: trace.hash(),
        stats: *sim.stats(),
        states: (0..sim.flat().len())
            .map(|i| sim.model::<RandAtom>(i).unwrap().clone())
            .collect(),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    #[test]
    fn random_models_commit_the_sequential_trace(seed in any::<u64>(), threshold in 1usize..4) {
        let seq = simulate(seed, Engine::Sequential);
        prop_assert!(seq.stats.transitions() > 0);
        for threads in THREADS {
            let par = simulate(seed, Engine::Parallel { threads, threshold });
            prop_assert_eq!(&par.result, &seq.result, "threads {}", threads);
            prop_assert_eq!(par.hash, seq.hash, "threads {}", threads);
            prop_assert_eq!(&par.records, &seq.records);
            prop_assert_eq!(&par.states, &seq.states);
            let strip = |s: KernelStats| KernelStats { parallel_phases: 0, ..s };
            prop_assert_eq!(strip(par.stats), strip(seq.stats));
            // With threshold 1 every step with a model to run uses the workers; higher
            // thresholds mix inline and parallel steps.
            if threads > 1 && threshold == 1 {
                prop_assert!(par.stats.parallel_phases > 0, "threads {} ran inline", threads);
            }
        }
    }
}

/// The trace records and model states of `sim` after it runs to t = 12 with `late` injected.
fn finish(mut sim: Simulator<u64>, late: (Time, u16, u64)) -> Outcome {
    sim.inject(late.0, late.1, late.2).unwrap();
    run_to_end(sim)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    /// A simulator forked after any number of steps (between the micro-steps of an instant
    /// too), run forward with the same later input, makes exactly the original's steps.
    #[test]
    fn a_forked_simulator_runs_forward_as_the_original(seed in any::<u64>(), steps in 0usize..60) {
        let mut rng = Rng(seed);
        let mut ids = 0;
        let (root, n_in, _) = random_coupled(&mut rng, "root".into(), 0, &mut ids);
        let mut sim = Simulator::new(root, Engine::Sequential).expect("generated wiring is valid");
        sim.enable_trace(true);
        sim.set_livelock_bound(20_000);
        for _ in 0..4 {
            let at = Time::new(0.25 * rng.below(40) as f64).unwrap();
            sim.inject(at, rng.below(n_in as u64) as u16, rng.next()).unwrap();
        }
        let mut stepped = Ok(());
        for _ in 0..steps {
            match sim.step(&mut NoObserver) {
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(e) => {
                    stepped = Err(e.to_string());
                    break;
                }
            }
        }
        prop_assume!(stepped.is_ok());
        let fork = sim.try_fork().unwrap();
        prop_assert_eq!(fork.now(), sim.now());
        prop_assert_eq!(fork.next_time(), sim.next_time());
        let late = (
            sim.now().max(Time::new(0.25 * rng.below(48) as f64).unwrap()),
            rng.below(n_in as u64) as u16,
            rng.next(),
        );
        let a = finish(sim, late);
        let b = finish(fork, late);
        prop_assert!(a.stats.transitions() > 0);
        prop_assert_eq!(&b.result, &a.result);
        prop_assert_eq!(b.hash, a.hash);
        prop_assert_eq!(&b.records, &a.records);
        prop_assert_eq!(&b.states, &a.states);
        prop_assert_eq!(b.stats, a.stats);
    }
}

/// A model that keeps the default `fork` (none).
struct Fixed;

impl Atomic<u64> for Fixed {
    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }
    fn output(&self, _t: Time, _out: &mut Outbox<u64>) {}
    fn internal(&mut self, _t: Time) {}
    fn external(&mut self, _t: Time, _e: f64, _bag: &Bag<u64>) {}
}

#[test]
fn a_simulator_with_a_model_that_cannot_fork_refuses_naming_it() {
    let mut root = Coupled::new("root");
    root.add_atomic(
        "copyable",
        RandAtom {
            state: 1,
            ins: 1,
            outs: 0,
            zero_budget: 0,
            sigma: 1.0,
            own_conf: false,
        },
    );
    root.add_atomic("fixed", Fixed);
    let sim = Simulator::new(root, Engine::Sequential).unwrap();
    let err = sim.try_fork().err().expect("a model cannot fork");
    assert!(err.to_string().contains("root.fixed"), "{err}");
}
