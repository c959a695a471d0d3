//! Linear assignment on uniform random costs in [0, 1).
//!
//! Run: `cargo bench -p uav-agent --bench hungarian` (filter e.g. `-- 'uniform/(10|100)$'`).

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, SamplingMode};
use uav_agent::hungarian::{CostMatrix, Solver};

/// splitmix64, so the bench needs no RNG dependency and every run sees the same matrices.
fn uniform_matrix(n: usize, seed: u64) -> CostMatrix {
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

fn bench_uniform(c: &mut Criterion) {
    let mut group = c.benchmark_group("hungarian_uniform");
    for n in [10usize, 50, 100, 500, 1000, 2000, 5000] {
        if n >= 1000 {
            // One solve per sample: at n = 5000 a solve takes seconds.
            group.sampling_mode(SamplingMode::Flat);
            group.sample_size(10);
            group.warm_up_time(Duration::from_millis(500));
            group.measurement_time(Duration::from_secs(2));
        } else {
            group.sampling_mode(SamplingMode::Auto);
            group.sample_size(30);
            group.warm_up_time(Duration::from_secs(1));
            group.measurement_time(Duration::from_secs(3));
        }
        let matrix = uniform_matrix(n, 0x5EED ^ n as u64);
        let mut solver = Solver::new();
        group.bench_with_input(BenchmarkId::from_parameter(n), &matrix, |b, m| {
            b.iter(|| solver.solve(black_box(m)).expect("uniform costs are feasible"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_uniform);
criterion_main!(benches);
