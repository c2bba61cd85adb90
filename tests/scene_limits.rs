//! A scene too big for the machine fails before the run, saying how much it needs.

use tps_devs::scene::parse_scene;
use tps_devs::scene::spec::{check_memory, BYTES_PER_PARTICLE};

#[test]
fn memory_need_is_checked_against_what_is_available() {
    let gib = 1u64 << 30;
    assert!(check_memory(1000, Some(gib)).is_ok());
    let err = check_memory(20_000_000, Some(gib)).unwrap_err();
    assert!(
        err.contains("20000000 particles") && err.contains("GiB"),
        "{err}"
    );
    // The estimate is the documented per-particle cost.
    assert!(check_memory((gib / BYTES_PER_PARTICLE) as i64, Some(gib)).is_ok());
    assert!(check_memory((gib / BYTES_PER_PARTICLE) as i64 + 1, Some(gib)).is_err());
}

#[test]
fn a_huge_generate_count_is_refused_before_placing_anything() {
    let text = "[space]\nbox = [1e4, 1e4, 1e4]\n[[species]]\nname = \"A\"\nradius = 0.5\n\
                [[generate]]\nspecies = \"A\"\ncount = 40000000\n";
    // Placing them would not end in the test's time: the refusal comes first.
    let err = parse_scene(text, "huge.toml").unwrap_err();
    // 4e7 particles need ~60 GiB, more than this 24 GiB machine has (or the hard cap).
    assert_eq!(err.key, "generate", "{err}");
    assert!(
        err.reason.contains("GiB") || err.reason.contains("particles in all"),
        "{err}"
    );
}

#[test]
fn a_sample_or_frame_interval_that_asks_for_too_many_stops_is_refused_before_the_run() {
    use tps_devs::pnt::observe::{run_pnt, PntRunOptions, MAX_STOPS};
    use tps_devs::pnt::{Pnt, DEFAULT_SCENE};
    let text = DEFAULT_SCENE.replace("sample_interval = 5.0", "sample_interval = 1e-9");
    assert_ne!(
        text, DEFAULT_SCENE,
        "the default scene lost its sample interval"
    );
    let pnt = Pnt::from_scene(parse_scene(&text, "tiny.toml").unwrap()).unwrap();
    // 1.5e12 samples would not end in the test's time: the refusal comes before the run.
    let err = run_pnt(&pnt, &PntRunOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("tiny.toml") && err.contains("pnt.sample_interval"),
        "{err}"
    );
    // Frames count the same way, and the limit itself is allowed.
    let pnt = Pnt::from_scene(parse_scene(DEFAULT_SCENE, "d.toml").unwrap()).unwrap();
    let until = pnt.spec.until;
    let o = |xyz: f64| PntRunOptions {
        xyz_every: Some(xyz),
        out: Some(std::env::temp_dir().join(format!("tps-devs-limits-{}", std::process::id()))),
        ..PntRunOptions::default()
    };
    let err = run_pnt(&pnt, &o(until / (2.0 * MAX_STOPS)))
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("--xyz-every"), "{err}");
}
