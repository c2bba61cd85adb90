//! The checkpoint container: a state comes back bit for bit; a corrupted, truncated or
//! foreign file is refused with its reason; a writer killed mid-write leaves the previous
//! checkpoint or the new one, never a broken file.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tps_devs::checkpoint::{
    checkpoint_file_name, decode_checkpoint, encode_checkpoint, list_checkpoints, read_checkpoint,
    write_checkpoint, CheckpointFault, CRATE_VERSION, FORMAT_VERSION, MAGIC,
};
use tps_devs::devs::Time;

/// A stand-in for a simulation state, with the kinds of fields one has.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct State {
    t: (i64, f64),
    positions: Vec<[f64; 3]>,
    counters: Vec<u64>,
    names: Vec<String>,
    queue: Vec<(u32, Option<i64>)>,
    rng: [u64; 4],
}

fn sample_state(n: usize) -> State {
    State {
        t: (12, 0.375),
        positions: (0..n)
            .map(|i| [i as f64 * 0.5, -(i as f64), 1e-300 * i as f64])
            .collect(),
        counters: (0..n as u64).map(|i| i * i).collect(),
        names: vec!["vesicle".into(), "synapsin".into(), String::new()],
        queue: vec![(3, None), (u32::MAX, Some(i64::MIN))],
        rng: [1, 2, u64::MAX, 0x9e37_79b9_7f4a_7c15],
    }
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tps-devs-ckpt-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn a_state_round_trips_bit_for_bit() {
    let dir = scratch("roundtrip");
    let path = dir.join(checkpoint_file_name(Time::new(12.375).unwrap()));
    let s = sample_state(100);
    write_checkpoint(&path, &s).unwrap();
    let back: State = read_checkpoint(&path).unwrap();
    assert_eq!(back, s);
    // Bit for bit, including the float that equality cannot see (the sign of zero).
    let z = (0i64, -0.0f64);
    let b = encode_checkpoint(&z).unwrap();
    let back: (i64, f64) = decode_checkpoint(&b).unwrap();
    assert_eq!(back.1.to_bits(), (-0.0f64).to_bits());
    // The header is what the module documents.
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(&bytes[..8], &MAGIC);
    assert_eq!(
        u32::from_le_bytes(bytes[8..12].try_into().unwrap()),
        FORMAT_VERSION
    );
    let vlen = u16::from_le_bytes(bytes[12..14].try_into().unwrap()) as usize;
    assert_eq!(&bytes[14..14 + vlen], CRATE_VERSION.as_bytes());
    let plen = u64::from_le_bytes(bytes[14 + vlen..22 + vlen].try_into().unwrap());
    assert_eq!(bytes.len() as u64, 22 + vlen as u64 + plen + 8);
    assert_eq!(list_checkpoints(&dir).unwrap().len(), 1);
}

#[test]
fn a_flipped_byte_anywhere_is_refused() {
    let good = encode_checkpoint(&sample_state(20)).unwrap();
    for i in 0..good.len() {
        for bit in [0x01u8, 0x80] {
            let mut b = good.clone();
            b[i] ^= bit;
            let fault = decode_checkpoint::<State>(&b).expect_err("a flipped byte is refused");
            let vlen = CRATE_VERSION.len();
            let expected_kind = match i {
                0..=7 => matches!(fault, CheckpointFault::NotACheckpoint),
                8..=11 => matches!(fault, CheckpointFault::FormatVersion { .. }),
                // The version length: the rest no longer lines up.
                12..=13 => matches!(
                    fault,
                    CheckpointFault::BadHeader(_)
                        | CheckpointFault::Truncated { .. }
                        | CheckpointFault::TrailingBytes { .. }
                        | CheckpointFault::TruncatedHeader { .. }
                        | CheckpointFault::Checksum { .. }
                ),
                // The payload length.
                _ if (14 + vlen..22 + vlen).contains(&i) => matches!(
                    fault,
                    CheckpointFault::Truncated { .. } | CheckpointFault::TrailingBytes { .. }
                ),
                _ => matches!(fault, CheckpointFault::Checksum { .. }),
            };
            assert!(expected_kind, "byte {i} ^ {bit:#x}: {fault}");
        }
    }
}

#[test]
fn truncation_at_any_length_is_refused() {
    let good = encode_checkpoint(&sample_state(20)).unwrap();
    for n in 0..good.len() {
        let fault = decode_checkpoint::<State>(&good[..n]).expect_err("truncated");
        match fault {
            CheckpointFault::TruncatedHeader { found } => assert_eq!(found, n as u64),
            CheckpointFault::Truncated { expected, found } => {
                assert_eq!((expected, found), (good.len() as u64, n as u64))
            }
            f => panic!("cut at {n}: {f}"),
        }
    }
    // A byte too many is refused as well.
    let mut long = good.clone();
    long.push(0);
    assert!(matches!(
        decode_checkpoint::<State>(&long),
        Err(CheckpointFault::TrailingBytes { .. })
    ));
}

#[test]
fn refusals_name_the_file_and_the_reason() {
    let dir = scratch("reasons");
    let path = dir.join("state.tpsck");
    let good = encode_checkpoint(&sample_state(5)).unwrap();
    let cases: Vec<(Vec<u8>, String)> = vec![
        (
            b"[space]\nbox = [1, 1, 1]\n".to_vec(),
            "not a tps-devs checkpoint".into(),
        ),
        (
            {
                let mut b = good.clone();
                b[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
                b
            },
            format!(
                "format version {}, this build reads {FORMAT_VERSION}",
                FORMAT_VERSION + 1
            ),
        ),
        (
            good[..good.len() - 100].to_vec(),
            format!(
                "truncated: expected {} bytes, found {}",
                good.len(),
                good.len() - 100
            ),
        ),
        (
            {
                let mut b = good.clone();
                let k = b.len() - 20;
                b[k] ^= 4;
                b
            },
            "checksum mismatch".into(),
        ),
        (
            // A valid file written by another version (its checksum is right).
            reseal_with_version(&good, "0.0.9"),
            "written by tps-devs 0.0.9".into(),
        ),
    ];
    for (bytes, reason) in cases {
        std::fs::write(&path, &bytes).unwrap();
        let e = read_checkpoint::<State>(&path).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with(&path.display().to_string()), "{msg}");
        assert!(msg.contains(&reason), "'{msg}' should say '{reason}'");
    }
    let e = read_checkpoint::<State>(&dir.join("missing.tpsck")).unwrap_err();
    assert!(matches!(e.fault, CheckpointFault::Io(_)), "{e}");
}

/// `good` with its crate version replaced and the checksum recomputed.
fn reseal_with_version(good: &[u8], version: &str) -> Vec<u8> {
    let vlen = u16::from_le_bytes(good[12..14].try_into().unwrap()) as usize;
    let mut b = good[..12].to_vec();
    b.extend_from_slice(&(version.len() as u16).to_le_bytes());
    b.extend_from_slice(version.as_bytes());
    b.extend_from_slice(&good[14 + vlen..good.len() - 8]);
    let mut h = tps_devs::devs::Fnv64::new();
    h.write(&b);
    b.extend_from_slice(&h.finish().to_le_bytes());
    b
}

#[test]
fn a_wrong_state_type_is_refused_not_half_loaded() {
    let good = encode_checkpoint(&sample_state(5)).unwrap();
    let r = decode_checkpoint::<Vec<String>>(&good);
    assert!(matches!(r, Err(CheckpointFault::Payload(_))), "{r:?}");
    // A payload with bytes after the state is refused too.
    let r = decode_checkpoint::<(i64, f64)>(&good);
    assert!(matches!(r, Err(CheckpointFault::Payload(_))), "{r:?}");
}

#[test]
fn a_huge_length_field_does_not_allocate() {
    // A header claiming an exabyte payload, in a file of a few bytes.
    let mut b = MAGIC.to_vec();
    b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    b.extend_from_slice(&(CRATE_VERSION.len() as u16).to_le_bytes());
    b.extend_from_slice(CRATE_VERSION.as_bytes());
    b.extend_from_slice(&(u64::MAX - 3).to_le_bytes());
    b.extend_from_slice(&[0; 16]);
    assert!(matches!(
        decode_checkpoint::<State>(&b),
        Err(CheckpointFault::Truncated {
            expected: u64::MAX,
            ..
        })
    ));
    // An intact checkpoint whose payload claims a sequence of 2^60 elements: decoding
    // fails at the end of the data instead of reserving memory for them.
    let mut payload = vec![0u8; 0];
    let mut n: u64 = 1 << 60;
    while n >= 0x80 {
        payload.push((n as u8) | 0x80);
        n >>= 7;
    }
    payload.push(n as u8);
    let forged = seal(&payload);
    let r = decode_checkpoint::<Vec<[f64; 3]>>(&forged);
    assert!(matches!(r, Err(CheckpointFault::Payload(_))), "{r:?}");
}

/// A valid container around raw payload bytes.
fn seal(payload: &[u8]) -> Vec<u8> {
    let mut b = MAGIC.to_vec();
    b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    b.extend_from_slice(&(CRATE_VERSION.len() as u16).to_le_bytes());
    b.extend_from_slice(CRATE_VERSION.as_bytes());
    b.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    b.extend_from_slice(payload);
    let mut h = tps_devs::devs::Fnv64::new();
    h.write(&b);
    b.extend_from_slice(&h.finish().to_le_bytes());
    b
}

// ---- SIGKILL mid-write -------------------------------------------------------------------

const CHILD_PATH: &str = "TPS_DEVS_CHECKPOINT_WRITER_PATH";

/// The big state a killed writer writes: generation `g` and data derived from it, so a
/// reader can tell a whole state from a mixture of two.
#[derive(Debug, Serialize, Deserialize)]
struct Generation {
    g: u64,
    data: Vec<u64>,
    check: u64,
}

fn generation(g: u64) -> Generation {
    // About 8 MB: a write takes long enough that most kills land in the middle of one.
    let data: Vec<u64> = (0..1_000_000u64)
        .map(|i| (g.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ i).wrapping_mul(0xff51_afd7_ed55_8ccd))
        .collect();
    let check = data.iter().fold(g, |a, &x| a.rotate_left(5) ^ x);
    Generation { g, data, check }
}

fn is_whole(s: &Generation) -> bool {
    let fresh = generation(s.g);
    s.data == fresh.data && s.check == fresh.check
}

/// Not a test on its own: the writer the SIGKILL test starts in a subprocess. Writes
/// generations 1, 2, 3, ... to the same checkpoint until killed.
#[test]
#[ignore = "helper process of sigkill_mid_write_leaves_the_old_or_the_new_checkpoint"]
fn checkpoint_writer_child() {
    let Some(path) = std::env::var_os(CHILD_PATH) else {
        return;
    };
    let path = PathBuf::from(path);
    let start: u64 = read_checkpoint::<Generation>(&path).map_or(0, |s| s.g);
    for g in start + 1.. {
        write_checkpoint(&path, &generation(g)).unwrap();
    }
}

fn child(path: &Path) -> std::process::Child {
    Command::new(std::env::current_exe().unwrap())
        .args([
            "checkpoint_writer_child",
            "--exact",
            "--ignored",
            "--nocapture",
        ])
        .env(CHILD_PATH, path)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

#[test]
fn sigkill_mid_write_leaves_the_old_or_the_new_checkpoint() {
    let dir = scratch("sigkill");
    let path = dir.join(checkpoint_file_name(Time::new(100.0).unwrap()));
    write_checkpoint(&path, &generation(0)).unwrap();
    let mut last = 0;
    let mut advanced = 0;
    // Kill moments from a fixed sequence (reproducible): even rounds 0..50 ms after the
    // writer has replaced the checkpoint at least once (so a loaded machine, which starts
    // the child slowly, still sees writes complete), odd rounds 0..4 ms after a temporary
    // file has appeared, i.e. surely while a write is under way.
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    let mut strays_before = 0;
    for round in 0..10 {
        let mut c = child(&path);
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        if round % 2 == 0 {
            let waited = std::time::Instant::now();
            while read_checkpoint::<Generation>(&path).map_or(true, |s| s.g <= last)
                && waited.elapsed() < Duration::from_secs(30)
            {
                std::thread::sleep(Duration::from_millis(1));
            }
            std::thread::sleep(Duration::from_millis(x % 50));
        } else {
            let waited = std::time::Instant::now();
            while std::fs::read_dir(&dir).unwrap().count() <= 1 + strays_before
                && waited.elapsed() < Duration::from_secs(10)
            {
                std::thread::sleep(Duration::from_micros(200));
            }
            std::thread::sleep(Duration::from_micros(x % 4000));
        }
        c.kill().unwrap(); // SIGKILL on Unix
        c.wait().unwrap();
        let s: Generation = read_checkpoint(&path)
            .unwrap_or_else(|e| panic!("round {round}: the checkpoint is broken: {e}"));
        assert!(
            is_whole(&s),
            "round {round}: generation {} is a mixture",
            s.g
        );
        assert!(
            s.g >= last,
            "round {round}: went back from {last} to {}",
            s.g
        );
        advanced += (s.g > last) as u32;
        last = s.g;
        strays_before = std::fs::read_dir(&dir).unwrap().count() - 1;
    }
    // Killed writers leave their hidden temporary files; none is taken for a checkpoint.
    let listed = list_checkpoints(&dir).unwrap();
    assert_eq!(listed.len(), 1, "{listed:?}");
    assert_eq!(listed[0].1, path);
    let strays = std::fs::read_dir(&dir).unwrap().count() - 1;
    eprintln!(
        "generation {last} after 10 kills, {advanced} rounds advanced, {strays} stray temp files"
    );
    // The test did exercise the case: writers got to write, and were killed in mid-write.
    assert!(advanced > 0, "no writer ever completed a checkpoint");
    assert!(strays > 0, "no kill landed in the middle of a write");
    let _ = std::fs::remove_dir_all(&dir);
}
