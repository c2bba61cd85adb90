//! Loading and restitution: momentum through loads and restitutions of groups of three and
//! more, the forest invariants, and exactness when the restitution time is zero.

use tps_devs::devs::Engine;
use tps_devs::scene::parse_scene;
use tps_devs::tps::responder::Responder;
use tps_devs::tps::run::{Provenance, TpsRun};

/// Light particles rattling between heavy ones in a walled box, in two dimensions' worth of
/// crowding (a thin slab), so that loaded groups grow.
fn scene(restitution_time: f64) -> String {
    format!(
        "seed = 9\n[loading]\nrestitution_time = {restitution_time}\n\
         [space]\nbox = [14.0, 14.0, 2.2]\n\n\
         [[species]]\nname = \"heavy\"\nradius = 1.0\nmass = 50.0\n\
         [[species]]\nname = \"light\"\nradius = 0.25\nmass = 0.5\n\n\
         [[generate]]\nspecies = \"heavy\"\ncount = 20\nkt = 1.0\n\
         [[generate]]\nspecies = \"light\"\ncount = 120\nkt = 1.0\n"
    )
}

fn momentum(r: &Responder) -> (glam::DVec3, f64) {
    let mut p = glam::DVec3::ZERO;
    let mut scale = 0.0;
    for q in r.particles() {
        let m = r.world().mass(q.species);
        p += m * q.traj.v;
        scale += m * q.traj.v.length();
    }
    (p, scale)
}

#[test]
fn loaded_groups_of_three_and_more_conserve_momentum_and_stay_a_forest() {
    let s = parse_scene(&scene(0.05), "loading.toml").unwrap();
    let mut run = TpsRun::new(s.system.build("TPS"), Engine::Sequential, false).unwrap();
    // Walls take momentum, so compare only between wall hits: check the pair law by
    // the momentum change of each step excluding wall collisions. A wall collision's
    // record is output one step after the responder applied it, so a step's change is
    // checked once the next step has shown no new wall record either.
    let mut last_walls = 0;
    let (mut p0, _) = momentum(run.responder());
    let mut unchecked: Option<(f64, f64)> = None;
    let mut checked = 0;
    for _ in 0..200_000 {
        run.step().unwrap();
        let walls = run.trace.tally().wall_collisions;
        let r = run.responder();
        let (p, scale) = momentum(r);
        if walls == last_walls {
            if let Some((moved, scale)) = unchecked {
                assert!(moved <= 1e-10 * scale, "momentum moved by {moved}");
                checked += 1;
            }
            unchecked = Some(((p - p0).length(), scale));
        } else {
            unchecked = None;
        }
        last_walls = walls;
        p0 = p;
        for g in r.groups() {
            // A forest: a connected group of k particles holds exactly k − 1 loads.
            assert_eq!(g.edges + 1, g.members.len(), "a merge closed a cycle");
            let mut seen = std::collections::HashSet::new();
            for &m in &g.members {
                assert!(seen.insert(m), "particle {m} twice in a group");
            }
        }
    }
    // The law was checked on most steps, not only between rare quiet spells.
    assert!(
        checked > 100_000,
        "momentum checked on {checked} of 200000 steps"
    );
    let st = run.stats(Provenance::default());
    assert!(st.max_overlap < 1e-6, "overlap {}", st.max_overlap);
    let rs = run.responder().stats();
    assert!(rs.loads > 100 && rs.restitutions > 10, "{rs:?}");
    assert!(rs.max_group_size >= 3, "no group of three formed: {rs:?}");
}

#[test]
fn zero_restitution_time_is_the_exact_run() {
    let exact = scene(0.0).replace("[loading]\nrestitution_time = 0\n", "");
    assert!(!exact.contains("[loading]"));
    let run = |text: &str| {
        let s = parse_scene(text, "l.toml").unwrap();
        let mut r = TpsRun::new(s.system.build("TPS"), Engine::Sequential, false).unwrap();
        r.run_events(20_000, |_| {}).unwrap();
        r.stats(Provenance::default()).trace_hash
    };
    assert_eq!(run(&scene(0.0)), run(&exact));
    assert_ne!(run(&scene(0.05)), run(&exact), "loading changes the run");
}

#[test]
fn loading_takes_fewer_events_for_the_same_simulated_time() {
    let events = |text: &str| {
        let s = parse_scene(text, "l.toml").unwrap();
        let mut r = TpsRun::new(s.system.build("TPS"), Engine::Sequential, false).unwrap();
        r.run_until(tps_devs::devs::Time::new(20.0).unwrap(), |_| {})
            .unwrap();
        let st = r.stats(Provenance::default());
        assert!(st.max_overlap < 1e-6, "overlap {}", st.max_overlap);
        st.events
    };
    let exact = events(&scene(0.0));
    let loaded = events(&scene(0.2));
    assert!(
        loaded < exact,
        "loading should save events: {loaded} vs exact {exact}"
    );
}
