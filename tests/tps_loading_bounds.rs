//! Loading and restitution cannot create energy. A load replaces two members' velocities
//! by a common one, keeping the pair's momentum, so it takes away internal kinetic energy;
//! restitution gives back the velocities each load took (their momenta sum to zero), so it
//! restores exactly that internal energy whatever the group's common velocity has become
//! meanwhile (the cross term V·Σ m u vanishes). Walls and pair collisions are elastic
//! (e = 1). So the kinetic energy of an elastic scene with loading never exceeds its
//! initial value, beyond rounding (1e-9 relative, as in tps_conservation.rs), and no pair
//! overlaps beyond the 1e-9 of tps_tethers.rs.

mod tps_support;

use tps_support::*;

fn heavy_and_light(restitution_time: f64, space: &str) -> String {
    format!(
        "seed = 4\n[loading]\nrestitution_time = {restitution_time:?}\n[space]\n{space}\n\n\
         [[species]]\nname = \"H\"\nradius = 0.9\nmass = 40.0\n\n\
         [[species]]\nname = \"L\"\nradius = 0.25\nmass = 0.5\n\n\
         [[generate]]\nspecies = \"H\"\ncount = 25\nkt = 1.0\n\n\
         [[generate]]\nspecies = \"L\"\ncount = 150\nkt = 1.0\n"
    )
}

/// Runs 30 000 events of the heavy–light scene, checking the energy bound after every
/// thousand and the overlap; returns the loads made. With restitution time 0 (exact
/// collisions, no loading) the energy must also not fall, beyond rounding.
fn check(restitution_time: f64, space: &str) -> u64 {
    let sc = scene(&heavy_and_light(restitution_time, space));
    let mut run = start(&sc);
    let (e0, _, _) = kinetics(&run);
    let mut g = geometry(&run, run.now());
    for k in 0..30 {
        run.run_events(1000, |_| {}).unwrap();
        let t = run.now();
        let (e, _, _) = kinetics(&run);
        assert!(
            e <= e0 * (1.0 + 1e-9),
            "restitution time {restitution_time}, {space}: kinetic energy {e0} -> {e} after {} events",
            1000 * (k + 1)
        );
        if restitution_time == 0.0 {
            assert!(
                e >= e0 * (1.0 - 1e-9),
                "exact collisions, {space}: kinetic energy {e0} -> {e} after {} events",
                1000 * (k + 1)
            );
        }
        g.merge(geometry(&run, t));
    }
    assert!(g.overlap < 1e-9, "{g:?}");
    run.responder().stats().loads
}

#[test]
fn exact_loading_keeps_the_energy() {
    // Restitution time 0 is exact collisions: no load is made, and the energy stays.
    assert_eq!(check(0.0, "sphere = { radius = 6.0 }"), 0);
}

#[test]
fn loading_never_creates_energy() {
    // Each scene loads, so the bound is tested where loads and restitutions happen.
    let loads = check(0.05, "sphere = { radius = 6.0 }");
    assert!(loads > 100, "only {loads} loads in the sphere");
    let loads = check(
        0.5,
        "box = [10.0, 10.0, 10.0]\nperiodic = [true, true, true]",
    );
    assert!(loads > 100, "only {loads} loads in the box");
}

#[test]
fn loading_with_taut_tethers_never_creates_energy_and_keeps_momentum() {
    // Chains of beads tethered at d_t − d_b = 1e-6 (scenes/stiff/taut_chains.toml, elastic,
    // no RI): every load meets tethers, and a tether from outside a loaded group pulls the
    // group whole (`Responder::body_group`). Tether impulses between groups conserve
    // momentum like pair collisions, so the total momentum moves only at wall collisions;
    // the chains sit mid-box and the check stops at the first wall record.
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/stiff/taut_chains.toml");
    let text = std::fs::read_to_string(path).unwrap().replace(
        "seed = 1\n",
        "seed = 1\n[loading]\nrestitution_time = 0.01\n",
    );
    let mut run = start(&scene(&text));
    let (e0, p0, s0) = kinetics(&run);
    let mut loads = 0;
    for k in 0..40 {
        run.run_events(1000, |_| {}).unwrap();
        let t = run.now();
        let (e, p, _) = kinetics(&run);
        assert!(
            e <= e0 * (1.0 + 1e-9),
            "kinetic energy {e0} -> {e} after {} events",
            1000 * (k + 1)
        );
        if run.trace.tally().wall_collisions == 0 {
            assert!(
                (p - p0).length() <= 1e-12 * s0,
                "momentum {p0} -> {p} after {} events",
                1000 * (k + 1)
            );
        }
        let g = geometry(&run, t);
        assert!(g.overlap < 1e-9 && g.tether_excess < 1e-9, "{g:?}");
        loads = run.responder().stats().loads;
    }
    assert!(loads > 100, "only {loads} loads");
}
