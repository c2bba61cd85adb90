//! Docking sites: a docking rule's `sites` are a vesicle's own, apart from the valence that
//! synapsin binds; without the key docking takes a valence site.

use tps_devs::devs::{Engine, Time};
use tps_devs::scene::parse_scene;
use tps_devs::tps::msg::TetherEnd;
use tps_devs::tps::run::TpsRun;

/// Vesicles of valence 1 in a sphere whose whole membrane docks them, with synapsin that
/// binds at every contact and tethers that never break.
fn scene(sites: Option<u32>) -> String {
    let sites = sites.map_or(String::new(), |n| format!("sites = {n}\n"));
    format!(
        r#"
seed = 3

[space]
sphere = {{ radius = 120.0 }}

[[species]]
name = "vesicle"
radius = 20.0
valence = 1
ri = {{ rate = 1.0, kt = 30.0 }}

[[species]]
name = "synapsin"
radius = 5.0
mass = 0.25
valence = 2
ri = {{ rate = 1.0, kt = 30.0 }}

[[generate]]
species = "vesicle"
count = 12
kt = 30.0

[[generate]]
species = "synapsin"
count = 40
kt = 30.0

[[binding]]
species = ["synapsin", "vesicle"]
probability = 1.0
length = 31.0

[[docking]]
species = "vesicle"
axis = [0.0, 0.0, -1.0]
cap_radius = 376.0
probability = 1.0
length = 6.0
{sites}"#
    )
}

/// Per vesicle at t = 400: (tethers to the membrane, tethers to synapsin).
fn vesicle_links(sites: Option<u32>) -> Vec<(usize, usize)> {
    let s = parse_scene(&scene(sites), "docking.toml").unwrap();
    let mut r = TpsRun::new(s.system.build("TPS"), Engine::Sequential, false).unwrap();
    r.run_until(Time::new(400.0).unwrap(), |_| {}).unwrap();
    r.responder()
        .particles()
        .iter()
        .filter(|p| p.species == 0)
        .map(|p| {
            let wall = p
                .links
                .iter()
                .filter(|l| matches!(l.tether.other, TetherEnd::Anchor(_)))
                .count();
            (wall, p.links.len() - wall)
        })
        .collect()
}

#[test]
fn docking_takes_a_valence_site_unless_the_rule_gives_sites() {
    // Valence 1 and no sites: a vesicle holds one tether, to the membrane or to synapsin.
    let shared = vesicle_links(None);
    assert!(shared.iter().all(|&(w, b)| w + b <= 1), "{shared:?}");
    assert!(shared.iter().any(|&(w, _)| w == 1), "some dock: {shared:?}");
    assert!(shared.iter().any(|&(_, b)| b == 1), "some bind: {shared:?}");
    // One docking site of its own: docked vesicles still bind synapsin with their valence.
    let own = vesicle_links(Some(1));
    assert!(own.iter().all(|&(w, b)| w <= 1 && b <= 1), "{own:?}");
    assert!(
        own.iter().any(|&(w, b)| w == 1 && b == 1),
        "a docked vesicle binds synapsin too: {own:?}"
    );
    // Two sites: a vesicle may dock twice, never more.
    let two = vesicle_links(Some(2));
    assert!(two.iter().all(|&(w, b)| w <= 2 && b <= 1), "{two:?}");
}

#[test]
fn docking_sites_must_be_a_positive_count_agreed_by_every_rule_of_a_species() {
    for (edit, reason) in [
        ("sites = 0\n", "positive count"),
        ("sites = -2\n", "positive count"),
    ] {
        let text = scene(None) + edit;
        let e = parse_scene(&text, "docking.toml").unwrap_err().to_string();
        assert!(
            e.contains("docking.toml") && e.contains("docking[0].sites") && e.contains(reason),
            "{e}"
        );
    }
    let second = "\n[[docking]]\nspecies = \"vesicle\"\naxis = [0.0, 0.0, 1.0]\n\
                  cap_radius = 50.0\nprobability = 1.0\nlength = 6.0\n";
    let e = parse_scene(&(scene(Some(1)) + second), "docking.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("docking[1].sites") && e.contains("same sites"),
        "{e}"
    );
    assert!(parse_scene(&(scene(Some(1)) + second + "sites = 1\n"), "d.toml").is_ok());
    // With sites of its own, a species of valence 0 may dock.
    let binding =
        "[[binding]]\nspecies = [\"synapsin\", \"vesicle\"]\nprobability = 1.0\nlength = 31.0\n";
    for (sites, ok) in [(None, false), (Some(1), true)] {
        let text = scene(sites)
            .replace("valence = 1", "valence = 0")
            .replace(binding, "");
        assert!(!text.contains("[[binding]]"));
        let got = parse_scene(&text, "docking.toml");
        assert_eq!(got.is_ok(), ok, "sites {sites:?}: {:?}", got.err());
    }
}
