//! Decoding a message into one kept from earlier, so a steady receive allocates nothing.
//!
//! [`crate::wire::decode`] builds every list of a message afresh: a share's heartbeat lists,
//! its cost rows, a sample's neighbour lists and tracks. An agent process receives a sample and
//! a share per neighbour every tick, so that was several allocations per tick. Decoding with
//! [`crate::wire::decode_into`] writes the fields into an existing value instead: each list is
//! cleared and refilled in the capacity it already has (a cost row's entries too), and grows
//! only when a message is longer than any before.
//!
//! The seeds below read the same serde data model as the derived `Deserialize` impls, field by
//! field in declaration order, through the same deserializer calls, so a message decodes to
//! the same value with the same errors either way (the tests compare both on random messages
//! and on garbage). Each visitor destructures its struct without `..`: a field added to a
//! message does not compile until it is decoded here too. Only sequence-shaped formats (the
//! wire's postcard) are supported, as nothing else decodes in place.
//!
//! On an error the value is left part-written: the caller discards it (or decodes the next
//! message into it), never reads it.

use super::agent_to_agent::{CostRow, Heard, Share};
use super::heard_list;
use super::plant_to_agent::Sample;
use serde::de::{DeserializeSeed, Deserializer, Error, SeqAccess, Visitor};
use serde::Deserialize;
use std::fmt;

/// A message that decodes into an existing value of its type, reusing its allocations.
pub trait DecodeInPlace {
    /// Overwrites `place` with the message `d` holds.
    fn decode_in_place<'de, D: Deserializer<'de>>(d: D, place: &mut Self) -> Result<(), D::Error>;
}

impl DecodeInPlace for Share {
    fn decode_in_place<'de, D: Deserializer<'de>>(d: D, place: &mut Self) -> Result<(), D::Error> {
        const FIELDS: &[&str] = &[
            "from",
            "tick",
            "offset",
            "accel",
            "target",
            "incarnation",
            "heard_at",
            "heard_base",
            "heard",
            "departed",
            "acks",
            "view",
            "rows",
            "held",
            "decided",
            "leaving",
            "avoiding",
        ];
        d.deserialize_struct("Share", FIELDS, ShareSeed(place))
    }
}

impl DecodeInPlace for Sample {
    fn decode_in_place<'de, D: Deserializer<'de>>(d: D, place: &mut Self) -> Result<(), D::Error> {
        const FIELDS: &[&str] = &[
            "tick",
            "t",
            "state",
            "target",
            "neighbours",
            "links_soon",
            "preflight",
            "hop",
            "commanded",
            "tracks",
            "end",
        ];
        d.deserialize_struct("Sample", FIELDS, SampleSeed(place))
    }
}

/// The next field of a struct, decoded whole (fields that own no heap memory).
fn field<'de, A: SeqAccess<'de>, T: Deserialize<'de>>(
    seq: &mut A,
    i: usize,
    what: &'static str,
) -> Result<T, A::Error> {
    seq.next_element()?.ok_or_else(|| A::Error::invalid_length(i, &what))
}

/// The next field of a struct, decoded into `seed`'s place.
fn field_into<'de, A: SeqAccess<'de>, S: DeserializeSeed<'de, Value = ()>>(
    seq: &mut A,
    seed: S,
    i: usize,
    what: &'static str,
) -> Result<(), A::Error> {
    seq.next_element_seed(seed)?.ok_or_else(|| A::Error::invalid_length(i, &what))
}

struct ShareSeed<'a>(&'a mut Share);

impl<'de> Visitor<'de> for ShareSeed<'_> {
    type Value = ();

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("struct Share")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        const WHAT: &str = "struct Share with 17 elements";
        let Share {
            from,
            tick,
            offset,
            accel,
            target,
            incarnation,
            heard_at,
            heard_base,
            heard,
            departed,
            acks,
            view,
            rows,
            held,
            decided,
            leaving,
            avoiding,
        } = self.0;
        *from = field(&mut seq, 0, WHAT)?;
        *tick = field(&mut seq, 1, WHAT)?;
        *offset = field(&mut seq, 2, WHAT)?;
        *accel = field(&mut seq, 3, WHAT)?;
        *target = field(&mut seq, 4, WHAT)?;
        *incarnation = field(&mut seq, 5, WHAT)?;
        *heard_at = field(&mut seq, 6, WHAT)?;
        *heard_base = field(&mut seq, 7, WHAT)?;
        field_into(&mut seq, HeardSeed(heard), 8, WHAT)?;
        field_into(&mut seq, HeardSeed(departed), 9, WHAT)?;
        field_into(&mut seq, HeardSeed(acks), 10, WHAT)?;
        *view = field(&mut seq, 11, WHAT)?;
        field_into(&mut seq, RowsSeed(rows), 12, WHAT)?;
        field_into(&mut seq, VecSeed(held), 13, WHAT)?;
        *decided = field(&mut seq, 14, WHAT)?;
        *leaving = field(&mut seq, 15, WHAT)?;
        *avoiding = field(&mut seq, 16, WHAT)?;
        Ok(())
    }
}

struct SampleSeed<'a>(&'a mut Sample);

impl<'de> Visitor<'de> for SampleSeed<'_> {
    type Value = ();

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("struct Sample")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        const WHAT: &str = "struct Sample with 11 elements";
        let Sample { tick, t, state, target, neighbours, links_soon, preflight, hop, commanded, tracks, end } = self.0;
        *tick = field(&mut seq, 0, WHAT)?;
        *t = field(&mut seq, 1, WHAT)?;
        *state = field(&mut seq, 2, WHAT)?;
        *target = field(&mut seq, 3, WHAT)?;
        field_into(&mut seq, VecSeed(neighbours), 4, WHAT)?;
        field_into(&mut seq, VecSeed(links_soon), 5, WHAT)?;
        *preflight = field(&mut seq, 6, WHAT)?;
        *hop = field(&mut seq, 7, WHAT)?;
        *commanded = field(&mut seq, 8, WHAT)?;
        field_into(&mut seq, VecSeed(tracks), 9, WHAT)?;
        *end = field(&mut seq, 10, WHAT)?;
        Ok(())
    }
}

/// A heartbeat list in its compact form ([`heard_list`]), into an existing list.
struct HeardSeed<'a>(&'a mut Vec<Heard>);

impl<'de> DeserializeSeed<'de> for HeardSeed<'_> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_bytes(self)
    }
}

impl<'de> Visitor<'de> for HeardSeed<'_> {
    type Value = ();

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a heartbeat list as bytes")
    }

    fn visit_bytes<E: Error>(self, v: &[u8]) -> Result<(), E> {
        heard_list::decode_into(v, self.0).map_err(E::custom)
    }

    fn visit_borrowed_bytes<E: Error>(self, v: &'de [u8]) -> Result<(), E> {
        self.visit_bytes(v)
    }
}

/// A list of elements that own no heap memory, into an existing list.
struct VecSeed<'a, T>(&'a mut Vec<T>);

impl<'de, T: Deserialize<'de>> DeserializeSeed<'de> for VecSeed<'_, T> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de, T: Deserialize<'de>> Visitor<'de> for VecSeed<'_, T> {
    type Value = ();

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a sequence")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        self.0.clear();
        while let Some(x) = seq.next_element()? {
            self.0.push(x);
        }
        Ok(())
    }
}

/// Cost rows, into existing rows: each row's entries are refilled in its own capacity.
struct RowsSeed<'a>(&'a mut Vec<CostRow>);

impl<'de> DeserializeSeed<'de> for RowsSeed<'_> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_seq(self)
    }
}

impl<'de> Visitor<'de> for RowsSeed<'_> {
    type Value = ();

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a sequence")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let rows = self.0;
        let mut n = 0;
        loop {
            let more = if n < rows.len() {
                seq.next_element_seed(RowSeed(&mut rows[n]))?.is_some()
            } else {
                match seq.next_element::<CostRow>()? {
                    Some(row) => {
                        rows.push(row);
                        true
                    }
                    None => false,
                }
            };
            if !more {
                break;
            }
            n += 1;
        }
        rows.truncate(n);
        Ok(())
    }
}

struct RowSeed<'a>(&'a mut CostRow);

impl<'de> DeserializeSeed<'de> for RowSeed<'_> {
    type Value = ();

    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_struct("CostRow", &["uav", "costs"], self)
    }
}

impl<'de> Visitor<'de> for RowSeed<'_> {
    type Value = ();

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("struct CostRow")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        const WHAT: &str = "struct CostRow with 2 elements";
        let CostRow { uav, costs } = self.0;
        *uav = field(&mut seq, 0, WHAT)?;
        field_into(&mut seq, VecSeed(costs), 1, WHAT)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ids::UavId;
    use crate::wire::agent_to_agent::ViewTag;
    use crate::wire::plant_to_agent::{Hop, TargetFix, Track, TrackKind};
    use crate::wire::{decode, decode_into, encode_into, WireError};

    /// xorshift64: the tests' messages, the same on every run.
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }
        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }
        fn f(&mut self) -> f64 {
            (self.next() as i64) as f64 / 1e15
        }
        fn coin(&mut self) -> bool {
            self.next() & 1 == 1
        }
        fn id(&mut self) -> UavId {
            UavId::new(1 + self.below(200)).expect("id")
        }
        fn heard(&mut self) -> Vec<Heard> {
            (0..self.below(12))
                .map(|_| Heard {
                    uav: self.id(),
                    incarnation: self.below(3) as u32,
                    tick: self.next() >> self.below(64),
                })
                .collect()
        }
        fn tag(&mut self) -> Option<ViewTag> {
            self.coin().then(|| ViewTag { members_hash: self.next(), fault_tick: self.below(100_000) })
        }
    }

    fn share(r: &mut Rng) -> Share {
        Share {
            from: r.id(),
            tick: r.next() >> r.below(64),
            offset: [r.f(), r.f(), r.f(), r.f()],
            accel: r.coin().then(|| [r.f(), r.f()]),
            target: r.coin().then(|| (r.below(1 << 40), [r.f(), r.f(), r.f(), r.f()])),
            incarnation: r.next() as u32 >> r.below(32),
            heard_at: r.next() >> r.below(64),
            heard_base: r.coin().then(|| r.next() >> r.below(64)),
            heard: r.heard(),
            departed: r.heard(),
            acks: r.heard(),
            view: r.tag(),
            rows: (0..r.below(5))
                .map(|_| CostRow { uav: r.id(), costs: (0..r.below(7)).map(|_| r.f()).collect() })
                .collect(),
            held: (0..r.below(4)).map(|_| r.next() as u8).collect(),
            decided: r.tag(),
            leaving: r.coin(),
            avoiding: r.coin(),
        }
    }

    fn sample(r: &mut Rng) -> Sample {
        Sample {
            tick: r.next() >> r.below(64),
            t: r.f(),
            state: [r.f(), r.f(), r.f(), r.f()],
            target: r.coin().then(|| TargetFix { state: [r.f(), r.f(), r.f(), r.f()], primary: r.coin() }),
            neighbours: (0..r.below(6)).map(|_| r.id()).collect(),
            links_soon: (0..r.below(3)).map(|_| r.id()).collect(),
            preflight: r.coin(),
            hop: if r.coin() { Hop::Share } else { Hop::Command },
            commanded: r.coin(),
            tracks: (0..r.below(4))
                .map(|_| Track {
                    kind: if r.coin() { TrackKind::Obstacle } else { TrackKind::Uav },
                    id: r.below(50) as u32,
                    pos: [r.f(), r.f()],
                    vel: [r.f(), r.f()],
                    radius: r.f().abs(),
                })
                .collect(),
            end: r.coin(),
        }
    }

    /// Decoding into `place` gives what `decode` gives: the same value, or the same error.
    fn same<T>(bytes: &[u8], place: &mut T)
    where
        T: DecodeInPlace + for<'de> Deserialize<'de> + PartialEq + fmt::Debug,
    {
        let fresh = decode::<T>(bytes);
        let kept = decode_into(bytes, place);
        match (&fresh, &kept) {
            (Ok(v), Ok(())) => assert_eq!(v, place, "{bytes:?}"),
            (Err(a), Err(b)) => assert_eq!(a, b, "{bytes:?}"),
            _ => panic!("decode gave {fresh:?}, decode_into {kept:?}, for {bytes:?}"),
        }
    }

    #[test]
    fn messages_decode_into_a_kept_value_as_they_decode_fresh() {
        let mut r = Rng(0x9e37_79b9_7f4a_7c15);
        // Each place holds the previous message: longer and shorter lists, rows reused.
        let (mut sh, mut sa) = (share(&mut r), sample(&mut r));
        let mut buf = Vec::new();
        for _ in 0..3000 {
            let m = share(&mut r);
            encode_into(&m, &mut buf).expect("encodes");
            decode_into(&buf, &mut sh).expect("decodes");
            assert_eq!(sh, m);
            let m = sample(&mut r);
            encode_into(&m, &mut buf).expect("encodes");
            decode_into(&buf, &mut sa).expect("decodes");
            assert_eq!(sa, m);
        }
    }

    #[test]
    fn damaged_messages_fail_in_place_with_the_error_of_a_fresh_decode() {
        let mut r = Rng(0x2545_f491_4f6c_dd1d);
        let mut buf = Vec::new();
        let (mut sh, mut sa) = (share(&mut r), sample(&mut r));
        let mut errors = 0;
        for i in 0..4000 {
            if i % 2 == 0 {
                encode_into(&share(&mut r), &mut buf).expect("encodes");
            } else {
                encode_into(&sample(&mut r), &mut buf).expect("encodes");
            }
            // Cut short, one byte changed, or one byte too many.
            match r.below(3) {
                0 => buf.truncate(r.below(buf.len() as u64) as usize),
                1 => {
                    let at = 2 + r.below(buf.len() as u64 - 2) as usize;
                    buf[at] = r.next() as u8;
                }
                _ => buf.push(r.next() as u8),
            }
            errors += decode::<Share>(&buf).is_err() as u32;
            same(&buf, &mut sh);
            same(&buf, &mut sa);
            // A part-written place is simply overwritten by the next message.
            let m = share(&mut r);
            let mut ok = Vec::new();
            encode_into(&m, &mut ok).expect("encodes");
            decode_into(&ok, &mut sh).expect("decodes");
            assert_eq!(sh, m);
        }
        assert!(errors > 2000, "most damaged messages must fail ({errors} of 4000)");
        assert_eq!(decode_into(&buf[..1], &mut sh), Err(WireError::TooShort(1)));
    }

    #[test]
    fn a_steady_stream_decodes_without_growing_its_lists() {
        let mut r = Rng(7);
        let mut m = share(&mut r);
        m.heard = (1..=64).map(|u| Heard { uav: UavId::new(u).expect("id"), incarnation: 0, tick: 1000 }).collect();
        m.rows = vec![CostRow { uav: m.from, costs: vec![1.0; 64] }; 3];
        let mut buf = Vec::new();
        encode_into(&m, &mut buf).expect("encodes");
        let mut place = m.clone();
        let caps = |s: &Share| (s.heard.as_ptr(), s.heard.capacity(), s.rows.as_ptr(), s.rows[2].costs.as_ptr());
        let before = caps(&place);
        for tick in 1001..1100 {
            m.tick = tick;
            m.heard.iter_mut().for_each(|h| h.tick = tick);
            encode_into(&m, &mut buf).expect("encodes");
            decode_into(&buf, &mut place).expect("decodes");
            assert_eq!(place, m);
            assert_eq!(caps(&place), before, "the lists stay in their allocations");
        }
    }
}
