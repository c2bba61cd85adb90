//! Embedding the nerve terminal: your own stimulus protocol in place of `action`.
//!
//! `Bursts` is an ordinary PDEVS atomic model written against the library's `Atomic`
//! trait: it fires bursts of action potentials (a few spikes at a high rate, then a pause).
//! `Pnt::build_with` couples it into the PNT model of Figure 12 where `action` would be:
//! its `ap` output goes to `fusion` and `kinase`, which never learn who sent it. The run is
//! observed with the same observables as `tps-devs run` (Figure 15's and the rest).
//!
//! Run with `cargo run --release --example embed` (a few seconds).

use tps_devs::devs::{Atomic, Bag, Outbox, Time};
use tps_devs::pnt::observe::{run_pnt_model, PntRunOptions};
use tps_devs::pnt::{Pnt, DEFAULT_SCENE};
use tps_devs::scene::parse_scene;
use tps_devs::tps::msg::{Msg, Signal};

/// `bursts` bursts of `spikes` action potentials `spacing` apart, a burst every `period`,
/// the first at `start`. Action potentials are numbered from 0 across all bursts, as the
/// PNT's models expect.
struct Bursts {
    start: f64,
    period: f64,
    spacing: f64,
    spikes: u32,
    bursts: u32,
    /// Action potentials fired so far.
    fired: u32,
}

impl Bursts {
    /// Time of action potential number `k`.
    fn time_of(&self, k: u32) -> f64 {
        let (burst, spike) = (k / self.spikes, k % self.spikes);
        self.start + burst as f64 * self.period + spike as f64 * self.spacing
    }
}

impl Atomic<Msg> for Bursts {
    fn output_ports(&self) -> Vec<String> {
        vec!["ap".into()]
    }
    // Its schedule is absolute times, so it says when via next_event_time instead.
    fn time_advance(&self) -> f64 {
        f64::INFINITY
    }
    fn next_event_time(&self, _last: Time) -> Time {
        if self.fired < self.spikes * self.bursts {
            Time::new(self.time_of(self.fired)).expect("finite burst times")
        } else {
            Time::INFINITY
        }
    }
    fn output(&self, _t: Time, out: &mut Outbox<Msg>) {
        out.send(0, Msg::Signal(Signal::ActionPotential(self.fired)));
    }
    fn internal(&mut self, _t: Time) {
        self.fired += 1;
    }
    fn external(&mut self, _t: Time, _e: f64, _bag: &Bag<Msg>) {}
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // A smaller terminal than the default one, so that this runs in seconds: a quarter of
    // the vesicles and synapsin, the same proportions. The scene's own action potentials
    // are replaced by the bursts.
    let text = DEFAULT_SCENE
        .replace("count = 200", "count = 50")
        .replace("count = 1000", "count = 250");
    let pnt = Pnt::from_scene(parse_scene(&text, "embed example")?)?;
    let bursts = Bursts {
        start: 300.0,
        period: 150.0,
        spacing: 4.0,
        spikes: 3,
        bursts: 2,
        fired: 0,
    };
    let res = run_pnt_model(
        &pnt,
        pnt.build_with(bursts),
        &PntRunOptions {
            until: Some(600.0),
            ..PntRunOptions::default()
        },
    )?;
    println!("action potentials at {:?}", res.action_potentials);
    println!("     t  remaining  docked  released  bound  clusters");
    for s in res.samples.iter().step_by(10) {
        println!(
            "{:6.0}  {:9}  {:6}  {:8}  {:5.2}  {:8}",
            s.t,
            s.vesicles_remaining,
            s.docked,
            s.released_total,
            s.bound_synapsin_fraction,
            s.clusters
        );
    }
    let last = res.samples.last().expect("a run has samples");
    println!(
        "{} physics events in {:.2} s; {} of {} vesicles released",
        res.stats.events,
        res.stats.wall_seconds,
        last.released_total,
        res.samples[0].vesicles_remaining
    );
    Ok(())
}
