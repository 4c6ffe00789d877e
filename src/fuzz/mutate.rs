//! The mutations: byte-level ones for binary formats, and token-level ones that keep text
//! formats (YAML, JSON) parseable far enough to reach the checks behind the parser.

use crate::seeded::SplitMix64;

/// Values that break length fields and numeric checks, little-endian.
const INTEGERS: [u64; 12] = [
    0,
    1,
    0x7f,
    0x80,
    0xff,
    0xffff,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_ffff,
    1 << 32,
    i64::MAX as u64,
    u64::MAX,
];

/// Tokens spliced into text: numbers at and past the limits, other YAML/JSON types, and
/// non-finite floats.
const TOKENS: [&str; 22] = [
    "0",
    "-1",
    "1",
    "4294967296",
    "18446744073709551616",
    "1e309",
    "-1e309",
    ".nan",
    ".inf",
    "NaN",
    "null",
    "true",
    "[]",
    "{}",
    "\"\"",
    "[1, 2]",
    "~",
    "9999999999",
    "-0.0",
    "1.5",
    "'x'",
    "&a [*a]",
];

fn below(rng: &mut SplitMix64, n: usize) -> usize {
    (rng.next_u64() % n.max(1) as u64) as usize
}

/// 1 to 4 stacked mutations of `base`; `other` (another seed) is the source of splices.
pub fn mutate(base: &[u8], other: &[u8], rng: &mut SplitMix64) -> Vec<u8> {
    let mut bytes = base.to_vec();
    for _ in 0..1 + below(rng, 4) {
        mutate_once(&mut bytes, other, rng);
    }
    bytes
}

fn mutate_once(bytes: &mut Vec<u8>, other: &[u8], rng: &mut SplitMix64) {
    let len = bytes.len();
    let at = below(rng, len);
    match below(rng, 10) {
        // A flipped bit.
        0 if len > 0 => bytes[at] ^= 1 << below(rng, 8),
        // A byte set to a boundary value.
        1 if len > 0 => bytes[at] = [0, 0x7f, 0x80, 0xff, b'0', b'9', b'"'][below(rng, 7)],
        // A 2-, 4- or 8-byte field overwritten with a boundary integer.
        2 => {
            let width = [2, 4, 8][below(rng, 3)];
            let value = INTEGERS[below(rng, INTEGERS.len())].to_le_bytes();
            let end = (at + width).min(len);
            bytes[at..end].copy_from_slice(&value[..end - at]);
        }
        // Truncated.
        3 => bytes.truncate(at),
        // A range removed.
        4 => {
            let end = (at + 1 + below(rng, 64)).min(len);
            bytes.drain(at..end);
        }
        // Random bytes inserted.
        5 => {
            let n = 1 + below(rng, 16);
            let insert: Vec<u8> = (0..n).map(|_| rng.next_u64() as u8).collect();
            bytes.splice(at..at, insert);
        }
        // A range of this input repeated.
        6 if len > 0 => {
            let end = (at + 1 + below(rng, 256)).min(len);
            let copy = bytes[at..end].to_vec();
            bytes.splice(at..at, copy);
        }
        // A range of another seed spliced in.
        7 if !other.is_empty() => {
            let from = below(rng, other.len());
            let end = (from + 1 + below(rng, 256)).min(other.len());
            let end_here = (at + below(rng, 64)).min(len);
            bytes.splice(at..end_here, other[from..end].iter().copied());
        }
        // A text token (a number, word or bracket run) replaced by another.
        _ => replace_token(bytes, rng),
    }
}

/// Replaces the token under a random position with one of [`TOKENS`]: what reaches a text
/// reader's checks of values rather than its parser.
fn replace_token(bytes: &mut Vec<u8>, rng: &mut SplitMix64) {
    let word = |b: u8| b.is_ascii_alphanumeric() || b"._-+".contains(&b);
    let starts: Vec<usize> = (0..bytes.len())
        .filter(|&i| word(bytes[i]) && (i == 0 || !word(bytes[i - 1])))
        .collect();
    let token = TOKENS[below(rng, TOKENS.len())].as_bytes();
    if starts.is_empty() {
        bytes.extend_from_slice(token);
        return;
    }
    let start = starts[below(rng, starts.len())];
    let end = (start..bytes.len())
        .find(|&i| !word(bytes[i]))
        .unwrap_or(bytes.len());
    bytes.splice(start..end, token.iter().copied());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mutations_are_seeded_and_change_the_input() {
        let base = b"pretrain:\n  steps: 200\n  lr: 1.0e-3\n".to_vec();
        let run = |seed| {
            let mut rng = SplitMix64::new(seed);
            (0..50)
                .map(|_| mutate(&base, b"other", &mut rng))
                .collect::<Vec<_>>()
        };
        assert_eq!(run(7), run(7));
        let changed = run(7).iter().filter(|m| **m != base).count();
        assert!(changed >= 45, "{changed} of 50 changed");
    }
}
