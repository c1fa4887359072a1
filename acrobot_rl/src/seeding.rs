//! numpy's `SeedSequence` + `PCG64` + `Generator.uniform`, bit-exact, so that
//! `reset(seed=s)` draws the same start state as Gymnasium (`gymnasium.utils.seeding.np_random`).
//!
//! * SeedSequence (numpy `bit_generator.pyx`): the seed is split into little-endian 32-bit
//!   words, mixed into a pool of 4 words with the hashmix/mix functions
//!   (multiply-xorshift hashes with constants `INIT_A`, `MULT_A`, `MIX_MULT_L/R`), and
//!   `generate_state(4, uint64)` expands the pool with a second hash (`INIT_B`, `MULT_B`).
//! * PCG64 is PCG XSL-RR 128/64 seeded with state = w0·2⁶⁴ + w1, increment = w2·2⁶⁴ + w3
//!   (numpy's `pcg64_set_seed` equals `rand_pcg::Pcg64::new(state, stream)`).
//! * `uniform(low, high)` = low + (high − low) · ((next_u64 >> 11) · 2⁻⁵³).

use rand::RngCore;
use rand_pcg::Pcg64;

const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;
const POOL_SIZE: usize = 4;

fn hashmix(value: u32, hash_const: &mut u32) -> u32 {
    let mut v = value ^ *hash_const;
    *hash_const = hash_const.wrapping_mul(MULT_A);
    v = v.wrapping_mul(*hash_const);
    v ^ (v >> XSHIFT)
}

fn mix(x: u32, y: u32) -> u32 {
    let r = MIX_MULT_L.wrapping_mul(x).wrapping_sub(MIX_MULT_R.wrapping_mul(y));
    r ^ (r >> XSHIFT)
}

/// numpy `SeedSequence(seed).generate_state(n_words, np.uint64)`.
pub fn seed_sequence_state(seed: u128, n_words: usize) -> Vec<u64> {
    // _int_to_uint32_array
    let mut entropy = Vec::new();
    let mut n = seed;
    if n == 0 {
        entropy.push(0u32);
    }
    while n > 0 {
        entropy.push((n & 0xffff_ffff) as u32);
        n >>= 32;
    }
    // mix_entropy
    let mut pool = [0u32; POOL_SIZE];
    let mut hc = INIT_A;
    for (i, slot) in pool.iter_mut().enumerate() {
        *slot = hashmix(if i < entropy.len() { entropy[i] } else { 0 }, &mut hc);
    }
    for i_src in 0..POOL_SIZE {
        for i_dst in 0..POOL_SIZE {
            if i_src != i_dst {
                let h = hashmix(pool[i_src], &mut hc);
                pool[i_dst] = mix(pool[i_dst], h);
            }
        }
    }
    for &e in entropy.iter().skip(POOL_SIZE) {
        for i_dst in 0..POOL_SIZE {
            let h = hashmix(e, &mut hc);
            pool[i_dst] = mix(pool[i_dst], h);
        }
    }
    // generate_state
    let mut hc = INIT_B;
    let words32: Vec<u32> = (0..2 * n_words)
        .map(|i| {
            let mut v = pool[i % POOL_SIZE] ^ hc;
            hc = hc.wrapping_mul(MULT_B);
            v = v.wrapping_mul(hc);
            v ^ (v >> XSHIFT)
        })
        .collect();
    words32.chunks_exact(2).map(|w| (w[0] as u64) | ((w[1] as u64) << 32)).collect()
}

/// `np.random.Generator(np.random.PCG64(SeedSequence(seed)))`, the draws Gymnasium uses.
#[derive(Clone, Debug)]
pub struct NpRandom {
    rng: Pcg64,
}

impl NpRandom {
    /// Gymnasium's `seeding.np_random(seed)`.
    pub fn from_seed(seed: u64) -> Self {
        let s = seed_sequence_state(seed as u128, 4);
        let state = ((s[0] as u128) << 64) | s[1] as u128;
        let inc = ((s[2] as u128) << 64) | s[3] as u128;
        Self { rng: Pcg64::new(state, inc) }
    }
    pub fn next_u64(&mut self) -> u64 {
        self.rng.next_u64()
    }
    /// numpy `random()`: (next_u64 >> 11) · 2⁻⁵³.
    pub fn next_f64(&mut self) -> f64 {
        (self.rng.next_u64() >> 11) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }
    /// numpy `uniform(low, high)` = low + (high − low)·random().
    pub fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low) * self.next_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn deterministic_and_distinct() {
        let a: Vec<u64> = {
            let mut r = NpRandom::from_seed(1);
            (0..3).map(|_| r.next_u64()).collect()
        };
        let b: Vec<u64> = {
            let mut r = NpRandom::from_seed(1);
            (0..3).map(|_| r.next_u64()).collect()
        };
        let c: Vec<u64> = {
            let mut r = NpRandom::from_seed(2);
            (0..3).map(|_| r.next_u64()).collect()
        };
        assert_eq!(a, b);
        assert_ne!(a, c);
        let mut r = NpRandom::from_seed(7);
        for _ in 0..1000 {
            let u = r.uniform(-0.1, 0.1);
            assert!((-0.1..0.1).contains(&u));
        }
    }
}
