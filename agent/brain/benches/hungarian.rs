//! Linear assignment on uniform random costs in [0, 1).
//!
//! Run: `cargo bench -p uav-brain --bench hungarian` (filter e.g. `-- 'uniform/(10|100)$'`).

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, SamplingMode};
use uav_brain::hungarian::Solver;

#[path = "support/uniform.rs"]
mod uniform;
use uniform::uniform_matrix;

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
