//! The checkpoint file: a versioned, checksummed container for a serialized simulation state,
//! written atomically and read back whole or refused.
//!
//! Layout (all integers little-endian):
//!
//! | bytes | field |
//! | --- | --- |
//! | 8 | magic `TPSCKPT\0` |
//! | 4 | format version (`u32`, [`FORMAT_VERSION`]) |
//! | 2 | length `k` of the crate version string (`u16`, at most [`MAX_VERSION_LEN`]) |
//! | k | crate version that wrote the file (UTF-8, e.g. `0.1.0`) |
//! | 8 | payload length `n` (`u64`) |
//! | n | payload: the state, encoded with `postcard` |
//! | 8 | FNV-1a-64 of every byte before it |
//!
//! A reader checks, in this order, the magic, the format version (a later format may lay the
//! rest out differently, so nothing after it is trusted first), the length (the file must be
//! exactly header + payload + checksum long), the checksum, the crate version, and only then
//! decodes. The whole file is read into memory once, so no length field can make the reader
//! allocate more than the file's size.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::Serialize;

use crate::devs::{Fnv64, Time};
use crate::output::{self, OutputError};

/// First bytes of every checkpoint file.
pub const MAGIC: [u8; 8] = *b"TPSCKPT\0";
/// The container layout this build writes and reads.
pub const FORMAT_VERSION: u32 = 3;
/// The crate version recorded in, and required of, every checkpoint.
pub const CRATE_VERSION: &str = env!("CARGO_PKG_VERSION");
/// Longest crate version string a header may hold.
pub const MAX_VERSION_LEN: usize = 64;
/// File-name extension of checkpoints.
pub const EXTENSION: &str = "tpsck";
const PREFIX: &str = "checkpoint-t";

/// Why a checkpoint file was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CheckpointFault {
    /// The file could not be read at all.
    Io(String),
    /// The file does not start with the magic bytes.
    NotACheckpoint,
    /// A container layout this build does not read.
    FormatVersion { found: u32 },
    /// The header is malformed (a version string too long or not UTF-8).
    BadHeader(String),
    /// The file ends inside the header.
    TruncatedHeader { found: u64 },
    /// The file is shorter than its header says.
    Truncated { expected: u64, found: u64 },
    /// The file is longer than its header says.
    TrailingBytes { expected: u64, found: u64 },
    /// The checksum does not match the contents.
    Checksum { stored: u64, computed: u64 },
    /// Written by another version of the program.
    CrateVersion { found: String },
    /// The payload is intact but is not a state this build can decode.
    Payload(String),
}

impl fmt::Display for CheckpointFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CheckpointFault::Io(e) => write!(f, "cannot read: {e}"),
            CheckpointFault::NotACheckpoint => write!(f, "not a tps-devs checkpoint"),
            CheckpointFault::FormatVersion { found } => write!(
                f,
                "checkpoint format version {found}, this build reads {FORMAT_VERSION}"
            ),
            CheckpointFault::BadHeader(why) => write!(f, "corrupt checkpoint header: {why}"),
            CheckpointFault::TruncatedHeader { found } => {
                write!(f, "truncated: the file ends inside the header, after {found} bytes")
            }
            CheckpointFault::Truncated { expected, found } => {
                write!(f, "truncated: expected {expected} bytes, found {found}")
            }
            CheckpointFault::TrailingBytes { expected, found } => write!(
                f,
                "corrupt: expected {expected} bytes, found {found} (trailing bytes)"
            ),
            CheckpointFault::Checksum { stored, computed } => write!(
                f,
                "checksum mismatch: stored {stored:016x}, contents give {computed:016x}"
            ),
            CheckpointFault::CrateVersion { found } => write!(
                f,
                "written by tps-devs {found}; this is tps-devs {CRATE_VERSION}, which reads only its own checkpoints"
            ),
            CheckpointFault::Payload(e) => write!(f, "the state does not decode: {e}"),
        }
    }
}

/// A refused checkpoint: the file and the reason.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CheckpointError {
    pub path: PathBuf,
    pub fault: CheckpointFault,
}

impl fmt::Display for CheckpointError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.fault)
    }
}

impl std::error::Error for CheckpointError {}

/// The bytes of a checkpoint holding `state`.
pub fn encode_checkpoint<T: Serialize>(state: &T) -> Result<Vec<u8>, String> {
    let payload = postcard::to_stdvec(state).map_err(|e| e.to_string())?;
    Ok(seal_payload(&payload))
}

/// The checkpoint container (header, `payload`, checksum) around already encoded bytes.
pub fn seal_payload(payload: &[u8]) -> Vec<u8> {
    let version = CRATE_VERSION.as_bytes();
    debug_assert!(version.len() <= MAX_VERSION_LEN);
    let mut bytes = Vec::with_capacity(payload.len() + 40 + version.len());
    bytes.extend_from_slice(&MAGIC);
    bytes.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    bytes.extend_from_slice(&(version.len() as u16).to_le_bytes());
    bytes.extend_from_slice(version);
    bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    bytes.extend_from_slice(payload);
    let sum = checksum(&bytes);
    bytes.extend_from_slice(&sum.to_le_bytes());
    bytes
}

/// The state in checkpoint `bytes`, or why they are refused. Never panics, never returns a
/// partly decoded state.
pub fn decode_checkpoint<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, CheckpointFault> {
    let found = bytes.len() as u64;
    let mut r = Reader { bytes, at: 0 };
    // A prefix of the magic is a cut-off checkpoint; anything else is some other file.
    let magic = r.take(MAGIC.len());
    match magic {
        Some(m) if m == MAGIC => {}
        _ if MAGIC.starts_with(bytes) => return Err(CheckpointFault::TruncatedHeader { found }),
        _ => return Err(CheckpointFault::NotACheckpoint),
    }
    let cut = CheckpointFault::TruncatedHeader { found };
    let format = r.u32().ok_or(cut.clone())?;
    if format != FORMAT_VERSION {
        return Err(CheckpointFault::FormatVersion { found: format });
    }
    let vlen = r.u16().ok_or(cut.clone())? as usize;
    if vlen > MAX_VERSION_LEN {
        return Err(CheckpointFault::BadHeader(format!(
            "version string of {vlen} bytes (at most {MAX_VERSION_LEN})"
        )));
    }
    let version = r.take(vlen).ok_or(cut.clone())?;
    let plen = r.u64().ok_or(cut)?;
    // Saturating: a corrupt length near u64::MAX must not wrap into a small one.
    let expected = header_len(vlen).saturating_add(plen).saturating_add(8);
    if found < expected {
        return Err(CheckpointFault::Truncated { expected, found });
    }
    if found > expected {
        return Err(CheckpointFault::TrailingBytes { expected, found });
    }
    let body_end = bytes.len() - 8;
    let stored = u64::from_le_bytes(bytes[body_end..].try_into().expect("8 bytes"));
    let computed = checksum(&bytes[..body_end]);
    if stored != computed {
        return Err(CheckpointFault::Checksum { stored, computed });
    }
    let version = std::str::from_utf8(version)
        .map_err(|_| CheckpointFault::BadHeader("version string is not UTF-8".into()))?;
    if version != CRATE_VERSION {
        return Err(CheckpointFault::CrateVersion {
            found: version.to_owned(),
        });
    }
    let payload = &bytes[r.at..body_end];
    match postcard::take_from_bytes::<T>(payload) {
        Ok((state, [])) => Ok(state),
        Ok((_, rest)) => Err(CheckpointFault::Payload(format!(
            "{} bytes left over after the state",
            rest.len()
        ))),
        Err(e) => Err(CheckpointFault::Payload(e.to_string())),
    }
}

/// Writes `state` to `path` atomically: a reader (or a crash) sees the previous file or the
/// complete new one, never a part.
pub fn write_checkpoint<T: Serialize>(path: &Path, state: &T) -> Result<(), OutputError> {
    let bytes = encode_checkpoint(state)
        .map_err(|e| OutputError::new(path, format!("cannot encode the state: {e}")))?;
    output::write_atomic_bytes(path, &bytes)
}

/// Reads the state in checkpoint `path`, or refuses the file saying why.
pub fn read_checkpoint<T: DeserializeOwned>(path: &Path) -> Result<T, CheckpointError> {
    let err = |fault| CheckpointError {
        path: path.to_path_buf(),
        fault,
    };
    let bytes = std::fs::read(path).map_err(|e| err(CheckpointFault::Io(e.to_string())))?;
    decode_checkpoint(&bytes).map_err(err)
}

/// The file name of the checkpoint taken at `t`: names sort (as strings) in the order of
/// their times, and [`checkpoint_time`] reads the exact time back. The epoch is written in
/// 19 decimal digits; the offset in `[0, 1)` as the 16 hex digits of its bits, which for
/// non-negative floats order as the values do.
pub fn checkpoint_file_name(t: Time) -> String {
    format!(
        "{PREFIX}{:019}+{:016x}.{EXTENSION}",
        t.epoch(),
        t.offset().to_bits()
    )
}

/// The time a checkpoint file name stands for, if `name` is one that
/// [`checkpoint_file_name`] makes (temporary files beside it are not).
pub fn checkpoint_time(name: &str) -> Option<Time> {
    let rest = name.strip_prefix(PREFIX)?.strip_suffix(EXTENSION)?;
    let rest = rest.strip_suffix('.')?;
    let (epoch, offset) = rest.split_once('+')?;
    let digits = |s: &str, n: usize, hex: bool| {
        s.len() == n
            && s.bytes()
                .all(|b| b.is_ascii_digit() || (hex && (b'a'..=b'f').contains(&b)))
    };
    if !digits(epoch, 19, false) || !digits(offset, 16, true) {
        return None;
    }
    let epoch: i64 = epoch.parse().ok()?;
    let bits = u64::from_str_radix(offset, 16).ok()?;
    let mut b = [0u8; 16];
    b[..8].copy_from_slice(&epoch.to_le_bytes());
    b[8..].copy_from_slice(&bits.to_le_bytes());
    Time::from_le_bytes(b)
}

/// The checkpoints in `dir`, earliest first, by their names. Temporary files of unfinished
/// writes (hidden, with other names) are never listed.
pub fn list_checkpoints(dir: &Path) -> std::io::Result<Vec<(Time, PathBuf)>> {
    let mut v = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        if let Some(t) = entry.file_name().to_str().and_then(checkpoint_time) {
            v.push((t, entry.path()));
        }
    }
    v.sort_by_key(|e| e.0);
    Ok(v)
}

/// Bytes of the header for a crate version string of `vlen` bytes.
fn header_len(vlen: usize) -> u64 {
    (MAGIC.len() + 4 + 2 + vlen + 8) as u64
}

fn checksum(bytes: &[u8]) -> u64 {
    let mut h = Fnv64::new();
    h.write(bytes);
    h.finish()
}

/// A cursor over the header; every read is bounds-checked.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.at.checked_add(n)?;
        let s = self.bytes.get(self.at..end)?;
        self.at = end;
        Some(s)
    }
    fn u16(&mut self) -> Option<u16> {
        Some(u16::from_le_bytes(self.take(2)?.try_into().ok()?))
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_names_sort_by_time_and_read_back_exactly() {
        let times = [
            0.0,
            1e-300,
            0.25,
            0.999_999_999_999_999_9,
            1.0,
            9.5,
            10.0,
            1e9 + 1e-6,
        ];
        let names: Vec<String> = times
            .iter()
            .map(|&t| checkpoint_file_name(Time::new(t).unwrap()))
            .collect();
        let mut sorted = names.clone();
        sorted.sort();
        assert_eq!(sorted, names);
        for (&t, n) in times.iter().zip(&names) {
            assert_eq!(checkpoint_time(n), Some(Time::new(t).unwrap()), "{n}");
        }
        let inf = checkpoint_file_name(Time::INFINITY);
        assert_eq!(checkpoint_time(&inf), Some(Time::INFINITY));
        assert!(names.last().unwrap() < &inf);
    }

    #[test]
    fn other_names_are_not_checkpoints() {
        let n = checkpoint_file_name(Time::new(2.5).unwrap());
        for bad in [
            format!(".{n}.tmp.123.0"),
            format!("{n}.tmp"),
            n.replace('+', "-"),
            n.replace("t0", "tx"),
            n.to_uppercase(),
            "checkpoint-t.tpsck".into(),
        ] {
            assert_eq!(checkpoint_time(&bad), None, "{bad}");
        }
        // Offset bits that are not a time in [0, 1).
        let one = format!("{PREFIX}{:019}+{:016x}.{EXTENSION}", 0, 1.0f64.to_bits());
        assert_eq!(checkpoint_time(&one), None);
    }
}

/// What a checkpoint file of this program holds: a TPS run or a nerve-terminal run.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub enum RunCheckpoint {
    Tps(Box<crate::tps::resume::TpsCheckpoint>),
    Pnt(Box<crate::pnt::resume::PntCheckpoint>),
}
