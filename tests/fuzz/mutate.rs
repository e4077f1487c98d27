//! A small seeded mutator in the AFL manner: each input is a seed with one to four of bit
//! flips, interesting integers (0, 1, -1, 2^31, 2^63…) written over 1, 2, 4 or 8 bytes,
//! truncation, deletion, duplication, random bytes inserted, and splices from another seed.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

const INTERESTING: [u64; 12] = [
    0,
    1,
    2,
    0x7f,
    0x80,
    0xff,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_ffff,
    0x7fff_ffff_ffff_ffff,
    0x8000_0000_0000_0000,
    u64::MAX,
];

/// One mutated input from `seeds`.
pub fn mutate(rng: &mut ChaCha8Rng, seeds: &[Vec<u8>]) -> Vec<u8> {
    let mut data = seeds[rng.gen_range(0..seeds.len())].clone();
    for _ in 0..rng.gen_range(1..=4) {
        mutate_once(rng, &mut data, seeds);
    }
    data
}

fn mutate_once(rng: &mut ChaCha8Rng, data: &mut Vec<u8>, seeds: &[Vec<u8>]) {
    if data.is_empty() {
        data.extend((0..rng.gen_range(1..64)).map(|_| rng.gen::<u8>()));
        return;
    }
    let len = data.len();
    let at = rng.gen_range(0..len);
    match rng.gen_range(0..8) {
        0 => {
            for _ in 0..rng.gen_range(1..=8) {
                let k = rng.gen_range(0..len);
                data[k] ^= 1 << rng.gen_range(0..8);
            }
        }
        1 => {
            let width = [1usize, 2, 4, 8][rng.gen_range(0..4)];
            let value = INTERESTING[rng.gen_range(0..INTERESTING.len())];
            let value = if rng.gen() {
                value
            } else {
                value.wrapping_neg()
            };
            let bytes = value.to_le_bytes();
            let end = (at + width).min(len);
            data[at..end].copy_from_slice(&bytes[..end - at]);
        }
        2 => data.truncate(at),
        3 => {
            let n = rng.gen_range(1..=(len - at).min(256));
            data.drain(at..at + n);
        }
        4 => {
            let n = rng.gen_range(1..=(len - at).min(256));
            let chunk = data[at..at + n].to_vec();
            let to = rng.gen_range(0..=data.len());
            data.splice(to..to, chunk);
        }
        5 => {
            let n = rng.gen_range(1..=64);
            let bytes: Vec<u8> = (0..n).map(|_| rng.gen()).collect();
            data.splice(at..at, bytes);
        }
        6 => {
            let other = &seeds[rng.gen_range(0..seeds.len())];
            if !other.is_empty() {
                let from = rng.gen_range(0..other.len());
                let n = rng.gen_range(1..=(other.len() - from).min(1024));
                let end = (at + n).min(len);
                data.splice(at..end, other[from..from + n].iter().copied());
            }
        }
        _ => {
            // ASCII digits: text formats' counts and indices.
            let digits: Vec<u8> = (0..rng.gen_range(1..12))
                .map(|_| b'0' + rng.gen_range(0..10))
                .collect();
            let end = (at + digits.len()).min(len);
            data.splice(at..end, digits);
        }
    }
}
