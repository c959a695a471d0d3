//! Base functions theta(t) of the disturbance and target-input models (paper eq. 2 and 5).
//!
//! A mission file writes them as short strings: `"1"`, `"sin(2t)"`, `"t cos(2t)"`,
//! `"t*sin(t)"`, `"sin(0.5 t)"`, `"t"`. That is every form the paper's missions need:
//! `t^p * f(w t)` with p in {0, 1} and f in {1, sin, cos}.

use serde::{Deserialize, Serialize};
use std::fmt;

/// Which trigonometric factor a base function has.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Trig {
    /// No factor (a constant, or plain `t`).
    One,
    /// `sin(w t)`.
    Sin,
    /// `cos(w t)`.
    Cos,
}

/// One base function `t^t_pow * trig(omega t)`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Basis {
    /// 0 or 1: whether the function is multiplied by t.
    pub t_pow: u8,
    /// The trigonometric factor.
    pub trig: Trig,
    /// Angular frequency of the factor, rad/s (unused for [`Trig::One`]).
    pub omega: f64,
}

impl Basis {
    /// The value at time t.
    pub fn eval(&self, t: f64) -> f64 {
        let f = match self.trig {
            Trig::One => 1.0,
            Trig::Sin => (self.omega * t).sin(),
            Trig::Cos => (self.omega * t).cos(),
        };
        if self.t_pow == 1 {
            t * f
        } else {
            f
        }
    }

    /// Parses one function; the error says what was expected.
    pub fn parse(text: &str) -> Result<Self, String> {
        let s: String = text.chars().filter(|c| !c.is_whitespace()).collect();
        if s == "1" {
            return Ok(Self { t_pow: 0, trig: Trig::One, omega: 0.0 });
        }
        if s == "t" {
            return Ok(Self { t_pow: 1, trig: Trig::One, omega: 0.0 });
        }
        let (t_pow, rest) = match s.strip_prefix("t*").or_else(|| s.strip_prefix('t')) {
            Some(r) if r.starts_with("sin") || r.starts_with("cos") => (1, r),
            _ => (0, s.as_str()),
        };
        let trig = if rest.starts_with("sin(") {
            Trig::Sin
        } else if rest.starts_with("cos(") {
            Trig::Cos
        } else {
            return Err(format!(
                "base function {text:?} is not one of 1, t, sin(w t), cos(w t), t sin(w t), t cos(w t)"
            ));
        };
        let inner = rest[4..]
            .strip_suffix(')')
            .and_then(|a| a.strip_suffix('t'))
            .ok_or_else(|| format!("base function {text:?}: the argument must read (w t), e.g. sin(2t)"))?;
        let inner = inner.strip_suffix('*').unwrap_or(inner);
        let omega = if inner.is_empty() {
            1.0
        } else {
            inner.parse::<f64>().map_err(|_| format!("base function {text:?}: frequency {inner:?} is not a number"))?
        };
        if !omega.is_finite() {
            return Err(format!("base function {text:?}: frequency must be finite"));
        }
        Ok(Self { t_pow, trig, omega })
    }
}

impl TryFrom<String> for Basis {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        Self::parse(&s)
    }
}

impl From<Basis> for String {
    fn from(b: Basis) -> String {
        b.to_string()
    }
}

impl fmt::Display for Basis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let t = if self.t_pow == 1 { "t " } else { "" };
        match self.trig {
            Trig::One if self.t_pow == 1 => write!(f, "t"),
            Trig::One => write!(f, "1"),
            Trig::Sin => write!(f, "{t}sin({} t)", self.omega),
            Trig::Cos => write!(f, "{t}cos({} t)", self.omega),
        }
    }
}

/// A list of base functions made ready to evaluate every tick: its distinct frequencies, and
/// for each function which frequency it takes, sine or cosine, and whether times t. A brain
/// evaluates its two lists three times a tick, the world each list three times a step; this
/// form leaves each evaluation the `sin_cos` of every distinct frequency (one per list in the
/// missions) and a multiply per function, the same values as [`Basis::eval`] to the bit
/// (`sin_cos` returns exactly `(sin, cos)`; a test checks every form on this machine's libm).
/// Frequencies are told apart by their bits: `sin(-0 t)` is -0, not the +0 of `sin(0 t)`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Bases {
    /// The distinct frequencies, in the order the list meets them (the same bits count as one).
    omegas: Vec<f64>,
    terms: Vec<Term>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct Term {
    /// Index into `omegas`, or `None` for a function without a trigonometric factor.
    omega: Option<usize>,
    sin: bool,
    times_t: bool,
}

/// Frequencies beyond this many are each evaluated where a function needs them.
const AT_ONCE: usize = 8;

impl Bases {
    /// The list in evaluation form.
    pub fn new(list: &[Basis]) -> Self {
        let mut omegas: Vec<f64> = Vec::new();
        let terms = list
            .iter()
            .map(|b| {
                let omega = (b.trig != Trig::One).then(|| {
                    omegas.iter().position(|w| w.to_bits() == b.omega.to_bits()).unwrap_or_else(|| {
                        omegas.push(b.omega);
                        omegas.len() - 1
                    })
                });
                Term { omega, sin: b.trig == Trig::Sin, times_t: b.t_pow == 1 }
            })
            .collect();
        Self { omegas, terms }
    }

    /// The values at `t` into `out` (cleared first).
    pub fn eval_into(&self, t: f64, out: &mut Vec<f64>) {
        out.clear();
        let mut sc = [(0.0_f64, 0.0_f64); AT_ONCE];
        for (v, w) in sc.iter_mut().zip(&self.omegas) {
            *v = (w * t).sin_cos();
        }
        out.reserve(self.terms.len());
        for term in &self.terms {
            let f = match term.omega {
                None => 1.0,
                Some(i) => {
                    let (s, c) = if i < AT_ONCE { sc[i] } else { (self.omegas[i] * t).sin_cos() };
                    if term.sin {
                        s
                    } else {
                        c
                    }
                }
            };
            out.push(if term.times_t { t * f } else { f });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shared_evaluation_gives_each_function_s_own_value_to_the_bit() {
        let list: Vec<Basis> = ["sin(t)", "t cos(t)", "cos(t)", "t sin(t)", "1", "t", "sin(2t)", "t cos(2t)"]
            .iter()
            .chain(&["sin(0.5 t)", "cos(3t)", "t sin(0.02*t)", "cos(0.7 t)", "sin(0.7 t)"])
            .chain(&[
                "sin(0.1t)",
                "sin(0.2t)",
                "sin(0.3t)",
                "sin(0.4t)",
                "cos(0.5t)",
                "t sin(0.6t)",
                "cos(0t)",
                "sin(-0 t)",
            ])
            .map(|s| Basis::parse(s).expect("parses"))
            .collect();
        // Past the frequencies evaluated at once too, and -0 apart from 0 (sin(-0 t) is -0).
        let bases = Bases::new(&list);
        assert!(bases.omegas.len() > AT_ONCE);
        let mut out = Vec::new();
        // Seeded times over a mission's range and far beyond, where sin and cos reduce their
        // argument differently.
        let mut rng = crate::rng::SplitMix64(7);
        for i in 0..20_000 {
            let t = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * if i % 2 == 0 { 200.0 } else { 1e6 };
            bases.eval_into(t, &mut out);
            assert_eq!(out.len(), list.len());
            for (b, v) in list.iter().zip(&out) {
                assert_eq!(v.to_bits(), b.eval(t).to_bits(), "{b} at t = {t}");
            }
        }
    }

    #[test]
    fn every_form_the_missions_use_parses_and_evaluates() {
        let t = 1.3_f64;
        let cases = [
            ("1", 1.0),
            ("t", t),
            ("sin(t)", t.sin()),
            ("t cos(t)", t * t.cos()),
            ("t*sin(t)", t * t.sin()),
            ("sin(2t)", (2.0 * t).sin()),
            ("t cos(2t)", t * (2.0 * t).cos()),
            ("sin(0.5 t)", (0.5 * t).sin()),
            ("sin(0.02*t)", (0.02 * t).sin()),
        ];
        for (s, v) in cases {
            let b = Basis::parse(s).unwrap_or_else(|e| panic!("{s}: {e}"));
            assert!((b.eval(t) - v).abs() < 1e-12, "{s}");
            let again = Basis::parse(&b.to_string()).expect("display round-trips");
            assert_eq!(again, b, "{s}");
        }
    }

    #[test]
    fn malformed_base_functions_are_rejected_with_the_text() {
        for s in ["tan(t)", "sin(2x)", "sin(abc t)", "", "2"] {
            let e = Basis::parse(s).expect_err(s);
            assert!(e.contains(&format!("{s:?}")), "{e}");
        }
    }
}
