//! Times the Hungarian solver on the seeded uniform matrices `scripts/bench_hungarian.py`
//! rebuilds in numpy for scipy, so both solve the very same problems.
//!
//! Run: `cargo run --release -p uav-brain --example assign_bench -- 10 100 1000` (sizes; add
//! `--reps K` for the best of K solves). Prints one JSON object per size: `n`, `cost`, `best_s`.
//!
//! The matrix of size n: entry k (row-major) is splitmix64's k-th output from the seed
//! `0x5EED ^ n`, its top 53 bits scaled to [0, 1).

use std::time::Instant;
use uav_brain::hungarian::Solver;

#[path = "../benches/support/uniform.rs"]
mod uniform;
use uniform::uniform_matrix;

fn main() {
    let mut reps = 3usize;
    let mut sizes = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let parsed = if a == "--reps" {
            args.next().and_then(|r| r.parse().ok()).map(|r| reps = r)
        } else {
            a.parse().ok().filter(|n: &usize| *n > 0).map(|n| sizes.push(n))
        };
        if parsed.is_none() {
            eprintln!("error: {a:?} is not a matrix size (a positive integer) or `--reps K`");
            std::process::exit(2);
        }
    }
    let mut solver = Solver::new();
    for n in sizes {
        let m = uniform_matrix(n, 0x5EED ^ n as u64);
        let mut best = f64::INFINITY;
        let mut cost = f64::NAN;
        for _ in 0..reps.max(1) {
            let t = Instant::now();
            let a = solver.solve(&m).expect("uniform costs are feasible");
            best = best.min(t.elapsed().as_secs_f64());
            cost = a.cost;
        }
        println!("{{\"n\":{n},\"cost\":{cost:.12},\"best_s\":{best:.6}}}");
    }
}
