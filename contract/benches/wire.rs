//! Encoding and decoding a share's heartbeat list: the compact byte form on the wire
//! (`uav_contract::wire::heard_list`) against postcard's own encoding of the same `Vec<Heard>`
//! (what the wire carried before version 7), and a whole share as agents send it: written and
//! read by hand (`wire::codec`, what the processes use) against serde's postcard path for the
//! same bytes, and a steady ring64 share (empty heartbeat delta, four acknowledgements).
//!
//! Run: `cargo bench -p uav-contract --bench wire`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use uav_contract::ids::UavId;
use uav_contract::wire::agent_to_agent::{Heard, Share};
use uav_contract::wire::{decode, decode_into, encode_into, encode_serde_into, heard_list};

/// A steady-state list of `n` UAVs at tick 100,000: ticks within a ring's diameter.
fn list(n: u64) -> Vec<Heard> {
    (1..=n).map(|u| Heard { uav: UavId::new(u).expect("id"), incarnation: 0, tick: 100_000 - (u % 33) }).collect()
}

fn share(n: u64) -> Share {
    Share {
        tick: 100_000,
        offset: [1.0, 2.0, 3.0, 4.0],
        target: Some((99_999, [0.5, 0.1, -0.2, 0.3])),
        heard: list(n),
        ..Share::blank(UavId::new(1).expect("id"))
    }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("heartbeat_list");
    g.warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    for n in [0u64, 6, 64, 128] {
        let l = list(n);
        let mut buf = Vec::new();
        g.bench_with_input(BenchmarkId::new("compact_encode", n), &l, |b, l| {
            b.iter(|| heard_list::encode(black_box(l), &mut buf))
        });
        heard_list::encode(&l, &mut buf);
        let compact = buf.clone();
        g.bench_with_input(BenchmarkId::new("compact_decode", n), &compact, |b, bytes| {
            b.iter(|| heard_list::decode(black_box(bytes)).expect("decodes"))
        });
        let mut fields = vec![0u8; 16 * l.len() + 16];
        g.bench_with_input(BenchmarkId::new("postcard_encode", n), &l, |b, l| {
            b.iter(|| postcard::to_slice(black_box(l), &mut fields).expect("fits").len())
        });
        let used = postcard::to_slice(&l, &mut fields).expect("fits").len();
        let fields = fields[..used].to_vec();
        g.bench_with_input(BenchmarkId::new("postcard_decode", n), &fields, |b, bytes| {
            b.iter(|| postcard::from_bytes::<Vec<Heard>>(black_box(bytes)).expect("decodes"))
        });
        println!("n = {n}: compact {} bytes, postcard fields {} bytes", compact.len(), fields.len());
        let sh = share(n);
        let mut wire = Vec::new();
        g.bench_with_input(BenchmarkId::new("share_encode", n), &sh, |b, sh| {
            b.iter(|| encode_into(black_box(sh), &mut wire).expect("encodes"))
        });
        g.bench_with_input(BenchmarkId::new("share_encode_serde", n), &sh, |b, sh| {
            b.iter(|| encode_serde_into(black_box(sh), &mut wire).expect("encodes"))
        });
        encode_into(&sh, &mut wire).expect("encodes");
        let mut place = Share::blank(UavId::new(1).expect("id"));
        g.bench_with_input(BenchmarkId::new("share_decode_into", n), &wire, |b, bytes| {
            b.iter(|| decode_into(black_box(bytes), &mut place).expect("decodes"))
        });
        g.bench_with_input(BenchmarkId::new("share_decode_serde", n), &wire, |b, bytes| {
            b.iter(|| decode::<Share>(black_box(bytes)).expect("decodes"))
        });
    }
    // A steady ring64 share: its heartbeat delta and departures empty, the acknowledgements
    // of its four radio neighbours' lists: the share an agent decodes most often.
    let id = |u| UavId::new(u).expect("id");
    let steady = Share {
        tick: 5000,
        offset: [1.0, 2.0, 3.0, 4.0],
        accel: Some([0.1, 0.2]),
        target: Some((4990, [0.5, 0.1, -0.2, 0.3])),
        heard_at: 4999,
        heard_base: Some(4998),
        acks: [9, 11, 20, 40].map(|u| Heard { uav: id(u), incarnation: 0, tick: 4998 }).to_vec(),
        ..Share::blank(id(10))
    };
    let mut wire = Vec::new();
    encode_into(&steady, &mut wire).expect("encodes");
    let mut place = Share::blank(id(1));
    g.bench_with_input(BenchmarkId::new("share_decode_into", "steady_ring64"), &wire, |b, bytes| {
        b.iter(|| decode_into(black_box(bytes), &mut place).expect("decodes"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
