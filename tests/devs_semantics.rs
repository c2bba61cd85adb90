//! PDEVS semantics of the kernel, each test built so that a plausible wrong rule fails it:
//! confluent transitions (default and overridden δconf), bag contents and order, elapsed time
//! in δext, passivation, EIC/IC/EOC routing through three levels of nesting, root inputs,
//! wiring errors at flatten time, and zero-time livelock.

use tps_devs::devs::{
    Atomic, Bag, Coupled, DevsError, Engine, Observer, Outbox, PortId, Simulator, Time,
    TransitionKind,
};

type Msg = u64;

fn t(x: f64) -> Time {
    Time::new(x).unwrap()
}

/// What a [`Recorder`] saw, with times as f64 (all test times are exact binary fractions).
#[derive(Debug, Clone, PartialEq)]
enum Call {
    Int(f64),
    Ext {
        t: f64,
        e: f64,
        bag: Vec<(PortId, Msg)>,
    },
    Conf {
        t: f64,
        bag: Vec<(PortId, Msg)>,
    },
}

/// Emits `script[k].1` at absolute time `script[k].0`, then passivates.
struct Emitter {
    script: Vec<(f64, Vec<(PortId, Msg)>)>,
    next: usize,
    last: f64,
    outputs: usize,
}

impl Emitter {
    fn new(script: Vec<(f64, Vec<(PortId, Msg)>)>, outputs: usize) -> Self {
        Emitter {
            script,
            next: 0,
            last: 0.0,
            outputs,
        }
    }
}

impl Atomic<Msg> for Emitter {
    fn output_ports(&self) -> Vec<String> {
        (0..self.outputs).map(|p| format!("out{p}")).collect()
    }
    fn time_advance(&self) -> f64 {
        self.script
            .get(self.next)
            .map_or(f64::INFINITY, |(at, _)| at - self.last)
    }
    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        for &(p, m) in &self.script[self.next].1 {
            out.send(p, m);
        }
    }
    fn internal(&mut self, t: Time) {
        self.last = t.as_f64();
        self.next += 1;
    }
    fn external(&mut self, _t: Time, _e: f64, _bag: &Bag<Msg>) {}
}

/// Records every transition; has one internal event at `first` (may be +inf), and after an
/// external transition waits `after_ext` (may be +inf). Optionally overrides δconf.
struct Recorder {
    calls: Vec<Call>,
    sigma: f64,
    after_ext: f64,
    inputs: usize,
    own_conf: bool,
    /// Echo each input value + 1000 on `out` at the next internal event.
    pending: Vec<Msg>,
}

impl Recorder {
    fn new(first: f64, after_ext: f64, inputs: usize) -> Self {
        Recorder {
            calls: Vec::new(),
            sigma: first,
            after_ext,
            inputs,
            own_conf: false,
            pending: Vec::new(),
        }
    }
}

impl Atomic<Msg> for Recorder {
    fn input_ports(&self) -> Vec<String> {
        (0..self.inputs).map(|p| format!("in{p}")).collect()
    }
    fn output_ports(&self) -> Vec<String> {
        vec!["out".into()]
    }
    fn time_advance(&self) -> f64 {
        self.sigma
    }
    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        for &m in &self.pending {
            out.send(0, m + 1000);
        }
    }
    fn internal(&mut self, t: Time) {
        self.calls.push(Call::Int(t.as_f64()));
        self.pending.clear();
        self.sigma = f64::INFINITY;
    }
    fn external(&mut self, t: Time, e: f64, bag: &Bag<Msg>) {
        self.calls.push(Call::Ext {
            t: t.as_f64(),
            e,
            bag: bag.to_vec(),
        });
        self.pending.extend(bag.iter().map(|&(_, m)| m));
        self.sigma = self.after_ext;
    }
    fn confluent(&mut self, t: Time, bag: &Bag<Msg>) {
        if self.own_conf {
            self.calls.push(Call::Conf {
                t: t.as_f64(),
                bag: bag.to_vec(),
            });
            self.sigma = f64::INFINITY;
        } else {
            self.internal(t);
            self.external(t, 0.0, bag);
        }
    }
}

fn recorder<'a>(sim: &'a Simulator<Msg>, path: &str) -> &'a Recorder {
    let i = sim
        .flat()
        .index_of(path)
        .unwrap_or_else(|| panic!("no model {path}"));
    sim.model::<Recorder>(i).unwrap()
}

#[derive(Default)]
struct Log {
    root_outputs: Vec<(f64, PortId, Msg)>,
    transitions: Vec<(f64, u32, TransitionKind)>,
}

impl Observer<Msg> for Log {
    fn on_root_output(&mut self, t: Time, port: PortId, msg: &Msg) {
        self.root_outputs.push((t.as_f64(), port, *msg));
    }
    fn on_transition(&mut self, t: Time, model: u32, kind: TransitionKind) {
        self.transitions.push((t.as_f64(), model, kind));
    }
}

/// An emitter firing at t = 1 into a recorder whose own internal event is also at t = 1.
fn confluent_pair(own_conf: bool) -> Simulator<Msg> {
    let mut root = Coupled::new("root");
    root.add_atomic("e", Emitter::new(vec![(1.0, vec![(0, 7)])], 1));
    let mut r = Recorder::new(1.0, 0.5, 1);
    r.own_conf = own_conf;
    root.add_atomic("r", r);
    root.ic("e", "out0", "r", "in0");
    Simulator::new(root, Engine::Sequential).unwrap()
}

#[test]
fn default_confluent_is_internal_then_external_with_zero_elapsed() {
    let mut sim = confluent_pair(false);
    let mut log = Log::default();
    sim.run(&mut log).unwrap();
    let r = recorder(&sim, "root.r");
    // At t = 1: δint, then δext(e = 0) with the emitter's message; 0.5 later the echo.
    assert_eq!(
        r.calls,
        vec![
            Call::Int(1.0),
            Call::Ext {
                t: 1.0,
                e: 0.0,
                bag: vec![(0, 7)]
            },
            Call::Int(1.5),
        ]
    );
    assert_eq!(sim.stats().confluent, 1);
    let r_idx = sim.flat().index_of("root.r").unwrap() as u32;
    assert!(log
        .transitions
        .contains(&(1.0, r_idx, TransitionKind::Confluent)));
}

#[test]
fn overridden_confluent_replaces_internal_and_external() {
    let mut sim = confluent_pair(true);
    sim.run(&mut Log::default()).unwrap();
    let r = recorder(&sim, "root.r");
    assert_eq!(
        r.calls,
        vec![Call::Conf {
            t: 1.0,
            bag: vec![(0, 7)]
        }]
    );
    assert_eq!((sim.stats().confluent, sim.stats().internal), (1, 1));
}

#[test]
fn bag_holds_sender_order_then_emission_order() {
    let mut root = Coupled::new("root");
    // s1 (flattened first) emits 30 on out1 then 10 on out0; s2 emits 20 then 5. Both reach
    // r.in0 and s1's out1 also reaches r.in1. Sorting by value, by port or by anything but
    // (sender index, emission order) gives another bag.
    root.add_atomic("s1", Emitter::new(vec![(2.0, vec![(1, 30), (0, 10)])], 2));
    root.add_atomic("s2", Emitter::new(vec![(2.0, vec![(0, 20), (0, 5)])], 1));
    root.add_atomic("r", Recorder::new(f64::INFINITY, f64::INFINITY, 2));
    // Couplings declared in an order different from the senders' order.
    root.ic("s2", "out0", "r", "in0");
    root.ic("s1", "out0", "r", "in0");
    root.ic("s1", "out1", "r", "in0");
    root.ic("s1", "out1", "r", "in1");
    let mut sim = Simulator::new(root, Engine::Sequential).unwrap();
    sim.run(&mut Log::default()).unwrap();
    let r = recorder(&sim, "root.r");
    // Within one message the destinations come in (model, port) order: in0 before in1.
    assert_eq!(
        r.calls,
        vec![Call::Ext {
            t: 2.0,
            e: 2.0,
            bag: vec![(0, 30), (1, 30), (0, 10), (0, 20), (0, 5)]
        }]
    );
    // Five values delivered, and one external transition for all of them.
    assert_eq!(sim.stats().delivered, 5);
    assert_eq!(sim.stats().external, 1);
}

#[test]
fn elapsed_time_is_time_since_last_transition() {
    let mut root = Coupled::new("root");
    root.add_atomic(
        "e",
        Emitter::new(
            vec![
                (2.5, vec![(0, 1)]),
                (4.0, vec![(0, 2)]),
                (4.0625, vec![(0, 3)]),
            ],
            1,
        ),
    );
    // Internal event at 3.0 in between: elapsed for the input at 4.0 counts from 3.0.
    let mut r = Recorder::new(f64::INFINITY, 0.5, 1);
    r.sigma = f64::INFINITY;
    root.add_atomic("r", r);
    root.ic("e", "out0", "r", "in0");
    let mut sim = Simulator::new(root, Engine::Sequential).unwrap();
    sim.run(&mut Log::default()).unwrap();
    let calls = &recorder(&sim, "root.r").calls;
    let ext: Vec<(f64, f64)> = calls
        .iter()
        .filter_map(|c| match c {
            Call::Ext { t, e, .. } => Some((*t, *e)),
            _ => None,
        })
        .collect();
    // 2.5 - 0; 4.0 - 3.0 (its δint at 2.5 + 0.5); 4.0625 - 4.0 (input before its ta ran out).
    assert_eq!(ext, vec![(2.5, 2.5), (4.0, 1.0), (4.0625, 0.0625)]);
    assert!(calls.contains(&Call::Int(3.0)));
    assert!(calls.contains(&Call::Int(4.5625)));
}

#[test]
fn passive_models_never_fire_and_the_run_ends() {
    let mut root = Coupled::new("root");
    root.add_atomic("idle", Recorder::new(f64::INFINITY, f64::INFINITY, 1));
    root.add_atomic("once", Recorder::new(1.25, f64::INFINITY, 1));
    let mut sim = Simulator::new(root, Engine::Sequential).unwrap();
    assert_eq!(sim.next_time(), t(1.25));
    assert_eq!(sim.step(&mut Log::default()).unwrap(), Some(t(1.25)));
    // Both passive now: nothing is scheduled, stepping does nothing.
    assert!(sim.next_time().is_infinite());
    assert_eq!(sim.step(&mut Log::default()).unwrap(), None);
    assert!(recorder(&sim, "root.idle").calls.is_empty());
    assert_eq!(recorder(&sim, "root.once").calls, vec![Call::Int(1.25)]);
    assert_eq!(sim.stats().transitions(), 1);
    let once = sim.flat().index_of("root.once").unwrap();
    assert!(sim.model_times(once).1.is_infinite());
}

/// root { in, out; l1 { in, out; l2a { in, out; l3 { in, out; deep } }, l2b { in, out; b } } }
/// root.in -> l1.in -> l2a.in -> l3.in -> deep (EIC x4); deep -> l3.out -> l2a.out (EOC x2);
/// l2a.out -> l2b.in (IC inside l1); l2b.in -> b (EIC); b -> l2b.out -> l1.out -> root.out.
fn nested() -> Coupled<Msg> {
    let mut l3 = Coupled::new("l3");
    l3.input("in").output("out");
    l3.add_atomic("deep", Recorder::new(f64::INFINITY, 0.25, 1));
    l3.eic("in", "deep", "in0").eoc("deep", "out", "out");
    let mut l2a = Coupled::new("l2a");
    l2a.input("in").output("out");
    l2a.add_coupled(l3);
    l2a.eic("in", "l3", "in").eoc("l3", "out", "out");
    let mut l2b = Coupled::new("l2b");
    l2b.input("in").output("out");
    l2b.add_atomic("b", Recorder::new(f64::INFINITY, 0.5, 1));
    l2b.eic("in", "b", "in0").eoc("b", "out", "out");
    let mut l1 = Coupled::new("l1");
    l1.input("in").output("out");
    l1.add_coupled(l2a).add_coupled(l2b);
    l1.eic("in", "l2a", "in")
        .ic("l2a", "out", "l2b", "in")
        .eoc("l2b", "out", "out");
    let mut root = Coupled::new("root");
    root.input("in").output("out");
    root.add_coupled(l1);
    root.eic("in", "l1", "in").eoc("l1", "out", "out");
    root
}

#[test]
fn routing_through_three_levels_of_nesting_and_root_inputs() {
    let mut sim = Simulator::new(nested(), Engine::Sequential).unwrap();
    let port = sim.flat().root_input_port("in").unwrap();
    sim.inject(t(1.0), port, 7).unwrap();
    sim.inject(t(2.0), port, 8).unwrap();
    let mut log = Log::default();
    sim.run(&mut log).unwrap();
    let deep = recorder(&sim, "root.l1.l2a.l3.deep");
    assert_eq!(
        deep.calls[0],
        Call::Ext {
            t: 1.0,
            e: 1.0,
            bag: vec![(0, 7)]
        }
    );
    // deep echoes 7 + 1000 at 1.25; b receives it and echoes 2007 at 1.75 to the root.
    let b = recorder(&sim, "root.l1.l2b.b");
    assert_eq!(
        b.calls[0],
        Call::Ext {
            t: 1.25,
            e: 1.25,
            bag: vec![(0, 1007)]
        }
    );
    let out = sim.flat().root_output_port("out").unwrap();
    assert_eq!(log.root_outputs, vec![(1.75, out, 2007), (2.75, out, 2008)]);
}

#[test]
fn input_in_the_past_is_an_error() {
    let mut sim = Simulator::new(nested(), Engine::Sequential).unwrap();
    sim.inject(t(1.0), 0, 7).unwrap();
    sim.run(&mut Log::default()).unwrap();
    let err = sim.inject(t(0.5), 0, 1).unwrap_err();
    assert!(matches!(err, DevsError::InputInPast { .. }), "{err:?}");
}

fn flatten_error(root: Coupled<Msg>) -> DevsError {
    match Simulator::new(root, Engine::Sequential) {
        Ok(_) => panic!("wiring error not caught"),
        Err(e) => e,
    }
}

fn two_atoms() -> Coupled<Msg> {
    let mut root = Coupled::new("root");
    root.input("in");
    root.add_atomic("a", Recorder::new(1.0, 1.0, 1));
    root.add_atomic("b", Recorder::new(1.0, 1.0, 1));
    root
}

#[test]
fn wiring_errors_are_reported_when_the_model_is_built() {
    let mut c = two_atoms();
    c.ic("a", "out", "ghost", "in0");
    let e = flatten_error(c);
    assert_eq!(
        e,
        DevsError::UnknownModel {
            coupled: "root".into(),
            model: "ghost".into()
        }
    );
    assert!(e.to_string().contains("ghost"));

    let mut c = two_atoms();
    c.ic("a", "out", "b", "nope");
    let e = flatten_error(c);
    assert!(
        matches!(&e, DevsError::UnknownPort { model, port, direction }
            if model == "root.b" && port == "nope" && *direction == "input"),
        "{e:?}"
    );

    let mut c = two_atoms();
    c.ic("a", "wrong_out", "b", "in0");
    assert!(matches!(
        flatten_error(c),
        DevsError::UnknownPort {
            direction: "output",
            ..
        }
    ));

    let mut c = two_atoms();
    c.eic("missing", "a", "in0");
    assert!(matches!(
        flatten_error(c),
        DevsError::UnknownPort { direction: "input", ref model, .. } if model == "root"
    ));

    let mut c = two_atoms();
    c.add_atomic("a", Recorder::new(1.0, 1.0, 1));
    assert_eq!(
        flatten_error(c),
        DevsError::DuplicateModel {
            coupled: "root".into(),
            model: "a".into()
        }
    );

    let mut c = two_atoms();
    c.ic("a", "out", "a", "in0");
    let e = flatten_error(c);
    assert!(
        matches!(&e, DevsError::SelfCoupling { model, .. } if model == "a"),
        "{e:?}"
    );
    assert!(e.to_string().contains("itself"));

    // An error deep in the hierarchy names the full path.
    let mut inner = Coupled::new("inner");
    inner.add_atomic("x", Recorder::new(1.0, 1.0, 1));
    inner.ic("x", "out", "y", "in0");
    let mut root = Coupled::new("root");
    root.add_coupled(inner);
    assert_eq!(
        flatten_error(root),
        DevsError::UnknownModel {
            coupled: "root.inner".into(),
            model: "y".into()
        }
    );
}

/// Sends its value + 1 on every internal event; after any input it is imminent at once.
struct PingPong {
    sigma: f64,
}

impl Atomic<Msg> for PingPong {
    fn input_ports(&self) -> Vec<String> {
        vec!["in".into()]
    }
    fn output_ports(&self) -> Vec<String> {
        vec!["out".into()]
    }
    fn time_advance(&self) -> f64 {
        self.sigma
    }
    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        out.send(0, 1);
    }
    fn internal(&mut self, _t: Time) {
        self.sigma = f64::INFINITY;
    }
    fn external(&mut self, _t: Time, _e: f64, _bag: &Bag<Msg>) {
        self.sigma = 0.0;
    }
}

#[test]
fn zero_time_livelock_is_caught_and_names_the_models() {
    let mut root = Coupled::new("root");
    root.add_atomic("idle", Recorder::new(f64::INFINITY, f64::INFINITY, 1));
    root.add_atomic("ping", PingPong { sigma: 3.0 });
    root.add_atomic(
        "pong",
        PingPong {
            sigma: f64::INFINITY,
        },
    );
    root.ic("ping", "out", "pong", "in")
        .ic("pong", "out", "ping", "in");
    let mut sim = Simulator::new(root, Engine::Sequential).unwrap();
    sim.set_livelock_bound(1000);
    let err = sim.run(&mut Log::default()).unwrap_err();
    match &err {
        DevsError::Livelock {
            time,
            transitions,
            models,
            cause,
        } => {
            assert_eq!(*time, t(3.0));
            assert_eq!(*cause, None, "the kernel alone knows no cause");
            assert!(*transitions > 1000 && *transitions <= 1002, "{transitions}");
            // The loop alternates: the last step holds one of the two, never the idle model.
            assert!(
                models.iter().all(|m| m == "root.ping" || m == "root.pong"),
                "{models:?}"
            );
            assert!(!models.is_empty());
        }
        e => panic!("expected a livelock, got {e:?}"),
    }
    assert!(err.to_string().contains("root.p"));
    // A generous bound lets a finite zero-time cascade through (DEVStone's are long).
    assert!(sim.stats().max_transitions_at_one_instant > 1000);
}

#[test]
fn a_wide_step_runs_every_model_once_in_flattened_order_with_its_kind() {
    // 1 emitter + 240 recorders; even recorders have their own event at t = 1, and every
    // third one receives the emitter's message at t = 1 (couplings declared in reverse). Wide
    // enough (80 receivers) for the simulator's dense path of ordering receivers.
    let mut root = Coupled::new("root");
    root.add_atomic("e", Emitter::new(vec![(1.0, vec![(0, 9)])], 1));
    for k in 0..240 {
        let first = if k % 2 == 0 { 1.0 } else { f64::INFINITY };
        root.add_atomic(format!("r{k}"), Recorder::new(first, f64::INFINITY, 1));
    }
    for k in (0..240).rev().filter(|k| k % 3 == 0) {
        root.ic("e", "out0", &format!("r{k}"), "in0");
    }
    let mut sim = Simulator::new(root, Engine::Sequential).unwrap();
    let mut log = Log::default();
    sim.step(&mut log).unwrap();
    let mut expected = vec![(1.0, 0, TransitionKind::Internal)];
    for k in 0..240u32 {
        let kind = match (k % 2 == 0, k % 3 == 0) {
            (true, true) => TransitionKind::Confluent,
            (true, false) => TransitionKind::Internal,
            (false, true) => TransitionKind::External,
            (false, false) => continue,
        };
        expected.push((1.0, k + 1, kind));
    }
    assert_eq!(log.transitions, expected);
    assert_eq!(sim.stats().delivered, 80);
    // Nothing left over for the next step: every bag was consumed once.
    assert!(sim.next_time().is_infinite());
}
