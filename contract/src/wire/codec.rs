//! The per-tick messages' postcard bodies, written and read by hand.
//!
//! Every tick an agent process decodes a sample and a share per radio neighbour and encodes a
//! share and a command; the plant encodes a sample and decodes a command per agent. Through
//! serde, postcard walks each field through a visitor and a sequence access, a large part of
//! an agent's tick (docs/PERFORMANCE.md). Here [`Share`], [`Sample`] and [`AgentMsg`] are
//! written and read by straight-line code over the same bytes:
//!
//! - **encoding** gives exactly the bytes of `postcard::to_extend` of the derived `Serialize`
//!   (varints for integers and lengths, enum variants and UAV ids; f64 as 8 little-endian
//!   bytes; a one-byte tag per `Option` and `bool`; the heartbeat lists as one byte string,
//!   [`super::heard_list`]);
//! - **decoding** gives the value of postcard's `from_bytes` of the derived `Deserialize`, or
//!   the same `postcard::Error` at the same field: the end of the buffer, an overlong varint,
//!   a bad `bool` or `Option` tag, and `SerdeDeCustom` for everything the derived impls refuse
//!   (an unknown variant, a UAV id of 0, a malformed heartbeat list). It writes into a value
//!   kept from earlier ([`DecodeInPlace`]): each list is cleared and refilled in the capacity it
//!   already has (a cost row's entries too), so a steady stream allocates nothing, and no
//!   allocation is sized by a length the message claims.
//!
//! The tests hold both halves to serde's: the bytes on random messages, the value or error on
//! random and on damaged ones. Each function destructures its message without `..`, so a field
//! added to a message does not compile until it is written and read here too. Every other
//! message (the orchestrator's control, the plant's status) keeps serde's own postcard path
//! ([`super::Message`]'s default).

use super::agent_to_agent::{CostRow, Heard, Share, ViewTag};
use super::agent_to_plant::AgentMsg;
use super::heard_list;
use super::plant_to_agent::{Hop, Sample, TargetFix, Track, TrackKind};
use crate::ids::UavId;
use postcard::Error as E;

type R<T> = Result<T, E>;

/// A message that decodes by hand into an existing value of its type, reusing its allocations.
pub trait DecodeInPlace {
    /// Overwrites `place` with the message body `r` holds (leaving it part-written on an error).
    fn take_into(r: &mut Reader<'_>, place: &mut Self) -> R<()>;
}

/// The body of one message, read front to back with postcard's rules.
pub struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    /// A reader at the start of `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        Self { bytes, at: 0 }
    }

    /// Bytes not read yet.
    #[inline]
    pub fn rest(&self) -> usize {
        self.bytes.len() - self.at
    }

    #[inline]
    fn byte(&mut self) -> R<u8> {
        let b = *self.bytes.get(self.at).ok_or(E::DeserializeUnexpectedEnd)?;
        self.at += 1;
        Ok(b)
    }

    /// The next `n` bytes (postcard's `try_take_n`: nothing is taken when fewer are left).
    #[inline]
    fn take(&mut self, n: usize) -> R<&'a [u8]> {
        if self.rest() < n {
            return Err(E::DeserializeUnexpectedEnd);
        }
        let s = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(s)
    }

    #[inline]
    fn bool(&mut self) -> R<bool> {
        match self.byte()? {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(E::DeserializeBadBool),
        }
    }

    /// An `Option`'s tag: whether a value follows.
    #[inline]
    fn some(&mut self) -> R<bool> {
        match self.byte()? {
            0 => Ok(false),
            1 => Ok(true),
            _ => Err(E::DeserializeBadOption),
        }
    }

    /// A LEB128 varint of at most `MAX` bytes whose last byte is at most `LAST` (postcard's
    /// `try_take_varint_*`: 3 and 3 for u16, 5 and 15 for u32, 10 and 1 for u64). Values below
    /// 2^21 (a mission's ticks) are read without a loop; the rest, and every error, by
    /// postcard's own loop.
    #[inline]
    fn varint<const MAX: usize, const LAST: u8>(&mut self) -> R<u64> {
        match *self.bytes.get(self.at..).unwrap_or(&[]) {
            [b0, ..] if b0 < 0x80 => {
                self.at += 1;
                Ok(b0 as u64)
            }
            // The second byte is never the last one allowed (MAX >= 3).
            [b0, b1, ..] if b1 < 0x80 => {
                self.at += 2;
                Ok((b0 & 0x7f) as u64 | (b1 as u64) << 7)
            }
            // The third is u16's last: that one goes through the loop and its check.
            [b0, b1, b2, ..] if MAX > 3 && b2 < 0x80 => {
                self.at += 3;
                Ok((b0 & 0x7f) as u64 | ((b1 & 0x7f) as u64) << 7 | (b2 as u64) << 14)
            }
            _ => self.long_varint::<MAX, LAST>(),
        }
    }

    #[inline(never)]
    fn long_varint<const MAX: usize, const LAST: u8>(&mut self) -> R<u64> {
        let mut out = 0u64;
        for i in 0..MAX {
            let b = self.byte()?;
            out |= ((b & 0x7f) as u64) << (7 * i);
            if b & 0x80 == 0 {
                return if i == MAX - 1 && b > LAST { Err(E::DeserializeBadVarint) } else { Ok(out) };
            }
        }
        Err(E::DeserializeBadVarint)
    }

    #[inline]
    fn u16(&mut self) -> R<u16> {
        self.varint::<3, 3>().map(|v| v as u16)
    }

    #[inline]
    fn u32(&mut self) -> R<u32> {
        self.varint::<5, 15>().map(|v| v as u32)
    }

    #[inline]
    fn u64(&mut self) -> R<u64> {
        self.varint::<10, 1>()
    }

    /// A sequence's or a byte string's length.
    #[inline]
    fn len(&mut self) -> R<usize> {
        self.u64().map(|v| v as usize)
    }

    #[inline]
    fn uav(&mut self) -> R<UavId> {
        UavId::new(self.u16()? as u64).map_err(|_| E::SerdeDeCustom)
    }

    #[inline]
    fn f64s<const N: usize>(&mut self) -> R<[f64; N]> {
        let b = self.take(8 * N)?;
        let mut a = [0.0; N];
        for (x, c) in a.iter_mut().zip(b.chunks_exact(8)) {
            *x = f64::from_le_bytes(c.try_into().expect("8 bytes"));
        }
        Ok(a)
    }

    #[inline]
    fn f64(&mut self) -> R<f64> {
        self.f64s::<1>().map(|[x]| x)
    }

    /// A variant index below `n` (serde refuses any other through a custom error).
    #[inline]
    fn variant(&mut self, n: u32) -> R<u32> {
        match self.u32()? {
            v if v < n => Ok(v),
            _ => Err(E::SerdeDeCustom),
        }
    }

    fn heard_into(&mut self, list: &mut Vec<Heard>) -> R<()> {
        // The empty list (a byte string of length 1 holding the count 0): two of a steady
        // share's three lists.
        if self.bytes.get(self.at..self.at + 2) == Some(&[1, 0]) {
            self.at += 2;
            list.clear();
            return Ok(());
        }
        let n = self.len()?;
        let bytes = self.take(n)?;
        heard_list::decode_into(bytes, list).map_err(|_| E::SerdeDeCustom)
    }

    fn ids_into(&mut self, list: &mut Vec<UavId>) -> R<()> {
        let n = self.len()?;
        list.clear();
        // Each id takes a byte at least: a claimed length beyond the bytes sizes nothing.
        list.reserve(n.min(self.rest()));
        for _ in 0..n {
            list.push(self.uav()?);
        }
        Ok(())
    }

    fn f64s_into(&mut self, list: &mut Vec<f64>) -> R<()> {
        let n = self.len()?;
        let bytes = self.take(n.checked_mul(8).ok_or(E::DeserializeUnexpectedEnd)?)?;
        list.clear();
        list.extend(bytes.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))));
        Ok(())
    }

    fn tag(&mut self) -> R<Option<ViewTag>> {
        Ok(match self.some()? {
            false => None,
            true => Some(ViewTag { members_hash: self.u64()?, fault_tick: self.u64()? }),
        })
    }

    fn rows_into(&mut self, rows: &mut Vec<CostRow>) -> R<()> {
        let n = self.len()?;
        for i in 0..n {
            if i == rows.len() {
                rows.push(CostRow { uav: UavId::from_index(0), costs: Vec::new() });
            }
            let CostRow { uav, costs } = &mut rows[i];
            *uav = self.uav()?;
            self.f64s_into(costs)?;
        }
        rows.truncate(n);
        Ok(())
    }

    fn track(&mut self) -> R<Track> {
        let kind = match self.variant(2)? {
            0 => TrackKind::Obstacle,
            _ => TrackKind::Uav,
        };
        Ok(Track { kind, id: self.u32()?, pos: self.f64s()?, vel: self.f64s()?, radius: self.f64()? })
    }
}

/// A varint (postcard's LEB128).
#[inline]
fn put_varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push(v as u8 | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

#[inline]
fn put_uav(out: &mut Vec<u8>, id: UavId) {
    put_varint(out, id.get() as u64);
}

#[inline]
fn put_f64s(out: &mut Vec<u8>, xs: &[f64]) {
    for x in xs {
        out.extend_from_slice(&x.to_bits().to_le_bytes());
    }
}

#[inline]
fn put_bool(out: &mut Vec<u8>, b: bool) {
    out.push(b as u8);
}

/// A heartbeat list as a byte string: its length, then its compact form. The length comes first
/// and is not known before the list is written, so one byte is kept for it and widened in the
/// rare case of a list of 128 bytes or more.
fn put_heard(out: &mut Vec<u8>, list: &[Heard]) {
    let at = out.len();
    out.push(0);
    heard_list::append(list, out);
    let n = out.len() - at - 1;
    if n < 0x80 {
        out[at] = n as u8;
    } else {
        // The length's varint from a stack buffer: an exact-size iterator, so the splice
        // moves the list once and allocates nothing.
        let (mut len, mut k, mut v) = ([0u8; 10], 0, n as u64);
        while v >= 0x80 {
            len[k] = v as u8 | 0x80;
            v >>= 7;
            k += 1;
        }
        len[k] = v as u8;
        out.splice(at..at + 1, len[..=k].iter().copied());
    }
}

fn put_tag(out: &mut Vec<u8>, tag: &Option<ViewTag>) {
    match tag {
        None => out.push(0),
        Some(ViewTag { members_hash, fault_tick }) => {
            out.push(1);
            put_varint(out, *members_hash);
            put_varint(out, *fault_tick);
        }
    }
}

impl Share {
    /// Appends the postcard body of this share.
    pub(crate) fn put(&self, out: &mut Vec<u8>) {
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
        } = self;
        put_uav(out, *from);
        put_varint(out, *tick);
        put_f64s(out, offset);
        match accel {
            None => out.push(0),
            Some(a) => {
                out.push(1);
                put_f64s(out, a);
            }
        }
        match target {
            None => out.push(0),
            Some((k, s)) => {
                out.push(1);
                put_varint(out, *k);
                put_f64s(out, s);
            }
        }
        put_varint(out, *incarnation as u64);
        put_varint(out, *heard_at);
        match heard_base {
            None => out.push(0),
            Some(b) => {
                out.push(1);
                put_varint(out, *b);
            }
        }
        put_heard(out, heard);
        put_heard(out, departed);
        put_heard(out, acks);
        put_tag(out, view);
        put_varint(out, rows.len() as u64);
        for CostRow { uav, costs } in rows {
            put_uav(out, *uav);
            put_varint(out, costs.len() as u64);
            put_f64s(out, costs);
        }
        put_varint(out, held.len() as u64);
        out.extend_from_slice(held);
        put_tag(out, decided);
        put_bool(out, *leaving);
        put_bool(out, *avoiding);
    }
}

impl DecodeInPlace for Share {
    fn take_into(r: &mut Reader<'_>, place: &mut Self) -> R<()> {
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
        } = place;
        *from = r.uav()?;
        *tick = r.u64()?;
        *offset = r.f64s()?;
        *accel = if r.some()? { Some(r.f64s()?) } else { None };
        *target = if r.some()? { Some((r.u64()?, r.f64s()?)) } else { None };
        *incarnation = r.u32()?;
        *heard_at = r.u64()?;
        *heard_base = if r.some()? { Some(r.u64()?) } else { None };
        r.heard_into(heard)?;
        r.heard_into(departed)?;
        r.heard_into(acks)?;
        *view = r.tag()?;
        r.rows_into(rows)?;
        let n = r.len()?;
        let bytes = r.take(n)?;
        held.clear();
        held.extend_from_slice(bytes);
        *decided = r.tag()?;
        *leaving = r.bool()?;
        *avoiding = r.bool()?;
        Ok(())
    }
}

impl Sample {
    /// Appends the postcard body of this sample.
    pub(crate) fn put(&self, out: &mut Vec<u8>) {
        let Sample { tick, t, state, target, neighbours, links_soon, preflight, hop, commanded, tracks, end } = self;
        put_varint(out, *tick);
        put_f64s(out, &[*t]);
        put_f64s(out, state);
        match target {
            None => out.push(0),
            Some(TargetFix { state, primary }) => {
                out.push(1);
                put_f64s(out, state);
                put_bool(out, *primary);
            }
        }
        for list in [neighbours, links_soon] {
            put_varint(out, list.len() as u64);
            for id in list {
                put_uav(out, *id);
            }
        }
        put_bool(out, *preflight);
        put_varint(out, *hop as u64);
        put_bool(out, *commanded);
        put_varint(out, tracks.len() as u64);
        for Track { kind, id, pos, vel, radius } in tracks {
            put_varint(out, *kind as u64);
            put_varint(out, *id as u64);
            put_f64s(out, pos);
            put_f64s(out, vel);
            put_f64s(out, &[*radius]);
        }
        put_bool(out, *end);
    }
}

impl DecodeInPlace for Sample {
    fn take_into(r: &mut Reader<'_>, place: &mut Self) -> R<()> {
        let Sample { tick, t, state, target, neighbours, links_soon, preflight, hop, commanded, tracks, end } = place;
        *tick = r.u64()?;
        *t = r.f64()?;
        *state = r.f64s()?;
        *target = if r.some()? { Some(TargetFix { state: r.f64s()?, primary: r.bool()? }) } else { None };
        r.ids_into(neighbours)?;
        r.ids_into(links_soon)?;
        *preflight = r.bool()?;
        *hop = match r.variant(2)? {
            0 => Hop::Share,
            _ => Hop::Command,
        };
        *commanded = r.bool()?;
        let n = r.len()?;
        tracks.clear();
        // A track takes 42 bytes at least.
        tracks.reserve(n.min(r.rest() / 42));
        for _ in 0..n {
            tracks.push(r.track()?);
        }
        *end = r.bool()?;
        Ok(())
    }
}

impl AgentMsg {
    /// Appends the postcard body of this message.
    pub(crate) fn put(&self, out: &mut Vec<u8>) {
        match self {
            AgentMsg::Ready { uav, pid } => {
                put_varint(out, 0);
                put_uav(out, *uav);
                put_varint(out, *pid as u64);
            }
            AgentMsg::Subscribed { uav } => {
                put_varint(out, 1);
                put_uav(out, *uav);
            }
            AgentMsg::Shared { uav, tick } => {
                put_varint(out, 2);
                put_uav(out, *uav);
                put_varint(out, *tick);
            }
            AgentMsg::Command { uav, tick, u, leaving } => {
                put_varint(out, 3);
                put_uav(out, *uav);
                put_varint(out, *tick);
                put_f64s(out, u);
                put_bool(out, *leaving);
            }
        }
    }
}

impl DecodeInPlace for AgentMsg {
    fn take_into(r: &mut Reader<'_>, place: &mut Self) -> R<()> {
        *place = match r.variant(4)? {
            0 => AgentMsg::Ready { uav: r.uav()?, pid: r.u32()? },
            1 => AgentMsg::Subscribed { uav: r.uav()? },
            2 => AgentMsg::Shared { uav: r.uav()?, tick: r.u64()? },
            _ => AgentMsg::Command { uav: r.uav()?, tick: r.u64()?, u: r.f64s()?, leaving: r.bool()? },
        };
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{decode, decode_into, encode_into, encode_serde_into, Message, WireError};
    use serde::Deserialize;
    use std::fmt;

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
            match self.below(40) {
                // The odd ones too: their bits travel unchanged.
                0 => f64::NAN,
                1 => -0.0,
                2 => f64::INFINITY,
                3 => f64::from_bits(self.next()),
                _ => (self.next() as i64) as f64 / 1e15,
            }
        }
        fn coin(&mut self) -> bool {
            self.next() & 1 == 1
        }
        /// Small and large ids, so every varint width of a u16 occurs.
        fn id(&mut self) -> UavId {
            UavId::new((self.next() >> (48 + self.below(16))).max(1)).expect("id")
        }
        /// Values of every varint width.
        fn wide(&mut self) -> u64 {
            self.next() >> self.below(64)
        }
        fn heard(&mut self) -> Vec<Heard> {
            // Up to 60 entries: lists of 128 bytes and more (a two-byte length) occur.
            (0..self.below(60))
                .map(|_| Heard { uav: self.id(), incarnation: self.below(3) as u32, tick: self.wide() })
                .collect()
        }
        fn tag(&mut self) -> Option<ViewTag> {
            self.coin().then(|| ViewTag { members_hash: self.next(), fault_tick: self.wide() })
        }
    }

    fn share(r: &mut Rng) -> Share {
        Share {
            from: r.id(),
            tick: r.wide(),
            offset: [r.f(), r.f(), r.f(), r.f()],
            accel: r.coin().then(|| [r.f(), r.f()]),
            target: r.coin().then(|| (r.wide(), [r.f(), r.f(), r.f(), r.f()])),
            incarnation: r.next() as u32 >> r.below(32),
            heard_at: r.wide(),
            heard_base: r.coin().then(|| r.wide()),
            heard: r.heard(),
            departed: r.heard(),
            acks: r.heard(),
            view: r.tag(),
            rows: (0..r.below(5))
                .map(|_| CostRow { uav: r.id(), costs: (0..r.below(20)).map(|_| r.f()).collect() })
                .collect(),
            held: (0..r.below(200)).map(|_| r.next() as u8).collect(),
            decided: r.tag(),
            leaving: r.coin(),
            avoiding: r.coin(),
        }
    }

    fn sample(r: &mut Rng) -> Sample {
        Sample {
            tick: r.wide(),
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
                    id: r.next() as u32 >> r.below(32),
                    pos: [r.f(), r.f()],
                    vel: [r.f(), r.f()],
                    radius: r.f().abs(),
                })
                .collect(),
            end: r.coin(),
        }
    }

    fn agent_msg(r: &mut Rng) -> AgentMsg {
        match r.below(4) {
            0 => AgentMsg::Ready { uav: r.id(), pid: r.next() as u32 >> r.below(32) },
            1 => AgentMsg::Subscribed { uav: r.id() },
            2 => AgentMsg::Shared { uav: r.id(), tick: r.wide() },
            _ => AgentMsg::Command { uav: r.id(), tick: r.wide(), u: [r.f(), r.f()], leaving: r.coin() },
        }
    }

    /// Equal, NaNs included: their bits are compared through the encoding.
    fn same_value<T: Message>(a: &T, b: &T) -> bool {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        encode_serde_into(a, &mut x).expect("encodes");
        encode_serde_into(b, &mut y).expect("encodes");
        x == y
    }

    /// Decoding by hand into `place` gives what serde's `decode` gives: the same value, or the
    /// same error.
    fn same<T>(bytes: &[u8], place: &mut T)
    where
        T: DecodeInPlace + Message + for<'de> Deserialize<'de> + fmt::Debug,
    {
        let fresh = decode::<T>(bytes);
        let kept = decode_into(bytes, place);
        match (&fresh, &kept) {
            (Ok(v), Ok(())) => assert!(same_value(v, place), "{v:?} against {place:?} from {bytes:?}"),
            (Err(a), Err(b)) => assert_eq!(a, b, "{bytes:?}"),
            _ => panic!("decode gave {fresh:?}, decode_into {kept:?}, for {bytes:?}"),
        }
    }

    /// The hand encoding is serde's postcard encoding to the byte.
    fn same_bytes<T: Message + fmt::Debug>(m: &T, hand: &mut Vec<u8>, serde: &mut Vec<u8>) {
        encode_into(m, hand).expect("encodes");
        encode_serde_into(m, serde).expect("encodes");
        assert_eq!(hand, serde, "{m:?}");
    }

    #[test]
    fn the_hand_encoding_is_postcard_s_to_the_byte() {
        let mut r = Rng(0x9e37_79b9_7f4a_7c15);
        let (mut hand, mut serde) = (Vec::new(), Vec::new());
        let mut long_lists = 0;
        for _ in 0..3000 {
            let m = share(&mut r);
            long_lists += [&m.heard, &m.departed, &m.acks].iter().filter(|l| l.len() > 42).count();
            same_bytes(&m, &mut hand, &mut serde);
            same_bytes(&sample(&mut r), &mut hand, &mut serde);
            same_bytes(&agent_msg(&mut r), &mut hand, &mut serde);
        }
        assert!(long_lists > 100, "lists whose length takes two bytes must occur ({long_lists})");
        // The extremes of every field.
        let mut m = share(&mut r);
        m.from = UavId::new(65535).expect("id");
        m.tick = u64::MAX;
        m.incarnation = u32::MAX;
        m.heard = (1..=65535)
            .step_by(97)
            .map(|u| Heard { uav: UavId::new(u).expect("id"), incarnation: u32::MAX, tick: u64::MAX })
            .collect();
        same_bytes(&m, &mut hand, &mut serde);
        same_bytes(&Share::blank(UavId::new(1).expect("id")), &mut hand, &mut serde);
        same_bytes(&Sample::blank(), &mut hand, &mut serde);
    }

    #[test]
    fn messages_decode_into_a_kept_value_as_they_decode_fresh() {
        let mut r = Rng(0x9e37_79b9_7f4a_7c15);
        // Each place holds the previous message: longer and shorter lists, rows reused.
        let (mut sh, mut sa, mut am) = (share(&mut r), sample(&mut r), agent_msg(&mut r));
        let mut buf = Vec::new();
        for _ in 0..3000 {
            let m = share(&mut r);
            encode_serde_into(&m, &mut buf).expect("encodes");
            same(&buf, &mut sh);
            assert!(same_value(&sh, &m));
            let m = sample(&mut r);
            encode_serde_into(&m, &mut buf).expect("encodes");
            same(&buf, &mut sa);
            assert!(same_value(&sa, &m));
            let m = agent_msg(&mut r);
            encode_serde_into(&m, &mut buf).expect("encodes");
            same(&buf, &mut am);
            assert!(same_value(&am, &m));
        }
    }

    #[test]
    fn damaged_messages_fail_by_hand_with_serde_s_error() {
        let mut r = Rng(0x2545_f491_4f6c_dd1d);
        let mut buf = Vec::new();
        let (mut sh, mut sa, mut am) = (share(&mut r), sample(&mut r), agent_msg(&mut r));
        let mut errors = [0u32; 3];
        let mut kinds = std::collections::BTreeSet::new();
        for i in 0..12_000 {
            match i % 3 {
                0 => encode_serde_into(&share(&mut r), &mut buf).expect("encodes"),
                1 => encode_serde_into(&sample(&mut r), &mut buf).expect("encodes"),
                _ => encode_serde_into(&agent_msg(&mut r), &mut buf).expect("encodes"),
            }
            // Cut short, one to three bytes changed, or one byte too many.
            match r.below(3) {
                0 => buf.truncate(r.below(buf.len() as u64) as usize),
                1 => {
                    for _ in 0..1 + r.below(3) {
                        let at = 2 + r.below(buf.len() as u64 - 2) as usize;
                        buf[at] = r.next() as u8;
                    }
                }
                _ => buf.push(r.next() as u8),
            }
            for (k, e) in [decode::<Share>(&buf).err(), decode::<Sample>(&buf).err(), decode::<AgentMsg>(&buf).err()]
                .into_iter()
                .enumerate()
            {
                if let Some(e) = e {
                    errors[k] += 1;
                    kinds.insert(e.to_string());
                }
            }
            same(&buf, &mut sh);
            same(&buf, &mut sa);
            same(&buf, &mut am);
            // A part-written place is simply overwritten by the next message.
            let m = share(&mut r);
            let mut ok = Vec::new();
            encode_into(&m, &mut ok).expect("encodes");
            decode_into(&ok, &mut sh).expect("decodes");
            assert!(same_value(&sh, &m));
        }
        assert!(errors.iter().all(|&e| e > 6000), "most damaged messages must fail ({errors:?} of 12,000)");
        // Every kind of failure occurred: the end, a bad varint, bool and option, serde's own
        // refusals, trailing bytes.
        assert!(kinds.len() >= 6, "{kinds:#?}");
        assert_eq!(decode_into(&buf[..1], &mut sh), Err(WireError::TooShort(1)));
    }

    #[test]
    fn garbage_fails_by_hand_as_through_serde() {
        let mut r = Rng(0x1234_5678_9abc_def1);
        let (mut sh, mut sa, mut am) = (share(&mut r), sample(&mut r), agent_msg(&mut r));
        let v = crate::wire::WIRE_VERSION.to_le_bytes();
        for len in 0..400 {
            for _ in 0..20 {
                let mut bytes: Vec<u8> = v.to_vec();
                // Mostly small bytes, so tags and short varints are valid often enough to go deep.
                bytes.extend((0..len).map(|_| if r.coin() { r.below(3) as u8 } else { r.next() as u8 }));
                same(&bytes, &mut sh);
                same(&bytes, &mut sa);
                same(&bytes, &mut am);
            }
        }
    }

    #[test]
    fn overlong_and_overflowing_varints_are_refused_as_postcard_does() {
        let v = crate::wire::WIRE_VERSION.to_le_bytes();
        let mut am = AgentMsg::Subscribed { uav: UavId::new(1).expect("id") };
        // Subscribed { uav }, the id as a varint of three bytes: its last byte may be at most 3.
        for (id, ok) in [(&[0x81, 0x80, 0x03][..], true), (&[0x81, 0x80, 0x04], false), (&[0x81, 0x80, 0x83], false)] {
            let mut b = v.to_vec();
            b.push(1);
            b.extend_from_slice(id);
            same(&b, &mut am);
            assert_eq!(decode_into(&b, &mut am).is_ok(), ok, "{b:?}");
        }
        // Shared { uav: 1, tick }, the tick as a varint of ten bytes: its last byte at most 1.
        for (last, ok) in [(1u8, true), (2, false)] {
            let mut b = v.to_vec();
            b.extend_from_slice(&[2, 1]);
            b.extend_from_slice(&[0xff; 9]);
            b.push(last);
            same(&b, &mut am);
            assert_eq!(decode_into(&b, &mut am).is_ok(), ok, "{b:?}");
        }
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

    #[test]
    fn a_claimed_length_beyond_the_bytes_sizes_nothing() {
        let v = crate::wire::WIRE_VERSION.to_le_bytes();
        let mut sa = Sample::blank();
        // tick 0, t, state, no target, then a neighbour list claiming 2^62 entries.
        let mut b = v.to_vec();
        b.push(0);
        b.extend_from_slice(&[0; 40]);
        b.push(0);
        b.extend_from_slice(&[0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x80, 0x40]);
        b.push(1);
        same(&b, &mut sa);
        assert!(sa.neighbours.capacity() < 16, "{}", sa.neighbours.capacity());
    }
}
