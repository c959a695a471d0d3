//! The seeded uniform cost matrices of the solver's benchmarks, shared by
//! `benches/hungarian.rs` and `examples/assign_bench.rs` (which `scripts/bench_hungarian.py`
//! rebuilds in numpy): entry k (row-major) is splitmix64's k-th output from `seed`, its top
//! 53 bits scaled to [0, 1). No RNG dependency, and every run sees the same matrices.

use uav_brain::hungarian::CostMatrix;

/// The n x n matrix of `seed`.
pub fn uniform_matrix(n: usize, seed: u64) -> CostMatrix {
    let mut state = seed;
    let data = (0..n * n)
        .map(|_| {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        })
        .collect();
    CostMatrix::new(n, n, data).expect("n * n entries")
}
