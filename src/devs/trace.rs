//! Trace hashing: FNV-1a-64 over documented little-endian encodings, and the kernel trace.
//!
//! Kernel trace record (29 bytes, little-endian), one per transition, in canonical order
//! (time, micro-step, flattened model index):
//! `time.epoch: i64, time.offset: f64 bits, micro_step: u32, model: u32, kind: u8
//! (0 internal, 1 external, 2 confluent), output_digest: u64`. The output digest is the
//! FNV-1a-64 of the model's λ outputs in that step, each as `port: u16` followed by the
//! message's own [`TraceDigest`] bytes; it is 0 for external transitions. The trace hash is
//! FNV-1a-64 over the concatenated records, printed as 16 lowercase hex digits.

use super::model::{PortId, TransitionKind};
use super::time::Time;

/// FNV-1a, 64 bits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Fnv64(u64);

impl Default for Fnv64 {
    fn default() -> Self {
        Fnv64::new()
    }
}

impl Fnv64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;

    pub const fn new() -> Self {
        Fnv64(Self::OFFSET)
    }

    #[inline]
    pub fn write(&mut self, bytes: &[u8]) {
        let mut h = self.0;
        for &b in bytes {
            h ^= b as u64;
            h = h.wrapping_mul(Self::PRIME);
        }
        self.0 = h;
    }

    #[inline]
    pub fn write_u8(&mut self, v: u8) {
        self.write(&[v]);
    }

    #[inline]
    pub fn write_u16(&mut self, v: u16) {
        self.write(&v.to_le_bytes());
    }

    #[inline]
    pub fn write_u32(&mut self, v: u32) {
        self.write(&v.to_le_bytes());
    }

    #[inline]
    pub fn write_u64(&mut self, v: u64) {
        self.write(&v.to_le_bytes());
    }

    #[inline]
    pub fn write_i64(&mut self, v: i64) {
        self.write(&v.to_le_bytes());
    }

    #[inline]
    pub fn write_f64(&mut self, v: f64) {
        self.write_u64(v.to_bits());
    }

    #[inline]
    pub fn write_time(&mut self, t: Time) {
        self.write(&t.to_le_bytes());
    }

    pub fn finish(&self) -> u64 {
        self.0
    }
}

/// A 64-bit hash as the 16 hex digits that traces and stats print.
pub fn hex16(h: u64) -> String {
    format!("{h:016x}")
}

/// Messages feed their bytes into trace digests through this trait.
pub trait TraceDigest {
    fn digest(&self, h: &mut Fnv64);
}

macro_rules! digest_int {
    ($($t:ty),*) => {$(
        impl TraceDigest for $t {
            fn digest(&self, h: &mut Fnv64) {
                h.write(&self.to_le_bytes());
            }
        }
    )*};
}
digest_int!(u8, u16, u32, u64, i8, i16, i32, i64);

impl TraceDigest for f64 {
    fn digest(&self, h: &mut Fnv64) {
        h.write_f64(*self);
    }
}

impl TraceDigest for () {
    fn digest(&self, _: &mut Fnv64) {}
}

/// The digest of one model's outputs in one step.
pub fn output_digest<M: TraceDigest>(outputs: &[(PortId, M)]) -> u64 {
    if outputs.is_empty() {
        return 0;
    }
    let mut h = Fnv64::new();
    for (p, m) in outputs {
        h.write_u16(*p);
        m.digest(&mut h);
    }
    h.finish()
}

/// The running kernel trace: its hash, and optionally the records themselves.
#[derive(Debug, Clone, Default)]
pub struct KernelTrace {
    hash: Fnv64,
    records: u64,
    keep: Option<Vec<KernelRecord>>,
}

/// One record of the kernel trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KernelRecord {
    pub time: Time,
    pub micro_step: u32,
    pub model: u32,
    pub kind: TransitionKind,
    pub output_digest: u64,
}

impl KernelTrace {
    pub fn new() -> Self {
        KernelTrace::default()
    }

    /// A trace that also keeps its records in memory (for tests and diffs).
    pub fn keeping_records() -> Self {
        KernelTrace {
            keep: Some(Vec::new()),
            ..KernelTrace::default()
        }
    }

    #[inline]
    pub fn record(&mut self, r: KernelRecord) {
        let h = &mut self.hash;
        h.write_time(r.time);
        h.write_u32(r.micro_step);
        h.write_u32(r.model);
        h.write_u8(r.kind as u8);
        h.write_u64(r.output_digest);
        self.records += 1;
        if let Some(k) = &mut self.keep {
            k.push(r);
        }
    }

    pub fn hash(&self) -> u64 {
        self.hash.finish()
    }

    pub fn hash_hex(&self) -> String {
        hex16(self.hash())
    }

    pub fn len(&self) -> u64 {
        self.records
    }

    pub fn is_empty(&self) -> bool {
        self.records == 0
    }

    pub fn records(&self) -> Option<&[KernelRecord]> {
        self.keep.as_deref()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_published_vectors() {
        // Reference values of the FNV-1a 64-bit test suite (Fowler, Noll, Vo).
        let h = |s: &[u8]| {
            let mut f = Fnv64::new();
            f.write(s);
            f.finish()
        };
        assert_eq!(h(b""), 0xcbf29ce484222325);
        assert_eq!(h(b"a"), 0xaf63dc4c8601ec8c);
        assert_eq!(h(b"foobar"), 0x85944171f73967e8);
    }

    #[test]
    fn hex16_is_sixteen_digits() {
        assert_eq!(hex16(0xab), "00000000000000ab");
        assert_eq!(hex16(u64::MAX).len(), 16);
    }
}
