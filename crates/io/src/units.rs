//! A small unit table for plant files: `"4.23 mH"`, `"203 in-lb/rad"`, `"1.6125 in*lb*s^2"`.
//!
//! A unit is factors joined by `*`, `-`, `·` or spaces, each with an optional exponent
//! `^2`, `^-1`, `^1.5`; every factor after a `/` is in the denominator (`in-lb-s/rad`,
//! `rad/s^1.5`). Radians are a dimension of their own, so an angle is never taken for a
//! torque constant, and `Hz` is a cycle (2 pi rad) per second: `"100 Hz"` for a natural
//! frequency means 628.3 rad/s. `lb` is the pound-force of the thesis's 1 in-lb =
//! 0.112985 N m, so thesis numbers convert exactly as `sysid_core::gimbal::IN_LB` does.

use std::f64::consts::PI;
use sysid_core::gimbal::IN_LB;

/// Exponents of metre, kilogram, second, ampere, radian.
type Dims = [f64; 5];

/// (name, factor to SI, dimensions).
const ATOMS: &[(&str, f64, Dims)] = &[
    ("m", 1.0, [1.0, 0.0, 0.0, 0.0, 0.0]),
    ("mm", 1e-3, [1.0, 0.0, 0.0, 0.0, 0.0]),
    ("cm", 1e-2, [1.0, 0.0, 0.0, 0.0, 0.0]),
    ("in", 0.0254, [1.0, 0.0, 0.0, 0.0, 0.0]),
    ("ft", 0.3048, [1.0, 0.0, 0.0, 0.0, 0.0]),
    ("kg", 1.0, [0.0, 1.0, 0.0, 0.0, 0.0]),
    ("g", 1e-3, [0.0, 1.0, 0.0, 0.0, 0.0]),
    ("N", 1.0, [1.0, 1.0, -2.0, 0.0, 0.0]),
    ("mN", 1e-3, [1.0, 1.0, -2.0, 0.0, 0.0]),
    ("lb", IN_LB / 0.0254, [1.0, 1.0, -2.0, 0.0, 0.0]),
    ("lbf", IN_LB / 0.0254, [1.0, 1.0, -2.0, 0.0, 0.0]),
    ("oz", IN_LB / 0.0254 / 16.0, [1.0, 1.0, -2.0, 0.0, 0.0]),
    ("s", 1.0, [0.0, 0.0, 1.0, 0.0, 0.0]),
    ("ms", 1e-3, [0.0, 0.0, 1.0, 0.0, 0.0]),
    ("us", 1e-6, [0.0, 0.0, 1.0, 0.0, 0.0]),
    ("µs", 1e-6, [0.0, 0.0, 1.0, 0.0, 0.0]),
    ("min", 60.0, [0.0, 0.0, 1.0, 0.0, 0.0]),
    ("A", 1.0, [0.0, 0.0, 0.0, 1.0, 0.0]),
    ("mA", 1e-3, [0.0, 0.0, 0.0, 1.0, 0.0]),
    ("V", 1.0, [2.0, 1.0, -3.0, -1.0, 0.0]),
    ("mV", 1e-3, [2.0, 1.0, -3.0, -1.0, 0.0]),
    ("W", 1.0, [2.0, 1.0, -3.0, 0.0, 0.0]),
    ("ohm", 1.0, [2.0, 1.0, -3.0, -2.0, 0.0]),
    ("Ω", 1.0, [2.0, 1.0, -3.0, -2.0, 0.0]),
    ("kohm", 1e3, [2.0, 1.0, -3.0, -2.0, 0.0]),
    ("H", 1.0, [2.0, 1.0, -2.0, -2.0, 0.0]),
    ("mH", 1e-3, [2.0, 1.0, -2.0, -2.0, 0.0]),
    ("uH", 1e-6, [2.0, 1.0, -2.0, -2.0, 0.0]),
    ("rad", 1.0, [0.0, 0.0, 0.0, 0.0, 1.0]),
    ("mrad", 1e-3, [0.0, 0.0, 0.0, 0.0, 1.0]),
    ("urad", 1e-6, [0.0, 0.0, 0.0, 0.0, 1.0]),
    ("deg", PI / 180.0, [0.0, 0.0, 0.0, 0.0, 1.0]),
    ("rev", 2.0 * PI, [0.0, 0.0, 0.0, 0.0, 1.0]),
    ("Hz", 2.0 * PI, [0.0, 0.0, -1.0, 0.0, 1.0]),
    ("kHz", 2e3 * PI, [0.0, 0.0, -1.0, 0.0, 1.0]),
    ("rpm", PI / 30.0, [0.0, 0.0, -1.0, 0.0, 1.0]),
];

/// A parsed unit: its factor to coherent SI and its dimensions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Unit {
    factor: f64,
    dims: Dims,
}

impl Unit {
    /// Parses a unit expression; the empty string is dimensionless.
    pub fn parse(text: &str) -> Result<Unit, String> {
        let mut unit = Unit {
            factor: 1.0,
            dims: [0.0; 5],
        };
        let mut sign = 1.0;
        let chars: Vec<char> = text.chars().collect();
        let mut i = 0;
        while i < chars.len() {
            let c = chars[i];
            if matches!(c, '*' | '-' | '·' | ' ') {
                i += 1;
                continue;
            }
            if c == '/' {
                sign = -1.0;
                i += 1;
                continue;
            }
            let start = i;
            while i < chars.len() && (chars[i].is_alphabetic() || chars[i] == 'µ') {
                i += 1;
            }
            let name: String = chars[start..i].iter().collect();
            if name.is_empty() {
                return Err(format!("unexpected `{c}` in unit `{text}`"));
            }
            let Some(&(_, factor, dims)) = ATOMS.iter().find(|a| a.0 == name) else {
                let known: Vec<&str> = ATOMS.iter().map(|a| a.0).collect();
                return Err(format!(
                    "unknown unit `{name}` in `{text}`; known: {}",
                    known.join(", ")
                ));
            };
            let mut power = 1.0;
            if chars.get(i) == Some(&'^') {
                let from = i + 1;
                i = from;
                while i < chars.len()
                    && (chars[i].is_ascii_digit()
                        || chars[i] == '.'
                        || (i == from && chars[i] == '-'))
                {
                    i += 1;
                }
                let p: String = chars[from..i].iter().collect();
                power = p
                    .parse()
                    .map_err(|_| format!("bad exponent `^{p}` in unit `{text}`"))?;
            }
            let e = sign * power;
            unit.factor *= factor.powf(e);
            for (d, x) in unit.dims.iter_mut().zip(dims) {
                *d += e * x;
            }
        }
        Ok(unit)
    }

    /// The factor from `self` to `target`, if the dimensions agree.
    pub fn factor_to(&self, target: &Unit) -> Option<f64> {
        let same = self
            .dims
            .iter()
            .zip(target.dims)
            .all(|(a, b)| (a - b).abs() < 1e-9);
        // The ratio first, so that a value in the target unit itself comes back exactly.
        same.then(|| self.factor / target.factor)
    }
}

/// `"value unit"` in the unit `target` (which must parse).
pub(crate) fn convert(text: &str, target: &str) -> Result<f64, String> {
    let text = text.trim();
    let (num, unit) = text.split_once(char::is_whitespace).unwrap_or((text, ""));
    let value: f64 = num.parse().map_err(|_| {
        format!("`{text}` is not a number followed by a unit (such as \"4.23 mH\")")
    })?;
    if !value.is_finite() {
        return Err(format!("`{text}` is not finite"));
    }
    let from = Unit::parse(unit.trim())?;
    let to = Unit::parse(target)?;
    let k = from.factor_to(&to).ok_or_else(|| {
        let want = if target.is_empty() {
            "a plain number"
        } else {
            target
        };
        format!(
            "`{}` is not a unit of the right kind; expected {want} or an equivalent",
            unit.trim()
        )
    })?;
    Ok(if k == 1.0 { value } else { value * k })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_units_convert() {
        let close = |a: f64, b: f64| (a / b - 1.0).abs() < 1e-12;
        assert!(close(
            convert("1.6125 in*lb*s^2", "kg*m^2").unwrap(),
            1.6125 * IN_LB
        ));
        assert!(close(
            convert("203 in-lb/rad", "N*m/rad").unwrap(),
            203.0 * IN_LB
        ));
        assert!(close(
            convert("0.18747 in-lb-s/rad", "N*m*s/rad").unwrap(),
            0.18747 * IN_LB
        ));
        assert!(close(convert("4.23 mH", "H").unwrap(), 4.23e-3));
        assert!(close(convert("100 Hz", "rad/s").unwrap(), 200.0 * PI));
        assert!(close(convert("5 deg", "rad").unwrap(), 5.0 * PI / 180.0));
        assert!(close(convert("2500 Hz", "Hz").unwrap(), 2500.0));
        assert!(close(
            convert("1e-3 rad/s^1.5", "rad*s^-1.5").unwrap(),
            1e-3
        ));
        assert_eq!(convert("300 V/V", "").unwrap(), 300.0);
        assert!(convert("1 N*m", "V*s/rad").is_err());
        assert!(convert("1 furlong", "m").unwrap_err().contains("furlong"));
    }
}
