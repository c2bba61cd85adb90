//! Fuzzing resume with real checkpoints: the payload of a TPS run's and a nerve-terminal
//! run's checkpoint is damaged and sealed again with a correct checksum (as a bug or a
//! hand edit would leave it, which the checksum cannot catch), and `resume` is run on it.
//! Every case must end in a clear error or a finished run: never a panic. (The random
//! damage of a disk or a copy is caught earlier, by the checksum: `tests/fuzz_inputs.rs`.)

use std::path::{Path, PathBuf};
use std::process::Command;

use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use tps_devs::app::{resume_file, ResumeArgs};
use tps_devs::checkpoint::{list_checkpoints, seal_payload, CRATE_VERSION, MAGIC};
use tps_devs::scene::gas::GasOptions;
use tps_devs::scene::spec::Lattice;

const BIN: &str = env!("CARGO_BIN_EXE_tps-devs");
const PNT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/pnt-compact.toml");

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tps-devs-fzres-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn runner(cases: u32) -> TestRunner {
    let cases = std::env::var("TPS_DEVS_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    TestRunner::new(Config {
        cases,
        failure_persistence: None,
        ..Config::default()
    })
}

/// The first checkpoint of a run of `scene` with `args`.
fn checkpoint_of(dir: &Path, scene: &str, args: &[&str]) -> Vec<u8> {
    let out = dir.join("run");
    let o = Command::new(BIN)
        .args(["run", scene, "--out", out.to_str().unwrap(), "--quiet"])
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{o:?}");
    let files = list_checkpoints(&out.join("checkpoints")).unwrap();
    std::fs::read(&files[0].1).unwrap()
}

/// Length of the container header before the payload.
fn header_len() -> usize {
    MAGIC.len() + 4 + 2 + CRATE_VERSION.len() + 8
}
/// One damage to a payload: a byte changed, or an 8-byte word (an f64, a length) replaced.
#[derive(Debug, Clone)]
enum Damage {
    Byte(usize, u8),
    Word(usize, u64),
}

fn damage() -> impl Strategy<Value = Damage> {
    let i = any::<usize>();
    let words = prop_oneof![
        Just(f64::NAN.to_bits()),
        Just(f64::INFINITY.to_bits()),
        Just((-1.0f64).to_bits()),
        Just(1e300f64.to_bits()),
        Just(u64::MAX),
        Just(0),
        any::<u64>(),
    ];
    prop_oneof![
        (i, any::<u8>()).prop_map(|(k, b)| Damage::Byte(k, b)),
        (i, words).prop_map(|(k, w)| Damage::Word(k, w)),
    ]
}

fn hurt(mut b: Vec<u8>, d: &Damage) -> Vec<u8> {
    match *d {
        Damage::Byte(k, x) => {
            let n = b.len();
            b[k % n] = x;
        }
        Damage::Word(k, w) => {
            let k = k % (b.len() - 7);
            b[k..k + 8].copy_from_slice(&w.to_le_bytes());
        }
    }
    b
}

/// Resumes damaged copies of the checkpoint `good` for a short while; every outcome but a
/// panic is fine. Returns how many cases resumed without an error (a damage in a part of the
/// state that does not matter, or one that only changes the physics).
///
/// The scene's text inside the payload is left whole: a damaged scene is a different scene,
/// which `tests/fuzz_inputs.rs` fuzzes, and one asking for 10^6 particles would spend the
/// case placing them.
fn fuzz(tag: &str, good: &[u8], scene_text: &str, args: ResumeArgs, cases: u32) -> u32 {
    let dir = scratch(tag);
    let payload = &good[header_len()..good.len() - 8];
    assert_eq!(seal_payload(payload), good, "the container layout changed");
    let text = scene_text.as_bytes();
    let start = payload
        .windows(text.len())
        .position(|w| w == text)
        .expect("the payload holds the scene text");
    let end = start + text.len();
    let rest = [&payload[..start], &payload[end..]].concat();
    let file = dir.join("damaged.tpsck");
    let ran = std::cell::Cell::new(0u32);
    let k = std::cell::Cell::new(0u32);
    runner(cases)
        .run(&prop::collection::vec(damage(), 1..3), |ds| {
            let r = ds.iter().fold(rest.clone(), hurt);
            let p = [&r[..start], text, &r[start..]].concat();
            std::fs::write(&file, seal_payload(&p)).unwrap();
            k.set(k.get() + 1);
            let mut a = args.clone();
            a.out = Some(dir.join(format!("out{}", k.get() % 4)));
            a.checkpoint = Some(dir.join("ck"));
            // A damaged state may be a legal but slow one (a particle at 1e300, say): each
            // case gets a budget, after which the run stops as Ctrl-C stops it.
            let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
            a.stop = Some(stop.clone());
            std::thread::spawn(move || {
                std::thread::sleep(std::time::Duration::from_secs(2));
                stop.store(true, std::sync::atomic::Ordering::Relaxed);
            });
            let t0 = std::time::Instant::now();
            let r = std::panic::catch_unwind(|| resume_file(&file, &a).map_err(|e| e.to_string()));
            if std::env::var_os("TPS_DEVS_FUZZ_SHOW").is_some() {
                eprintln!(
                    "case {} took {:.2} s: {:?}",
                    k.get(),
                    t0.elapsed().as_secs_f64(),
                    ds
                );
            }
            match r {
                Ok(Ok(_)) => ran.set(ran.get() + 1),
                Ok(Err(e)) if std::env::var_os("TPS_DEVS_FUZZ_SHOW").is_some() => {
                    eprintln!("refused: {e}")
                }
                Ok(Err(e)) => prop_assert!(!e.is_empty()),
                Err(_) => prop_assert!(false, "resume panicked on damage {:?}", ds),
            }
            Ok(())
        })
        .unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    ran.get()
}

#[test]
fn damaged_tps_checkpoints_resume_or_are_refused_without_a_panic() {
    let dir = scratch("tps-src");
    // A gas with random impulses: particles, the responder's schedules and RI streams.
    let scene = dir.join("gas.toml");
    let text = tps_devs::app::scene_gas(&GasOptions {
        n: 64,
        eta: 0.2,
        seed: 3,
        lattice: Lattice::Random,
        kt: 1.0,
        ri_rate: Some(0.5),
        ri_alpha: 0.3,
    })
    .unwrap();
    std::fs::write(&scene, &text).unwrap();
    let scene = scene.to_str().unwrap();
    let good = checkpoint_of(&dir, scene, &["--until", "2", "--checkpoint-every", "1"]);
    // The goal is where the checkpoint stands (a goal it is past is refused before its
    // state is used): the case reads, checks and builds the models from the damaged state.
    let file = dir.join("good.tpsck");
    std::fs::write(&file, &good).unwrap();
    let (job, _) = tps_devs::app::resume_job(&file, &ResumeArgs::default()).unwrap();
    let here = job.run.physics_events() - job.run.window_state().physics_events;
    let args = ResumeArgs {
        events: Some(here),
        checkpoint_every: Some(1e6),
        quiet: true,
        ..ResumeArgs::default()
    };
    let ran = fuzz("tps", &good, &text, args, 60);
    // Most bytes of a state are floats, so many damaged payloads still decode: the fuzz
    // reaches the models, not only the decoder.
    assert!(ran >= 4, "only {ran} damaged checkpoints got past decoding");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn damaged_nerve_terminal_checkpoints_resume_or_are_refused_without_a_panic() {
    let dir = scratch("pnt-src");
    let good = checkpoint_of(&dir, PNT, &["--until", "2", "--checkpoint-every", "1"]);
    let args = ResumeArgs {
        until: Some(1.5),
        checkpoint_every: Some(1e6),
        quiet: true,
        ..ResumeArgs::default()
    };
    let text = std::fs::read_to_string(PNT).unwrap();
    let ran = fuzz("pnt", &good, &text, args, 40);
    assert!(ran >= 4, "only {ran} damaged checkpoints got past decoding");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_checkpoint_whose_state_was_edited_is_refused_with_the_file_and_the_reason() {
    use tps_devs::checkpoint::{read_checkpoint, write_checkpoint, RunCheckpoint};
    use tps_devs::tps::msg::TetherEnd;
    let dir = scratch("edited");
    let good = dir.join("good.tpsck");
    std::fs::write(
        &good,
        checkpoint_of(&dir, PNT, &["--until", "2", "--checkpoint-every", "1"]),
    )
    .unwrap();
    let RunCheckpoint::Pnt(ck) = read_checkpoint::<RunCheckpoint>(&good).unwrap() else {
        panic!("not a nerve-terminal checkpoint");
    };
    let n = ck.state.tps.particles.len() as u32;
    type Edit = Box<dyn Fn(&mut tps_devs::pnt::resume::PntCheckpoint)>;
    let edits: [(&str, Edit); 4] = [
        (
            "names particle",
            Box::new(move |c| {
                let p = c.state.tps.particles.iter_mut().find(|p| {
                    p.links
                        .iter()
                        .any(|l| matches!(l.tether.other, TetherEnd::Particle(_)))
                });
                let l = p
                    .unwrap()
                    .links
                    .iter_mut()
                    .find(|l| matches!(l.tether.other, TetherEnd::Particle(_)));
                l.unwrap().tether.other = TetherEnd::Particle(n + 5);
            }),
        ),
        (
            "is not finite",
            Box::new(|c| c.state.tps.particles[3].traj.v.y = f64::NAN),
        ),
        (
            "action potentials fired",
            Box::new(|c| c.state.upper.fired = 99),
        ),
        (
            "docked vesicle",
            Box::new(move |c| c.state.upper.fusion.docked.push(n)),
        ),
    ];
    for (reason, edit) in edits {
        let mut bad = ck.clone();
        edit(&mut bad);
        let file = dir.join("edited.tpsck");
        write_checkpoint(&file, &RunCheckpoint::Pnt(bad)).unwrap();
        let args = ResumeArgs {
            until: Some(1.5),
            quiet: true,
            out: Some(dir.join("out")),
            ..ResumeArgs::default()
        };
        let e = resume_file(&file, &args).unwrap_err().to_string();
        assert!(
            e.contains("edited.tpsck") && e.contains(reason),
            "{reason}: {e}"
        );
    }
    // The unedited checkpoint resumes.
    let args = ResumeArgs {
        until: Some(1.5),
        quiet: true,
        out: Some(dir.join("out")),
        ..ResumeArgs::default()
    };
    resume_file(&good, &args).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}
