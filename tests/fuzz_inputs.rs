//! Fuzzing the inputs a user hands the program: scene files (the TOML parser, the scene
//! validator and the PNT table) and checkpoint files. Arbitrary bytes and mutations of valid
//! inputs (flipped bytes, truncation, spliced keys, huge, negative and non-finite numbers)
//! must give `Ok` or an error naming the file (and, for scenes, the key) and a reason; never
//! a panic, a hang or a huge allocation. Every file in `fuzz/corpus/` is replayed too.
//!
//! The short runs here take a few seconds; `cargo test --release --test fuzz_inputs --
//! --ignored` runs the long ones (or set `TPS_DEVS_FUZZ_CASES`).

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use proptest::test_runner::{Config, TestCaseError, TestRunner};
use serde::{Deserialize, Serialize};

use tps_devs::checkpoint::{
    decode_checkpoint, encode_checkpoint, seal_payload, CheckpointFault, CRATE_VERSION,
    FORMAT_VERSION, MAGIC,
};
use tps_devs::pnt::Pnt;
use tps_devs::scene::parse_scene;

const FILE: &str = "fuzz.toml";

fn corpus(kind: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(kind)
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

// ---- scenes ------------------------------------------------------------------------------

/// Parses, validates and (for a nerve terminal) reads the `[pnt]` table: the whole path a
/// scene takes before a run. Errors must name the file and give a reason.
fn check_scene(text: &str) -> Result<(), TestCaseError> {
    let scene = match parse_scene(text, FILE) {
        Ok(s) => s,
        Err(e) => {
            prop_assert_eq!(&e.file, FILE);
            prop_assert!(!e.reason.is_empty(), "empty reason: {:?}", e);
            return Ok(());
        }
    };
    // Whatever validated is within the limits.
    prop_assert!(scene.system.particles.len() as i64 <= tps_devs::scene::spec::MAX_PARTICLES);
    if scene.spec.pnt.is_some() {
        if let Err(e) = Pnt::from_scene(scene) {
            prop_assert_eq!(&e.file, FILE);
            prop_assert!(!e.key.is_empty() && !e.reason.is_empty(), "{:?}", e);
        }
    }
    Ok(())
}

/// Valid scenes to mutate: the shipped ones (smallest first) and a few small ones that use
/// the other parts of the format.
fn seeds() -> Vec<String> {
    let mut v = vec![
        tps_devs::pnt::DEFAULT_SCENE.to_owned(),
        std::fs::read_to_string(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/pnt-membrane.toml"),
        )
        .unwrap(),
    ];
    let dir = corpus("scene");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            p.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with("valid-")
        })
        .collect();
    files.sort();
    for f in files {
        v.push(std::fs::read_to_string(f).unwrap());
    }
    v
}

/// Values spliced into a scene: huge, tiny, negative, non-finite, of the wrong type.
const VALUES: &[&str] = &[
    "1e15",
    "1000000000000",
    "1000000000000000",
    "9223372036854775807",
    "-9223372036854775808",
    "99999999999999999999",
    "-1",
    "0",
    "-0.0",
    "1e-320",
    "1e308",
    "-1e308",
    "nan",
    "inf",
    "-inf",
    "\"x\"",
    "[]",
    "[1.0, 2.0]",
    "[nan, 0.0, 1e300]",
    "{}",
    "true",
    "0.5",
];

/// Lines inserted into a scene: sections, repeated keys, impossible requests.
const SNIPPETS: &[&str] = &[
    "[[generate]]\nspecies = \"vesicle\"\ncount = 1000000000000",
    "[[generate]]\nspecies = \"vesicle\"\ncount = 9223372036854775807",
    "n = 1e15",
    "[[tethers]]\na = 0\nb = 9999999999\nlength = 1.0",
    "[[tethers]]\na = -1\nb = 0\nlength = nan",
    "[pnt.membrane]\nspecies = \"vesicle\"\nspacing = 1e-9",
    "[pnt.membrane]\nspecies = \"synapsin\"\nspacing = 0.001\nslack = 1.0",
    "action_potentials = { start = 0.0, interval = 1e-300, count = 9223372036854775807 }",
    "[space]\nbox = [1e300, 1e300, 1e300]\nperiodic = [true, true, true]",
    "[[species]]\nname = \"vesicle\"\nradius = 1.0",
    "[loading]\nrestitution_time = -1.0",
    "start_time = 1e300",
    "seed = -1",
    "[",
    "]]",
    "\"",
    "x = \"\\u0000\"",
];

#[derive(Debug, Clone)]
enum Edit {
    SetValue(usize, usize),
    RenameKey(usize, usize),
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    Insert(usize, usize),
    FlipByte(usize, u8),
    Truncate(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    let i = any::<usize>();
    prop_oneof![
        3 => (i, 0..VALUES.len()).prop_map(|(l, v)| Edit::SetValue(l, v)),
        1 => (i, i).prop_map(|(a, b)| Edit::RenameKey(a, b)),
        1 => i.prop_map(Edit::DeleteLine),
        1 => i.prop_map(Edit::DuplicateLine),
        1 => (i, i).prop_map(|(a, b)| Edit::SwapLines(a, b)),
        2 => (i, 0..SNIPPETS.len()).prop_map(|(l, s)| Edit::Insert(l, s)),
        1 => (i, any::<u8>()).prop_map(|(k, b)| Edit::FlipByte(k, b)),
        1 => i.prop_map(Edit::Truncate),
    ]
}

fn apply(text: &str, e: &Edit) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let n = lines.len().max(1);
    match *e {
        Edit::SetValue(l, v) => {
            // The l-th line that assigns a value (any line with '=', cycling).
            let assigns: Vec<usize> = (0..lines.len())
                .filter(|&k| lines[k].contains('='))
                .collect();
            if let Some(&k) = assigns.get(l % assigns.len().max(1)) {
                let key = lines[k].split('=').next().unwrap().to_owned();
                lines[k] = format!("{key}= {}", VALUES[v]);
            }
        }
        Edit::RenameKey(a, b) => {
            let assigns: Vec<usize> = (0..lines.len())
                .filter(|&k| lines[k].contains('='))
                .collect();
            if !assigns.is_empty() {
                let (ka, kb) = (assigns[a % assigns.len()], assigns[b % assigns.len()]);
                let key = lines[kb].split('=').next().unwrap().to_owned();
                let value = lines[ka].split_once('=').unwrap().1.to_owned();
                lines[ka] = format!("{key}={value}");
            }
        }
        Edit::DeleteLine(l) => {
            if !lines.is_empty() {
                lines.remove(l % n);
            }
        }
        Edit::DuplicateLine(l) => {
            if !lines.is_empty() {
                let d = lines[l % n].clone();
                lines.insert(l % n, d);
            }
        }
        Edit::SwapLines(a, b) => {
            if !lines.is_empty() {
                lines.swap(a % n, b % n);
            }
        }
        Edit::Insert(l, s) => lines.insert(l % (lines.len() + 1), SNIPPETS[s].to_owned()),
        Edit::FlipByte(k, b) => {
            let mut bytes = lines.join("\n").into_bytes();
            if !bytes.is_empty() {
                let k = k % bytes.len();
                bytes[k] ^= b.max(1);
            }
            return String::from_utf8_lossy(&bytes).into_owned();
        }
        Edit::Truncate(k) => {
            let s = lines.join("\n");
            let mut cut = k % (s.len() + 1);
            while !s.is_char_boundary(cut) {
                cut -= 1;
            }
            return s[..cut].to_owned();
        }
    }
    lines.join("\n") + "\n"
}

fn fuzz_scene_mutations(cases: u32) {
    let seeds = seeds();
    let strategy = (0..seeds.len(), prop::collection::vec(edit(), 1..5));
    runner(cases)
        .run(&strategy, |(s, edits)| {
            let text = edits.iter().fold(seeds[s].clone(), |t, e| apply(&t, e));
            check_scene(&text)
        })
        .unwrap();
}

fn fuzz_scene_bytes(cases: u32) {
    runner(cases)
        .run(&prop::collection::vec(any::<u8>(), 0..400), |b| {
            check_scene(&String::from_utf8_lossy(&b))
        })
        .unwrap();
    // Text that looks like TOML: keys, brackets, numbers and quotes.
    runner(cases)
        .run(&"[\\[\\]a-z_=., 0-9\"\n{}-]{0,300}", |s| check_scene(&s))
        .unwrap();
}

#[test]
fn scene_mutations_give_ok_or_a_named_error() {
    fuzz_scene_mutations(300);
}

#[test]
fn arbitrary_scene_text_gives_ok_or_a_named_error() {
    fuzz_scene_bytes(300);
}

#[test]
#[ignore = "long fuzz run"]
fn long_scene_fuzz() {
    fuzz_scene_mutations(100_000);
    fuzz_scene_bytes(100_000);
}

#[test]
fn a_scene_asking_for_1e12_particles_fails_before_allocating() {
    for count in ["1000000000000", "9223372036854775807"] {
        let text = tps_devs::pnt::DEFAULT_SCENE.replace("count = 200", &format!("count = {count}"));
        let e = parse_scene(&text, FILE).unwrap_err();
        assert_eq!((e.file.as_str(), e.key.as_str()), (FILE, "generate"), "{e}");
        assert!(
            e.reason.contains("GiB") || e.reason.contains("particles in all"),
            "{e}"
        );
    }
    // Two generators whose counts overflow an i64 when added.
    let text = tps_devs::pnt::DEFAULT_SCENE
        .replace("count = 200", "count = 9223372036854775807")
        .replace("count = 1000", "count = 9223372036854775807");
    let e = parse_scene(&text, FILE).unwrap_err();
    assert_eq!(e.key, "generate", "{e}");
}

// ---- checkpoints -------------------------------------------------------------------------

/// A small state with the shapes a simulation state has (nested sequences, options, floats).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct State {
    t: (i64, f64),
    positions: Vec<[f64; 3]>,
    links: Vec<Vec<(u32, f64)>>,
    names: Vec<String>,
    queue: Vec<Option<(u64, i64)>>,
}

fn state() -> State {
    State {
        t: (7, 0.5),
        positions: (0..6)
            .map(|i| [i as f64, -0.5 * i as f64, 1e-300])
            .collect(),
        links: vec![vec![(1, 2.5)], vec![], vec![(0, 2.5), (3, 31.0)]],
        names: vec!["vesicle".into(), "synapsin".into()],
        queue: vec![None, Some((u64::MAX, -3))],
    }
}
#[derive(Debug, Clone)]
enum Damage {
    Flip(usize, u8),
    Truncate(usize),
    /// Copies `len` bytes from one place over another.
    Splice(usize, usize, usize),
    /// Writes a u64 (a huge length, say) at a place.
    Word(usize, u64),
}

fn damage() -> impl Strategy<Value = Damage> {
    let i = any::<usize>();
    prop_oneof![
        (i, 1..=255u8).prop_map(|(k, b)| Damage::Flip(k, b)),
        i.prop_map(Damage::Truncate),
        (i, i, 1..16usize).prop_map(|(a, b, n)| Damage::Splice(a, b, n)),
        (
            i,
            prop_oneof![Just(u64::MAX), Just(1 << 40), Just(0), any::<u64>()]
        )
            .prop_map(|(k, w)| Damage::Word(k, w)),
    ]
}

fn hurt(mut b: Vec<u8>, d: &Damage) -> Vec<u8> {
    let n = b.len().max(1);
    match *d {
        Damage::Flip(k, x) => {
            if !b.is_empty() {
                b[k % n] ^= x;
            }
        }
        Damage::Truncate(k) => b.truncate(k % n),
        Damage::Splice(from, to, len) => {
            let len = len.min(b.len());
            if len > 0 {
                let (from, to) = (from % (b.len() - len + 1), to % (b.len() - len + 1));
                let chunk = b[from..from + len].to_vec();
                b[to..to + len].copy_from_slice(&chunk);
            }
        }
        Damage::Word(k, w) => {
            if b.len() >= 8 {
                let k = k % (b.len() - 7);
                b[k..k + 8].copy_from_slice(&w.to_le_bytes());
            }
        }
    }
    b
}

fn fuzz_checkpoints(cases: u32) {
    let good = encode_checkpoint(&state()).unwrap();
    // Damaged checkpoints: refused unless the damage happened to change nothing.
    runner(cases)
        .run(&prop::collection::vec(damage(), 1..4), |ds| {
            let b = ds.iter().fold(good.clone(), hurt);
            match decode_checkpoint::<State>(&b) {
                Ok(s) => {
                    prop_assert_eq!(&b, &good);
                    prop_assert_eq!(s, state());
                }
                Err(f) => prop_assert!(!f.to_string().is_empty()),
            }
            Ok(())
        })
        .unwrap();
    // Arbitrary bytes, with and without the magic in front.
    runner(cases)
        .run(
            &(any::<bool>(), prop::collection::vec(any::<u8>(), 0..300)),
            |(magic, tail)| {
                let mut b = if magic { MAGIC.to_vec() } else { Vec::new() };
                b.extend_from_slice(&tail);
                prop_assert!(decode_checkpoint::<State>(&b).is_err());
                Ok(())
            },
        )
        .unwrap();
    // Intact containers around arbitrary payloads (the checksum is right, so the decoder
    // itself is fuzzed): Ok or a payload error, never a panic or a giant allocation from a
    // length prefix.
    runner(cases)
        .run(
            &prop::collection::vec(any::<u8>(), 0..300),
            |p| match decode_checkpoint::<State>(&seal_payload(&p)) {
                Ok(_) | Err(CheckpointFault::Payload(_)) => Ok(()),
                Err(f) => Err(TestCaseError::fail(format!("{f}"))),
            },
        )
        .unwrap();
}

#[test]
fn damaged_or_arbitrary_checkpoints_are_refused() {
    fuzz_checkpoints(1000);
}

#[test]
#[ignore = "long fuzz run"]
fn long_checkpoint_fuzz() {
    fuzz_checkpoints(300_000);
}

// ---- the corpus --------------------------------------------------------------------------

#[test]
fn every_corpus_input_is_handled() {
    let mut n = 0;
    for entry in std::fs::read_dir(corpus("scene")).unwrap() {
        let path = entry.unwrap().path();
        let text = String::from_utf8_lossy(&std::fs::read(&path).unwrap()).into_owned();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        check_scene(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        // The corpus says what each file is: valid-* scenes load, bad-* ones are refused.
        let r = parse_scene(&text, FILE).and_then(|s| {
            if s.spec.pnt.is_some() {
                Pnt::from_scene(s).map(|_| ())
            } else {
                Ok(())
            }
        });
        if name.starts_with("valid-") {
            r.unwrap_or_else(|e| panic!("{name}: {e}"));
        } else if name.starts_with("bad-") {
            assert!(r.is_err(), "{name} was accepted");
        }
        n += 1;
    }
    for entry in std::fs::read_dir(corpus("checkpoint")).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let r = tps_devs::checkpoint::read_checkpoint::<State>(&path);
        if name.starts_with("valid-") {
            match r {
                Ok(s) => assert_eq!(s, state(), "{name}"),
                // A corpus file written by an earlier version is refused for that reason.
                Err(e) => assert!(
                    matches!(e.fault, CheckpointFault::CrateVersion { .. }),
                    "{e}"
                ),
            }
        } else {
            let e = r.expect_err(&name);
            assert!(e.to_string().contains(&name), "{e}");
        }
        n += 1;
    }
    assert!(n >= 10, "corpus has only {n} files");
}

/// Writes the checkpoint corpus (run by hand after a format change).
#[test]
#[ignore = "writes fuzz/corpus/checkpoint"]
fn write_checkpoint_corpus() {
    let dir = corpus("checkpoint");
    std::fs::create_dir_all(&dir).unwrap();
    let good = encode_checkpoint(&state()).unwrap();
    let vlen = CRATE_VERSION.len();
    let mut files: Vec<(&str, Vec<u8>)> = vec![
        ("valid-small.tpsck", good.clone()),
        ("bad-empty.tpsck", Vec::new()),
        ("bad-magic-only.tpsck", MAGIC.to_vec()),
        ("bad-half-magic.tpsck", MAGIC[..4].to_vec()),
        ("bad-truncated.tpsck", good[..good.len() / 2].to_vec()),
        ("bad-no-checksum.tpsck", good[..good.len() - 8].to_vec()),
        (
            "bad-scene-text.tpsck",
            b"[space]\nbox = [1, 1, 1]\n".to_vec(),
        ),
        (
            "bad-huge-payload-length.tpsck",
            hurt(good.clone(), &Damage::Word(14 + vlen, u64::MAX)),
        ),
        (
            "bad-huge-version-length.tpsck",
            hurt(good.clone(), &Damage::Flip(13, 0xff)),
        ),
        (
            "bad-future-format.tpsck",
            hurt(good.clone(), &Damage::Word(8, FORMAT_VERSION as u64 + 1)),
        ),
        (
            "bad-flipped-payload.tpsck",
            hurt(good.clone(), &Damage::Flip(good.len() - 12, 0x10)),
        ),
        (
            "bad-flipped-checksum.tpsck",
            hurt(good.clone(), &Damage::Flip(good.len() - 1, 1)),
        ),
        (
            "bad-sealed-huge-sequence.tpsck",
            seal_payload(&[7, 0, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x7f]),
        ),
        (
            "bad-sealed-garbage.tpsck",
            seal_payload(b"\xff\xff\xff\xff\xff\xff\xff\xff\xff\xff\x01"),
        ),
    ];
    let mut trailing = good.clone();
    trailing.push(0);
    files.push(("bad-trailing-byte.tpsck", trailing));
    for (name, bytes) in files {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
}
