//! Seeded fuzz inputs for the MAVLink receive paths (used by the companion's `tests/fuzz_*.rs`
//! and, through `#[path]`, by the fake autopilot's `sitl/tests/integration/fuzz.rs`): random
//! datagrams and mutations of a corpus of valid frames (bit flips, truncation, splicing, length
//! and flag bytes, several frames with garbage between), and mutations that keep the CRC valid
//! so they reach the decoders: NaN, infinities, huge and extreme values in 4-byte fields, huge
//! `time_boot_ms`, a set signed flag with a junk signature. Deterministic for a seed.
//!
//! Not a coverage-guided fuzzer; `WINGMAN_FUZZ_CASES=N` sets how many inputs a harness runs.
#![allow(dead_code)]

use mavlink::dialects::common::MavMessage;
use mavlink::Message;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// Inputs per harness: `WINGMAN_FUZZ_CASES` if set (and a number), else `default`.
pub fn cases(default: u64) -> u64 {
    std::env::var("WINGMAN_FUZZ_CASES")
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(default)
}

/// The seed: `WINGMAN_FUZZ_SEED` if set, else `default`.
pub fn seed(default: u64) -> u64 {
    std::env::var("WINGMAN_FUZZ_SEED")
        .ok()
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(default)
}

const NASTY_F32: [f32; 10] = [
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::MAX,
    f32::MIN,
    f32::MIN_POSITIVE,
    1e-45,
    -0.0,
    1e30,
    -1e30,
];
const NASTY_U32: [u32; 6] = [0, 1, u32::MAX, u32::MAX - 1, 1 << 31, 0x7FFF_FFFF];

/// A deterministic source of bad datagrams built from `corpus` (valid MAVLink frames).
pub struct Mutator {
    rng: ChaCha8Rng,
    corpus: Vec<Vec<u8>>,
}

fn msg_id(f: &[u8]) -> Option<u32> {
    match f.first() {
        Some(0xFD) if f.len() >= 10 => {
            Some(u32::from(f[7]) | (u32::from(f[8]) << 8) | (u32::from(f[9]) << 16))
        }
        Some(0xFE) if f.len() >= 6 => Some(u32::from(f[5])),
        _ => None,
    }
}

/// Recompute a whole frame's CRC (MAVLink 1 or 2) after its header or payload changed.
pub fn fix_crc(f: &mut [u8]) {
    let header = match f.first() {
        Some(0xFD) => 10,
        Some(0xFE) => 6,
        _ => return,
    };
    let Some(id) = msg_id(f) else { return };
    let end = header + usize::from(f[1]);
    if f.len() < end + 2 {
        return;
    }
    let crc = mavlink::calculate_crc(&f[1..end], MavMessage::extra_crc(id));
    f[end..end + 2].copy_from_slice(&crc.to_le_bytes());
}

impl Mutator {
    pub fn new(seed: u64, corpus: Vec<Vec<u8>>) -> Self {
        assert!(!corpus.is_empty(), "the corpus needs at least one frame");
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            corpus,
        }
    }

    pub fn rng(&mut self) -> &mut ChaCha8Rng {
        &mut self.rng
    }

    fn pick(&mut self) -> Vec<u8> {
        let i = self.rng.random_range(0..self.corpus.len());
        self.corpus[i].clone()
    }

    /// One datagram: random, mutated, or a few (mutated) frames back to back.
    pub fn datagram(&mut self) -> Vec<u8> {
        match self.rng.random_range(0..12u32) {
            0 => self.random_bytes(),
            1..=3 => {
                let mut out = Vec::new();
                for _ in 0..self.rng.random_range(1..5) {
                    if self.rng.random_bool(0.3) {
                        let n = self.rng.random_range(0..8);
                        out.extend((0..n).map(|_| self.rng.random::<u8>()));
                    }
                    let f = self.frame();
                    out.extend(f);
                }
                out
            }
            _ => self.frame(),
        }
    }

    /// One mutated frame.
    pub fn frame(&mut self) -> Vec<u8> {
        let mut f = self.pick();
        match self.rng.random_range(0..11u32) {
            0 => {}
            1 => {
                for _ in 0..self.rng.random_range(1..4) {
                    let i = self.rng.random_range(0..f.len());
                    f[i] ^= 1 << self.rng.random_range(0..8);
                }
            }
            2 => {
                let n = self.rng.random_range(0..f.len());
                f.truncate(n);
            }
            3 => {
                let g = self.pick();
                let a = self.rng.random_range(0..=f.len());
                let b = self.rng.random_range(0..=g.len());
                f.truncate(a);
                f.extend_from_slice(&g[b..]);
            }
            4 => {
                if f.len() > 1 {
                    f[1] = self.rng.random();
                }
            }
            5 => {
                if f.len() > 2 && f[0] == 0xFD {
                    f[2] = self.rng.random_range(0..4);
                }
            }
            6 | 7 => {
                // A nasty value in a 4-byte field, CRC kept valid.
                self.poke_field(&mut f);
                fix_crc(&mut f);
            }
            8 => {
                // A huge or wrapped time_boot_ms (the first 4-byte field of the telemetry).
                let h = if f[0] == 0xFD { 10 } else { 6 };
                if f.len() >= h + 4 {
                    let v = if self.rng.random_bool(0.5) {
                        NASTY_U32[self.rng.random_range(0..NASTY_U32.len())]
                    } else {
                        self.rng.random()
                    };
                    f[h..h + 4].copy_from_slice(&v.to_le_bytes());
                    fix_crc(&mut f);
                }
            }
            9 => {
                // Claims to be signed, with a junk signature; CRC valid.
                if f[0] == 0xFD && f.len() > 2 && f[2] & 1 == 0 {
                    f[2] |= 1;
                    fix_crc(&mut f);
                    f.extend((0..13).map(|_| self.rng.random::<u8>()));
                }
            }
            _ => {
                // Random payload bytes, CRC valid (bad enum values, garbage numbers).
                let h = if f[0] == 0xFD { 10 } else { 6 };
                let end = f.len().saturating_sub(2);
                if end > h {
                    for _ in 0..self.rng.random_range(1..6) {
                        let i = self.rng.random_range(h..end);
                        f[i] = self.rng.random();
                    }
                    fix_crc(&mut f);
                }
            }
        }
        f
    }

    fn poke_field(&mut self, f: &mut [u8]) {
        let h = if f[0] == 0xFD { 10 } else { 6 };
        let end = f.len().saturating_sub(2);
        if end < h + 4 {
            return;
        }
        let slots = (end - h) / 4;
        let at = h + 4 * self.rng.random_range(0..slots);
        let bytes = if self.rng.random_bool(0.7) {
            NASTY_F32[self.rng.random_range(0..NASTY_F32.len())].to_le_bytes()
        } else {
            NASTY_U32[self.rng.random_range(0..NASTY_U32.len())].to_le_bytes()
        };
        f[at..at + 4].copy_from_slice(&bytes);
    }

    fn random_bytes(&mut self) -> Vec<u8> {
        let n = self.rng.random_range(0..600);
        let mut v: Vec<u8> = (0..n).map(|_| self.rng.random()).collect();
        // Start bytes make the decoders try harder.
        for _ in 0..n / 16 {
            let i = self.rng.random_range(0..n);
            v[i] = if self.rng.random_bool(0.5) {
                0xFD
            } else {
                0xFE
            };
        }
        v
    }
}

/// Counts the lines (the harnesses bound how many warnings a bad input may cost) a `tracing` subscriber writes.
#[derive(Clone)]
pub struct Lines(pub Arc<AtomicUsize>);

impl Write for Lines {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        let n = b.iter().filter(|&&c| c == b'\n').count();
        self.0.fetch_add(n, Ordering::Relaxed);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}
