//! Fixed-point decimals for the records written per sample: the same characters as
//! `format!("{x:.d}")`, without the formatting machinery.
//!
//! std's `{:.d}` expands the binary value exactly and rounds it to `d` decimals, ties to even
//! (`0.0078125` is `0.007812` at six decimals). Done generally that is Grisu with a Dragon
//! fallback, and the trajectory writes five numbers per body per sample. For the magnitudes a mission has, the same rounding is a few integer
//! operations: `x = m 2^e` with a 53-bit `m`, so `x 10^d` is `m 10^d` (at most 2^73 for
//! `d <= 6`) shifted by `e`, rounded on the bits shifted out. Larger or non-finite values, and
//! more than nine decimals, go to std. A test compares both on random and tie values.

use std::io::{self, Write};

/// Most decimals handled here (10^9 times a 53-bit mantissa still fits in 128 bits).
const MAX_DECIMALS: usize = 9;

/// Writes `x` with `decimals` digits after the point, exactly as `write!(out, "{x:.decimals$}")`.
pub fn write_fixed(out: &mut impl Write, x: f64, decimals: usize) -> io::Result<()> {
    let mut buf = [0u8; 48];
    match fixed(x, decimals, &mut buf) {
        Some(text) => out.write_all(text),
        None => write!(out, "{x:.decimals$}"),
    }
}

/// `x` to `decimals` places in `buf`, or None when std must do it (non-finite, |x| >= 2^63,
/// `|x| 10^d` of 2^64 or more, or more than [`MAX_DECIMALS`] decimals).
fn fixed(x: f64, decimals: usize, buf: &mut [u8; 48]) -> Option<&[u8]> {
    if decimals > MAX_DECIMALS || !x.is_finite() || x.abs() >= (1u64 << 63) as f64 {
        return None;
    }
    let bits = x.to_bits();
    let biased = ((bits >> 52) & 0x7ff) as i32;
    let fraction = bits & ((1u64 << 52) - 1);
    let (m, e) = if biased == 0 { (fraction, -1074) } else { (fraction | (1u64 << 52), biased - 1075) };
    let scale = 10u128.pow(decimals as u32);
    // n = x 10^d, rounded half to even.
    let n = if e >= 0 {
        // An integer below 2^63: exact, nothing to round.
        ((m as u128) << e) * scale
    } else {
        let p = m as u128 * scale;
        let s = (-e) as u32;
        if s >= 127 {
            // p < 2^83, so x 10^d < 2^-44: rounds to zero.
            0
        } else {
            let q = p >> s;
            let rest = p & ((1u128 << s) - 1);
            let half = 1u128 << (s - 1);
            if rest > half || (rest == half && q & 1 == 1) {
                q + 1
            } else {
                q
            }
        }
    };
    // Digits from the right: the fraction's (zero-padded), the point, the integer part's, in
    // 64-bit arithmetic (128-bit division is a library call per digit).
    let n = u64::try_from(n).ok()?;
    let scale = scale as u64;
    let mut at = buf.len();
    let (mut whole, mut part) = (n / scale, n % scale);
    for _ in 0..decimals {
        at -= 1;
        buf[at] = b'0' + (part % 10) as u8;
        part /= 10;
    }
    if decimals > 0 {
        at -= 1;
        buf[at] = b'.';
    }
    loop {
        at -= 1;
        buf[at] = b'0' + (whole % 10) as u8;
        whole /= 10;
        if whole == 0 {
            break;
        }
    }
    if bits >> 63 == 1 {
        // std writes the sign of every negative value, -0.0 and what rounds to zero included.
        at -= 1;
        buf[at] = b'-';
    }
    Some(&buf[at..])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    fn ours(x: f64, d: usize) -> String {
        let mut out = Vec::new();
        write_fixed(&mut out, x, d).unwrap();
        String::from_utf8(out).unwrap()
    }

    #[test]
    fn every_value_is_written_as_std_writes_it() {
        let mut rng = SplitMix64(41);
        let mut values = vec![0.0, -0.0, 1.0, -1.0, 0.5, 1.5, 2.5, -2.5, 1e-7, -1e-9, 5e-324, -5e-324, 2.2e-308];
        values.extend([9.2e18, 9.3e18, -9.3e18, f64::MAX, f64::MIN, f64::INFINITY, f64::NEG_INFINITY, f64::NAN]);
        // Ties at six decimals: odd multiples of 1/128 (x 10^6 ends in .5 exactly), and of
        // 1/2^k generally for the other precisions.
        for k in 0..2000u64 {
            values.push((2 * k + 1) as f64 / 128.0);
            values.push(-((2 * k + 1) as f64) / 1024.0);
            values.push((2 * k + 1) as f64 / 2.0);
        }
        for _ in 0..30_000 {
            // Random bit patterns (every magnitude), and values of a mission's scale.
            values.push(f64::from_bits(rng.next_u64()));
            let scale = 10f64.powi((rng.next_u64() % 24) as i32 - 12);
            values.push(((rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * scale);
        }
        for &x in &values {
            for d in 0..=10 {
                assert_eq!(ours(x, d), format!("{x:.d$}"), "{x:e} to {d} decimals");
            }
        }
    }
}
