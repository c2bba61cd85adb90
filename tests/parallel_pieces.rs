//! The parallel engine's pieces against the sequential simulator, on what the other kernel
//! tests do not reach: observer calls (outputs, root outputs, transitions) in the same order,
//! the pieces cut again while a run goes on, and a fork of a parallel simulator.

use tps_devs::devs::{
    Coupled, Engine, KernelTrace, NoObserver, Observer, PortId, Simulator, Time, TransitionKind,
};
use tps_devs::devstone::{self, Atom, ModelKind, Msg, Seeder};

/// Every observer call, in order.
#[derive(Default, Debug, PartialEq)]
struct Calls(Vec<(char, u64, u32, u16, u64)>);

impl Observer<Msg> for Calls {
    fn on_output(&mut self, t: Time, model: u32, port: PortId, msg: &Msg) {
        self.0.push(('o', t.epoch() as u64, model, port, *msg));
    }
    fn on_root_output(&mut self, t: Time, port: PortId, msg: &Msg) {
        self.0.push(('r', t.epoch() as u64, u32::MAX, port, *msg));
    }
    fn on_transition(&mut self, t: Time, model: u32, kind: TransitionKind) {
        self.0.push(('t', t.epoch() as u64, model, kind as u16, 0));
    }
}

fn sim(kind: ModelKind, w: usize, d: usize, ext_work: u64, engine: Engine) -> Simulator<Msg> {
    let root = devstone::build(kind, w, d, 0, ext_work);
    let mut sim = Simulator::new(root, engine).expect("DEVStone wiring is valid");
    sim.enable_trace(false);
    sim
}

fn hash(sim: &Simulator<Msg>) -> u64 {
    sim.trace().map(KernelTrace::hash).expect("tracing")
}

const THREADS: [usize; 5] = [1, 2, 3, 4, 8];

/// Chains of two DEVStone atoms fed by a seeder and by the root input, each atom's output
/// also leaving through a root output: root inputs, root outputs and internal couplings.
fn chains(n: usize, engine: Engine) -> Simulator<Msg> {
    let mut top = Coupled::new("top");
    top.input("in").output("out");
    top.add_atomic("seeder", Seeder::new());
    for k in 0..n {
        let (a, b) = (format!("a{k}"), format!("b{k}"));
        top.add_atomic(a.as_str(), Atom::new(0, 0));
        top.add_atomic(b.as_str(), Atom::new(0, 0));
        top.ic("seeder", "out", &a, "in");
        top.eic("in", &a, "in");
        top.eic("in", &b, "in");
        top.ic(&a, "out", &b, "in");
        top.eoc(&a, "out", "out");
        top.eoc(&b, "out", "out");
    }
    let mut sim = Simulator::new(top, engine).expect("valid wiring");
    sim.enable_trace(false);
    for (t, v) in [(0.0, 7), (0.0, 8), (2.5, 9)] {
        sim.inject(Time::new(t).unwrap(), 0, v).unwrap();
    }
    sim
}

#[test]
fn an_observer_sees_the_sequential_calls_in_the_sequential_order() {
    let mut seq = chains(40, Engine::Sequential);
    let mut want = Calls::default();
    seq.run(&mut want).unwrap();
    assert!(want.0.iter().any(|c| c.0 == 'r'), "no root output");
    assert!(want.0.iter().any(|c| c.0 == 'o'), "no output");
    for threads in THREADS {
        let engine = Engine::Parallel {
            threads,
            threshold: 1,
        };
        let mut par = chains(40, engine);
        par.set_parallel_output_threshold(1);
        let mut got = Calls::default();
        par.run(&mut got).unwrap();
        assert_eq!(got, want, "{threads} threads");
        assert_eq!(hash(&par), hash(&seq), "{threads} threads");
        if threads > 1 {
            assert!(par.stats().parallel_phases > 0, "workers unused");
        }
    }
}

/// Transitions of about 10 µs (ext_work 10 000), so that every phase is long enough for the
/// engine to learn its cuts and cut the pieces again mid-run; HO's active models move from
/// level to level, so the cuts keep moving.
#[test]
fn pieces_cut_again_mid_run_commit_the_sequential_trace() {
    let mut seq = sim(ModelKind::Ho, 12, 6, 10_000, Engine::Sequential);
    seq.run(&mut NoObserver).unwrap();
    for threads in [2, 3, 4] {
        let engine = Engine::Parallel {
            threads,
            threshold: 1,
        };
        let mut par = sim(ModelKind::Ho, 12, 6, 10_000, engine);
        par.set_parallel_output_threshold(1);
        par.profile_parallel(true);
        par.run(&mut NoObserver).unwrap();
        assert_eq!(hash(&par), hash(&seq), "{threads} threads");
        let strip = |s: &tps_devs::devs::KernelStats| (s.transitions(), s.outputs, s.delivered);
        assert_eq!(strip(par.stats()), strip(seq.stats()));
        let p = par.parallel_profile().expect("profiling");
        assert!(
            p.recuts > 0,
            "{threads} threads: the pieces were never cut again"
        );
        assert!(p.phases > 0 && p.critical_ns <= p.parts_ns, "{p:?}");
    }
}

/// A parallel simulator forked between micro-steps runs forward as the original, and both
/// as the sequential one.
#[test]
fn a_forked_parallel_simulator_runs_forward_as_the_original() {
    let mut seq = sim(ModelKind::Hi, 8, 5, 0, Engine::Sequential);
    seq.run(&mut NoObserver).unwrap();
    for threads in [1, 2, 3] {
        for steps in [0, 1, 4, 9] {
            let engine = Engine::Parallel {
                threads,
                threshold: 1,
            };
            let mut a = sim(ModelKind::Hi, 8, 5, 0, engine);
            for _ in 0..steps {
                a.step(&mut NoObserver).unwrap();
            }
            let mut b = a.try_fork().unwrap();
            assert_eq!(b.next_time(), a.next_time());
            a.run(&mut NoObserver).unwrap();
            b.run(&mut NoObserver).unwrap();
            assert_eq!(
                hash(&a),
                hash(&seq),
                "{threads} threads, fork after {steps}"
            );
            assert_eq!(
                hash(&b),
                hash(&seq),
                "{threads} threads, fork after {steps}"
            );
            assert_eq!(b.stats().transitions(), seq.stats().transitions());
            for i in 0..seq.flat().len() {
                assert_eq!(a.model_times(i), seq.model_times(i), "model {i}");
                assert_eq!(b.model_times(i), seq.model_times(i), "model {i}");
            }
        }
    }
}
