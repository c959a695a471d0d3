//! The compact wire form of a heartbeat list (`Share::heard`, `Share::departed`).
//!
//! A share carries the whole list (one entry per UAV the sender knows alive) when a neighbour
//! needs it, and otherwise only the entries that changed (`Share::heard_base`); the same form
//! carries the departures and the acknowledgements (`Share::acks`). When every share carried
//! the whole list, at N = 64 its encoding and decoding were the largest cost of an agent
//! process besides waking up: postcard goes through serde's sequence visitor entry by entry,
//! three fields each. Here the list is one byte string, written and read by a plain loop:
//!
//! ```text
//! count                      varint
//! per entry, in list order:
//!   uav         - previous   zigzag varint   (previous uav starts at 0)
//!   incarnation              varint
//!   tick        - previous   zigzag varint   (previous tick starts at 0)
//! ```
//!
//! The differences are taken modulo 2^64, so every list has exactly one encoding and every
//! `u64` tick is representable. A list comes ordered by UAV and its ticks lie within the
//! graph's diameter of each other, so an entry takes 3 bytes in the steady state (5-6 as
//! postcard fields). Decoding rejects a count the bytes cannot hold (no allocation is sized by
//! an untrusted count), a UAV id of 0 or above 65535, an incarnation above `u32::MAX`, an
//! overlong varint and bytes left over, each with an error that names it.

use super::agent_to_agent::Heard;
use crate::ids::UavId;
use serde::de::{Error, SeqAccess, Visitor};
use serde::{Deserializer, Serializer};
use std::cell::RefCell;
use std::fmt;

/// The smallest encoded entry: three one-byte varints.
const MIN_ENTRY_BYTES: usize = 3;

thread_local! {
    /// The encoding buffer, reused: a share encodes without allocating.
    static SCRATCH: RefCell<Vec<u8>> = const { RefCell::new(Vec::new()) };
}

/// Serializes `list` as one byte string (the format above).
pub fn serialize<S: Serializer>(list: &[Heard], s: S) -> Result<S::Ok, S::Error> {
    SCRATCH.with(|buf| match buf.try_borrow_mut() {
        Ok(mut buf) => {
            encode(list, &mut buf);
            s.serialize_bytes(&buf)
        }
        // Only a serializer that re-enters this one from inside `serialize_bytes` lands here.
        Err(_) => {
            let mut own = Vec::new();
            encode(list, &mut own);
            s.serialize_bytes(&own)
        }
    })
}

/// Deserializes a list written by [`serialize`].
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Heard>, D::Error> {
    d.deserialize_bytes(ListVisitor)
}

/// Writes `list` into `out` (cleared first).
pub fn encode(list: &[Heard], out: &mut Vec<u8>) {
    out.clear();
    append(list, out);
}

/// Appends the form of `list` to `out`.
pub fn append(list: &[Heard], out: &mut Vec<u8>) {
    put(out, list.len() as u64);
    let (mut uav, mut tick) = (0u64, 0u64);
    for h in list {
        let u = h.uav.get() as u64;
        put(out, zigzag(u.wrapping_sub(uav) as i64));
        put(out, h.incarnation as u64);
        put(out, zigzag(h.tick.wrapping_sub(tick) as i64));
        (uav, tick) = (u, h.tick);
    }
}

/// Reads a list from `bytes`, which it must fill exactly.
pub fn decode(bytes: &[u8]) -> Result<Vec<Heard>, String> {
    let mut list = Vec::new();
    decode_into(bytes, &mut list)?;
    Ok(list)
}

/// Reads a list from `bytes` into `list` (cleared first, refilled in its capacity); on an
/// error `list` holds the entries read before it.
///
/// A list whose varints take at most 4 bytes each (every list of a mission: counts and ids
/// below 2^16, a first tick below 2^27, 37 hours at 1 kHz) is read by a loop that checks
/// nothing it cannot fail on (such an incarnation fits `u32`, such a tick difference cannot
/// overflow). Anything else, an error included, is read again from the start by the
/// checked reader, so the result and every error are the checked reader's. An agent decodes
/// three lists per neighbour share a tick (in the steady state the acknowledgements hold a
/// few entries, the other two are empty and never get here: `codec::Reader::heard_into`
/// takes them at once), so this loop is on an agent's hot path.
pub fn decode_into(bytes: &[u8], list: &mut Vec<Heard>) -> Result<(), String> {
    if decode_short(bytes, list).is_some() {
        return Ok(());
    }
    decode_checked(bytes, list)
}

/// The common case of [`decode_into`]: `None` whenever the checked reader must decide.
#[inline(always)]
fn decode_short(bytes: &[u8], list: &mut Vec<Heard>) -> Option<()> {
    list.clear();
    let mut rest = bytes;
    let count = short_varint(&mut rest)?;
    if count * MIN_ENTRY_BYTES as u64 > rest.len() as u64 {
        return None;
    }
    list.reserve(count as usize);
    let (mut uav, mut tick) = (0u64, 0u64);
    for _ in 0..count {
        uav = uav.wrapping_add(unzigzag(short_varint(&mut rest)?) as u64);
        let id = UavId::new(uav).ok()?;
        let incarnation = short_varint(&mut rest)? as u32;
        tick = tick.wrapping_add(unzigzag(short_varint(&mut rest)?) as u64);
        list.push(Heard { uav: id, incarnation, tick });
    }
    rest.is_empty().then_some(())
}

/// A varint of 1 to 4 bytes (below 2^28) from the front of `rest`, or `None`.
#[inline(always)]
fn short_varint(rest: &mut &[u8]) -> Option<u64> {
    match **rest {
        [b0, ..] if b0 < 0x80 => {
            *rest = &rest[1..];
            Some(b0 as u64)
        }
        [b0, b1, ..] if b1 < 0x80 => {
            *rest = &rest[2..];
            Some((b0 & 0x7f) as u64 | (b1 as u64) << 7)
        }
        [b0, b1, b2, ..] if b2 < 0x80 => {
            *rest = &rest[3..];
            Some((b0 & 0x7f) as u64 | ((b1 & 0x7f) as u64) << 7 | (b2 as u64) << 14)
        }
        [b0, b1, b2, b3, ..] if b3 < 0x80 => {
            *rest = &rest[4..];
            Some((b0 & 0x7f) as u64 | ((b1 & 0x7f) as u64) << 7 | ((b2 & 0x7f) as u64) << 14 | (b3 as u64) << 21)
        }
        _ => None,
    }
}

/// [`decode_into`] checking every varint, id, incarnation and the count.
#[cold]
fn decode_checked(bytes: &[u8], list: &mut Vec<Heard>) -> Result<(), String> {
    list.clear();
    let mut r = Reader { bytes, at: 0 };
    let count = r.varint("count")?;
    let room = (bytes.len() - r.at) / MIN_ENTRY_BYTES;
    if count > room as u64 {
        return Err(format!("heartbeat list claims {count} entries, its {} bytes hold at most {room}", bytes.len()));
    }
    list.reserve(count as usize);
    let (mut uav, mut tick) = (0u64, 0u64);
    for i in 0..count {
        let u = uav.wrapping_add(unzigzag(r.varint("uav")?) as u64);
        let uav_id = UavId::new(u).map_err(|e| format!("heartbeat entry {i}: {e}"))?;
        let incarnation = r.varint("incarnation")?;
        let incarnation = u32::try_from(incarnation)
            .map_err(|_| format!("heartbeat entry {i}: incarnation {incarnation} exceeds {}", u32::MAX))?;
        let t = tick.wrapping_add(unzigzag(r.varint("tick")?) as u64);
        list.push(Heard { uav: uav_id, incarnation, tick: t });
        (uav, tick) = (u, t);
    }
    if r.at != bytes.len() {
        return Err(format!("{} bytes left after a heartbeat list of {count} entries", bytes.len() - r.at));
    }
    Ok(())
}

fn zigzag(v: i64) -> u64 {
    ((v << 1) ^ (v >> 63)) as u64
}

fn unzigzag(v: u64) -> i64 {
    ((v >> 1) as i64) ^ -((v & 1) as i64)
}

fn put(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push(v as u8 | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    /// One LEB128 varint of at most 10 bytes that fits `u64`.
    #[inline]
    fn varint(&mut self, what: &str) -> Result<u64, String> {
        // Up to 4 bytes as the short path reads them (such a varint is never an error); the
        // rest, and every error, by the loop.
        let mut rest = self.bytes.get(self.at..).unwrap_or(&[]);
        if let Some(v) = short_varint(&mut rest) {
            self.at = self.bytes.len() - rest.len();
            return Ok(v);
        }
        self.long_varint(what)
    }

    #[cold]
    fn long_varint(&mut self, what: &str) -> Result<u64, String> {
        let mut v = 0u64;
        for shift in (0..70).step_by(7) {
            let Some(&b) = self.bytes.get(self.at) else {
                return Err(format!("heartbeat list ends inside a varint ({what})"));
            };
            self.at += 1;
            if shift == 63 && b > 1 {
                return Err(format!("heartbeat list: varint ({what}) overflows 64 bits"));
            }
            v |= ((b & 0x7f) as u64) << shift;
            if b & 0x80 == 0 {
                return Ok(v);
            }
        }
        Err(format!("heartbeat list: varint ({what}) longer than 10 bytes"))
    }
}

struct ListVisitor;

impl<'de> Visitor<'de> for ListVisitor {
    type Value = Vec<Heard>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a heartbeat list as bytes")
    }

    fn visit_bytes<E: Error>(self, v: &[u8]) -> Result<Self::Value, E> {
        decode(v).map_err(E::custom)
    }

    fn visit_borrowed_bytes<E: Error>(self, v: &'de [u8]) -> Result<Self::Value, E> {
        decode(v).map_err(E::custom)
    }

    fn visit_byte_buf<E: Error>(self, v: Vec<u8>) -> Result<Self::Value, E> {
        decode(&v).map_err(E::custom)
    }

    /// Formats without a byte type (JSON) hand the bytes over as a sequence of numbers.
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let mut bytes = Vec::new();
        while let Some(b) = seq.next_element::<u8>()? {
            bytes.push(b);
        }
        decode(&bytes).map_err(A::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(uav: u64, incarnation: u32, tick: u64) -> Heard {
        Heard { uav: UavId::new(uav).expect("id"), incarnation, tick }
    }

    fn round_trip(list: &[Heard]) {
        let mut buf = Vec::new();
        encode(list, &mut buf);
        assert_eq!(decode(&buf).as_deref(), Ok(list), "{list:?} as {buf:?}");
    }

    #[test]
    fn lists_round_trip_in_any_order_and_at_the_extremes() {
        round_trip(&[]);
        round_trip(&[h(1, 0, 0)]);
        round_trip(&[h(3, 7, 1000), h(1, 0, 998), h(65535, u32::MAX, u64::MAX), h(2, 0, 0), h(65535, 0, 1)]);
        let mut x: u64 = 0x2545_F491_4F6C_DD1D;
        for _ in 0..500 {
            let mut next = || {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                x
            };
            let n = (next() % 40) as usize;
            let list: Vec<Heard> = (0..n)
                .map(|_| h(1 + next() % 65535, next() as u32 >> (next() % 32), next() >> (next() % 64)))
                .collect();
            round_trip(&list);
        }
    }

    #[test]
    fn a_steady_list_takes_three_bytes_an_entry() {
        let list: Vec<Heard> = (1..=64).map(|u| h(u, 0, 100_000 - u % 9)).collect();
        let mut buf = Vec::new();
        encode(&list, &mut buf);
        // The count, the first entry with its tick in full (3 bytes), then 3 bytes an entry.
        assert_eq!(buf.len(), 1 + (1 + 1 + 3) + 3 * 63);
    }

    /// The short reader, with the checked one behind it, gives the checked reader's result
    /// (the list, or the error and the entries read before it) on any bytes; and it alone
    /// reads the lists a mission sends.
    #[test]
    fn the_short_path_reads_what_the_checked_reader_reads() {
        let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let mut buf = Vec::new();
        let (mut short, mut checked) = (0, 0);
        for round in 0..20_000 {
            let n = (next() % 150) as usize;
            // Half the lists as missions make them (ids ascending, ticks close), half anything.
            let base = next() % (1 << 26);
            let list: Vec<Heard> = (0..n)
                .map(|i| match round % 2 {
                    0 => h(1 + i as u64 * 3 + next() % 3, (next() % 3) as u32, base + next() % 50),
                    _ => h(1 + next() % 65535, (next() as u32) >> (next() % 33).min(31), next() >> (next() % 64)),
                })
                .collect();
            encode(&list, &mut buf);
            match next() % 4 {
                0 => {}
                1 => {
                    let at = (next() as usize) % buf.len();
                    buf[at] = next() as u8;
                }
                2 => buf.truncate((next() as usize) % buf.len()),
                _ => buf.push(next() as u8),
            }
            if round % 3 == 0 {
                buf = (0..next() % 40).map(|_| next() as u8 & if next() % 2 == 0 { 0x7f } else { 0xff }).collect();
            }
            // Stale entries in both: the readers clear them.
            a.push(h(9, 9, 9));
            b.push(h(9, 9, 9));
            let fast = decode_into(&buf, &mut a);
            assert_eq!(fast, decode_checked(&buf, &mut b), "{buf:?}");
            assert_eq!(a, b, "{buf:?}");
            if decode_short(&buf, &mut a).is_some() {
                short += 1;
            } else {
                checked += 1;
            }
        }
        assert!(short > 2_000 && checked > 2_000, "both paths taken: {short} short, {checked} checked");
        // What a mission sends: an empty delta, acknowledgements, a whole list of 128 UAVs.
        let steady: Vec<Heard> = (1..=128).map(|u| h(u, (u % 3) as u32, 1_999_000 - u % 33)).collect();
        for list in [&[][..], &steady[..4], &steady[..]] {
            encode(list, &mut buf);
            assert_eq!(decode_short(&buf, &mut a), Some(()), "{} entries", list.len());
            assert_eq!(a, list);
        }
    }

    #[test]
    fn bad_lists_are_refused_with_what_is_wrong() {
        let err = |bytes: &[u8]| decode(bytes).expect_err("must not decode");
        assert!(err(&[]).contains("ends inside a varint (count)"));
        assert!(err(&[200, 1]).contains("claims 200 entries"), "an untrusted count sizes nothing");
        assert!(err(&[1, 0, 0, 0]).contains("UAV id"), "uav 0");
        assert!(err(&[1, 2, 0x80, 0x80, 0x80, 0x80, 0x10, 0]).contains("exceeds"), "incarnation above u32");
        assert!(err(&[1, 0x80, 0x80, 0x08, 0, 0]).contains("UAV id 65536"), "uav above 65535");
        assert!(err(&[1, 2, 0, 0, 9]).contains("1 bytes left"));
        assert!(err(&[1, 2, 0, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x7f]).contains("overflows"));
        let mut big = vec![1, 2, 0];
        big.extend([0xff; 11]);
        assert!(err(&big).contains("varint (tick)"));
    }
}
