//! The crate's random number generator: NumPy's `PCG64`, seeded exactly as
//! `numpy.random.default_rng(seed)` seeds it.
//!
//! Gymnasium draws CartPole's start states from `np.random.Generator(PCG64(SeedSequence(seed)))`.
//! Reproducing NumPy's `SeedSequence` (a small hash over the seed's 32-bit words) and its
//! `next_double` (the top 53 bits of one 64-bit output) makes `Episode::new(params, seed)`
//! start every episode where `gym.make("CartPole-v1").reset(seed=seed)` and the resets after it
//! start, bit for bit. Learners use the same generator for exploration and replay sampling, so one
//! seed drives a whole run.

use rand::Rng as _;

#[rustfmt::skip]
mod ziggurat_tables;

/// The generator type used everywhere in the crate (PCG XSL RR 128/64, as NumPy's `PCG64`).
pub type Rng = rand_pcg::Pcg64;

const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;
const POOL_SIZE: usize = 4;

fn hashmix(value: u32, hash_const: &mut u32) -> u32 {
    let mut value = value ^ *hash_const;
    *hash_const = hash_const.wrapping_mul(MULT_A);
    value = value.wrapping_mul(*hash_const);
    value ^ (value >> XSHIFT)
}

fn mix(x: u32, y: u32) -> u32 {
    let result = MIX_MULT_L
        .wrapping_mul(x)
        .wrapping_sub(MIX_MULT_R.wrapping_mul(y));
    result ^ (result >> XSHIFT)
}

/// `numpy.random.SeedSequence(seed).generate_state(4, np.uint64)`.
pub fn seed_sequence_state(seed: u64) -> [u64; 4] {
    // A Python int becomes its little-endian 32-bit words; zero is one zero word.
    let entropy: Vec<u32> = if seed >> 32 == 0 {
        vec![seed as u32]
    } else {
        vec![seed as u32, (seed >> 32) as u32]
    };
    let mut pool = [0u32; POOL_SIZE];
    let mut hash_const = INIT_A;
    for (i, slot) in pool.iter_mut().enumerate() {
        *slot = hashmix(entropy.get(i).copied().unwrap_or(0), &mut hash_const);
    }
    for src in 0..POOL_SIZE {
        for dst in 0..POOL_SIZE {
            if src != dst {
                let hashed = hashmix(pool[src], &mut hash_const);
                pool[dst] = mix(pool[dst], hashed);
            }
        }
    }
    // Entropy beyond the pool size is mixed in afterwards (never the case for a u64 seed).
    let mut words = [0u32; 8];
    let mut hash_const = INIT_B;
    for (i, word) in words.iter_mut().enumerate() {
        let mut value = pool[i % POOL_SIZE] ^ hash_const;
        hash_const = hash_const.wrapping_mul(MULT_B);
        value = value.wrapping_mul(hash_const);
        *word = value ^ (value >> XSHIFT);
    }
    std::array::from_fn(|i| u64::from(words[2 * i]) | (u64::from(words[2 * i + 1]) << 32))
}

/// A generator in the state `numpy.random.default_rng(seed)` starts in.
pub fn seeded(seed: u64) -> Rng {
    let s = seed_sequence_state(seed);
    let state = (u128::from(s[0]) << 64) | u128::from(s[1]);
    let stream = (u128::from(s[2]) << 64) | u128::from(s[3]);
    Rng::new(state, stream)
}

/// The generator's state as NumPy's `PCG64.state` names it: `(state, inc)`.
pub fn pcg_state(rng: &Rng) -> (u128, u128) {
    #[derive(serde::Deserialize)]
    struct Fields {
        state: u128,
        increment: u128,
    }
    // `rand_pcg` keeps its fields private but serialises them; the round trip is exact.
    let text = serde_json::to_string(rng).expect("a PCG state always serialises");
    let f: Fields = serde_json::from_str(&text).expect("a PCG state always reads back");
    (f.state, f.increment)
}

/// The generator NumPy's `PCG64` with `state = {"state": state, "inc": inc}` is; `None` if
/// `inc` is even (NumPy's increments are always odd).
pub fn from_pcg_state(state: u128, inc: u128) -> Option<Rng> {
    if inc.is_multiple_of(2) {
        return None;
    }
    let text = format!(r#"{{"state":{state},"increment":{inc}}}"#);
    serde_json::from_str(&text).ok()
}

/// A uniform double in [0, 1) from the top 53 bits of one output, as NumPy's `next_double`.
#[inline]
pub fn next_double(rng: &mut Rng) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
}

/// NumPy's `Generator.uniform(low, high)`: `low + (high - low) * next_double`.
#[inline]
pub fn uniform(rng: &mut Rng, low: f64, high: f64) -> f64 {
    low + (high - low) * next_double(rng)
}

/// An index uniform in `0..n` (Lemire's method through `rand`), for sampling and exploration.
#[inline]
pub fn below(rng: &mut Rng, n: usize) -> usize {
    use rand::RngExt as _;
    rng.random_range(0..n)
}

// NumPy's literals, kept as written there (they parse to the same doubles).
#[allow(clippy::excessive_precision)]
const ZIGGURAT_NOR_R: f64 = 3.6541528853610087963519472518;
#[allow(clippy::excessive_precision)]
const ZIGGURAT_NOR_INV_R: f64 = 0.27366123732975827203338247596;

/// NumPy's `Generator.standard_normal()`: its ziggurat sampler (`random_standard_normal` in
/// `numpy/random/src/distributions/distributions.c`) with NumPy's own tables, which
/// `tests/data/extract_ziggurat.py` copied out of NumPy and checked bit for bit.
pub fn standard_normal(rng: &mut Rng) -> f64 {
    use ziggurat_tables::{FI, KI, WI};
    let fi = |i: usize| f64::from_bits(FI[i]);
    loop {
        let mut r = rng.next_u64();
        let idx = (r & 0xff) as usize;
        r >>= 8;
        let negative = r & 1 == 1;
        let rabs = (r >> 1) & 0x000f_ffff_ffff_ffff;
        let mut x = rabs as f64 * f64::from_bits(WI[idx]);
        if negative {
            x = -x;
        }
        if rabs < KI[idx] {
            return x;
        }
        if idx == 0 {
            loop {
                let xx = -ZIGGURAT_NOR_INV_R * (-next_double(rng)).ln_1p();
                let yy = -(-next_double(rng)).ln_1p();
                if yy + yy > xx * xx {
                    return if (rabs >> 8) & 1 == 1 {
                        -(ZIGGURAT_NOR_R + xx)
                    } else {
                        ZIGGURAT_NOR_R + xx
                    };
                }
            }
        } else if (fi(idx - 1) - fi(idx)) * next_double(rng) + fi(idx) < (-0.5 * x * x).exp() {
            return x;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // NumPy 2.4.6: `g = np.random.default_rng(7); g.bit_generator.state`, then after `g.random()`.
    #[test]
    fn the_state_is_numpys_pcg64_state_and_restores() {
        let mut rng = seeded(7);
        let (state, inc) = pcg_state(&rng);
        assert_eq!(state, 208745520555909116978795849195383758904);
        assert_eq!(inc, 261136684632268670825940853076396136793);
        let copy = from_pcg_state(state, inc).unwrap();
        next_double(&mut rng);
        assert_eq!(pcg_state(&rng).0, 202649823521392248019888743452465977457);
        let mut copy = copy;
        next_double(&mut copy);
        assert_eq!(copy, rng);
        assert!(from_pcg_state(state, inc - 1).is_none());
    }

    // Values printed by NumPy 2.4.6: `np.random.default_rng(s).bit_generator.random_raw(3)`.
    #[test]
    fn seeded_matches_numpy_default_rng() {
        let cases: [(u64, [u64; 3]); 5] = [
            (
                0,
                [0xa30febcfd9c2825f, 0x4510bdf882d9d721, 0x0a7d3da94ecde8b8],
            ),
            (
                1,
                [0x8306bdf37922e4ff, 0xf35196bbc152a866, 0x24e7a4f608ec18cd],
            ),
            (
                42,
                [0xc621fbcd16d92688, 0x705a5661a791ffc1, 0xdbcd12c26eda1624],
            ),
            (
                (1 << 32) + 5,
                [0xc6323ec321deb8d1, 0x78814821c73a0583, 0xb22536d8e0ec17c0],
            ),
            (
                u64::MAX,
                [0xae163a7a8c47568f, 0xd86659f5f3382359, 0x01e52b195bc2d24a],
            ),
        ];
        for (seed, expected) in cases {
            let mut rng = seeded(seed);
            let got = [rng.next_u64(), rng.next_u64(), rng.next_u64()];
            assert_eq!(got, expected, "seed {seed}");
        }
    }

    #[test]
    fn seed_sequence_matches_numpy() {
        assert_eq!(
            seed_sequence_state(0),
            [
                15793235383387715774,
                12390638538380655177,
                2361836109651742017,
                3188717715514472916
            ]
        );
    }

    const NORMAL_SEED_3: [u64; 4] = [
        0x400053cd67810b16,
        0xc0047200820833aa,
        0x3fdac221aa4baeaf,
        0xbfe22b2b2a3f6eac,
    ];

    #[test]
    fn standard_normal_matches_numpy() {
        // np.random.default_rng(3).standard_normal(4), as bit patterns.
        let mut rng = seeded(3);
        let got: Vec<u64> = (0..4)
            .map(|_| standard_normal(&mut rng).to_bits())
            .collect();
        assert_eq!(got, NORMAL_SEED_3);
    }

    #[test]
    fn uniform_matches_numpy() {
        // np.random.default_rng(7).uniform(-0.05, 0.05, size=4)
        let mut rng = seeded(7);
        let got: Vec<f64> = (0..4).map(|_| uniform(&mut rng, -0.05, 0.05)).collect();
        assert_eq!(
            got,
            [
                0.012509546660466692,
                0.039721380096957554,
                0.02756856902451936,
                -0.027479281000940815
            ]
        );
    }
}
