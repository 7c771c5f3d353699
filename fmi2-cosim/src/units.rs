//! Unit strings as FMI 2.0 declares them: `<Unit name="..."><BaseUnit .../></Unit>`.
//!
//! A unit is parsed, not looked up, so a model may use any unit built from the symbols
//! below: `kg.m2`, `rad/s2`, `kg/m3`, `1/m`. The grammar is Modelica's unit syntax in its
//! simple form: `1`, or terms joined by `.` (product), optionally followed by one `/` and
//! more terms; a term is a symbol with an optional integer exponent (`m2`, `s-1`).
//! FMI 2.0 (2.2.2): `BaseUnit_value = factor * Unit_value + offset`, exponents of
//! kg, m, s, A, K, mol, cd and rad; all zero (`<BaseUnit/>`) for a dimensionless unit.

/// The SI base units FMI 2.0 gives an exponent attribute, in the schema's order.
pub const BASE_NAMES: [&str; 8] = ["kg", "m", "s", "A", "K", "mol", "cd", "rad"];

/// The largest exponent a unit may reach (of any base unit): far beyond physics, far
/// from overflow.
pub const MAX_EXPONENT: i32 = 100;

/// A unit in SI base units: `base value = factor * value` (no unit here has an offset).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaseUnit {
    /// Exponents of [`BASE_NAMES`], in that order.
    pub exponents: [i32; 8],
    pub factor: f64,
}

impl BaseUnit {
    const ONE: BaseUnit = BaseUnit {
        exponents: [0; 8],
        factor: 1.0,
    };

    /// `self · other^power`; `None` where an exponent would pass [`MAX_EXPONENT`].
    fn times(self, other: BaseUnit, power: i32) -> Option<BaseUnit> {
        let mut exponents = self.exponents;
        for (e, o) in exponents.iter_mut().zip(other.exponents) {
            *e = o
                .checked_mul(power)
                .and_then(|p| e.checked_add(p))
                .filter(|x| x.abs() <= MAX_EXPONENT)?;
        }
        Some(BaseUnit {
            exponents,
            factor: self.factor * other.factor.powi(power),
        })
    }

    /// The attributes of `<BaseUnit>`: non-zero exponents and a factor other than 1
    /// (the schema's defaults are 0 and 1).
    pub fn attributes(&self) -> String {
        let mut out: String = BASE_NAMES
            .iter()
            .zip(self.exponents)
            .filter(|(_, e)| *e != 0)
            .map(|(name, e)| format!(r#" {name}="{e}""#))
            .collect();
        if self.factor != 1.0 {
            out.push_str(&format!(r#" factor="{}""#, self.factor));
        }
        out
    }
}

/// A symbol's value in base units: `[kg, m, s, A, K, mol, cd, rad]` and factor.
fn symbol(name: &str) -> Option<BaseUnit> {
    let (exponents, factor) = match name {
        "kg" => ([1, 0, 0, 0, 0, 0, 0, 0], 1.0),
        "m" => ([0, 1, 0, 0, 0, 0, 0, 0], 1.0),
        "s" => ([0, 0, 1, 0, 0, 0, 0, 0], 1.0),
        "A" => ([0, 0, 0, 1, 0, 0, 0, 0], 1.0),
        "K" => ([0, 0, 0, 0, 1, 0, 0, 0], 1.0),
        "mol" => ([0, 0, 0, 0, 0, 1, 0, 0], 1.0),
        "cd" => ([0, 0, 0, 0, 0, 0, 1, 0], 1.0),
        "rad" => ([0, 0, 0, 0, 0, 0, 0, 1], 1.0),
        // Derived SI units, by their definitions in base units.
        "Hz" => ([0, 0, -1, 0, 0, 0, 0, 0], 1.0),
        "N" => ([1, 1, -2, 0, 0, 0, 0, 0], 1.0),
        "Pa" => ([1, -1, -2, 0, 0, 0, 0, 0], 1.0),
        "J" => ([1, 2, -2, 0, 0, 0, 0, 0], 1.0),
        "W" => ([1, 2, -3, 0, 0, 0, 0, 0], 1.0),
        "C" => ([0, 0, 1, 1, 0, 0, 0, 0], 1.0),
        "V" => ([1, 2, -3, -1, 0, 0, 0, 0], 1.0),
        // Accepted non-SI units, with their factor to SI.
        "g" => ([1, 0, 0, 0, 0, 0, 0, 0], 1e-3),
        "min" => ([0, 0, 1, 0, 0, 0, 0, 0], 60.0),
        "h" => ([0, 0, 1, 0, 0, 0, 0, 0], 3600.0),
        "deg" => ([0, 0, 0, 0, 0, 0, 0, 1], std::f64::consts::PI / 180.0),
        _ => return None,
    };
    Some(BaseUnit { exponents, factor })
}

/// One term: a symbol and its optional integer exponent (`m2`, `s-1`, `kg`).
fn term(text: &str, unit: &str) -> Result<BaseUnit, String> {
    let split = text
        .find(|c: char| c == '-' || c.is_ascii_digit())
        .unwrap_or(text.len());
    let (name, power) = text.split_at(split);
    let power: i32 = if power.is_empty() {
        1
    } else {
        power
            .parse()
            .map_err(|_| format!("unit \"{unit}\": bad exponent in \"{text}\""))?
    };
    if power == 0 {
        return Err(format!("unit \"{unit}\": exponent 0 in \"{text}\""));
    }
    let base = symbol(name).ok_or_else(|| format!("unit \"{unit}\": unknown symbol \"{name}\""))?;
    BaseUnit::ONE
        .times(base, power)
        .ok_or_else(|| too_large(unit))
}

fn too_large(unit: &str) -> String {
    format!("unit \"{unit}\": an exponent beyond {MAX_EXPONENT}")
}

/// A product of terms, `kg.m2`; `1` alone is the dimensionless unit.
fn product(text: &str, unit: &str) -> Result<BaseUnit, String> {
    if text == "1" {
        return Ok(BaseUnit::ONE);
    }
    let mut out = BaseUnit::ONE;
    for t in text.split('.') {
        if t.is_empty() {
            return Err(format!("unit \"{unit}\": empty term"));
        }
        out = out
            .times(term(t, unit)?, 1)
            .ok_or_else(|| too_large(unit))?;
    }
    Ok(out)
}

/// Parses a unit string into SI base units.
pub fn parse(unit: &str) -> Result<BaseUnit, String> {
    match unit.split_once('/') {
        None => product(unit, unit),
        Some((numerator, denominator)) => {
            if denominator.contains('/') {
                return Err(format!("unit \"{unit}\": more than one '/'"));
            }
            if denominator == "1" {
                return Err(format!("unit \"{unit}\": division by 1"));
            }
            product(numerator, unit)?
                .times(product(denominator, unit)?, -1)
                .ok_or_else(|| too_large(unit))
        }
    }
}

/// The display units of a unit, as `(name, factor)` with `display = factor * value`:
/// every unit that is radians over something is also shown in degrees (`rad/s` as
/// `deg/s`), the way people read angles.
pub fn display_units(unit: &str) -> Vec<(String, f64)> {
    let degrees_per_radian = 180.0 / std::f64::consts::PI;
    match unit.strip_prefix("rad") {
        Some(rest) if rest.is_empty() || rest.starts_with('/') => {
            vec![(format!("deg{rest}"), degrees_per_radian)]
        }
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exponents `[kg, m, s, A, K, mol, cd, rad]`, worked out by hand.
    fn exponents(unit: &str) -> [i32; 8] {
        let base = parse(unit).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(base.factor, 1.0, "{unit}");
        base.exponents
    }

    #[test]
    fn units_parse_to_their_si_base_exponents() {
        let cases: [(&str, [i32; 8]); 17] = [
            ("1", [0, 0, 0, 0, 0, 0, 0, 0]),
            ("rad", [0, 0, 0, 0, 0, 0, 0, 1]),
            ("rad/s", [0, 0, -1, 0, 0, 0, 0, 1]),
            ("rad/s2", [0, 0, -2, 0, 0, 0, 0, 1]),
            ("rad2/s", [0, 0, -1, 0, 0, 0, 0, 2]),
            ("m", [0, 1, 0, 0, 0, 0, 0, 0]),
            ("m2", [0, 2, 0, 0, 0, 0, 0, 0]),
            ("kg/m3", [1, -3, 0, 0, 0, 0, 0, 0]),
            ("m/s2", [0, 1, -2, 0, 0, 0, 0, 0]),
            ("1/m", [0, -1, 0, 0, 0, 0, 0, 0]),
            ("s", [0, 0, 1, 0, 0, 0, 0, 0]),
            ("Hz", [0, 0, -1, 0, 0, 0, 0, 0]),
            ("kg", [1, 0, 0, 0, 0, 0, 0, 0]),
            // N = kg m / s2
            ("N", [1, 1, -2, 0, 0, 0, 0, 0]),
            ("rad/m", [0, -1, 0, 0, 0, 0, 0, 1]),
            ("kg.m2", [1, 2, 0, 0, 0, 0, 0, 0]),
            // N.m/rad = kg m2 s-2 rad-1; V = W/A = kg m2 s-3 A-1
            ("N.m/rad", [1, 2, -2, 0, 0, 0, 0, -1]),
        ];
        for (unit, expected) in cases {
            assert_eq!(exponents(unit), expected, "{unit}");
        }
        assert_eq!(exponents("V.A"), exponents("W"));
        assert_eq!(exponents("m.s-1"), exponents("m/s"));
        assert_eq!(exponents("Pa.m3"), exponents("J"));
    }

    #[test]
    fn non_si_units_carry_their_factor() {
        assert_eq!(parse("g").unwrap().factor, 0.001);
        assert_eq!(parse("min").unwrap().factor, 60.0);
        let deg = parse("deg/s").unwrap();
        assert_eq!(deg.exponents, [0, 0, -1, 0, 0, 0, 0, 1]);
        assert_eq!(deg.factor, 0.017453292519943295);
    }

    #[test]
    fn unknown_symbols_and_bad_syntax_are_errors() {
        for (unit, expected) in [
            ("furlong", "unknown symbol \"furlong\""),
            ("m/s/s", "more than one"),
            ("kg..m", "empty term"),
            ("", "empty term"),
            ("m/", "empty term"),
            ("m0", "exponent 0"),
            ("m2x", "bad exponent"),
            ("[m]", "unknown symbol"),
            ("m2147483647.m", "beyond 100"),
            ("m99999999999", "bad exponent"),
            ("m101", "beyond 100"),
            ("m60.m50", "beyond 100"),
            ("1/m-101", "beyond 100"),
        ] {
            let err = parse(unit).unwrap_err();
            assert!(err.contains(expected), "{unit}: {err}");
        }
    }

    #[test]
    fn base_unit_attributes_leave_out_the_defaults() {
        assert_eq!(parse("1").unwrap().attributes(), "");
        assert_eq!(parse("kg/m3").unwrap().attributes(), r#" kg="1" m="-3""#);
        assert_eq!(
            parse("g").unwrap().attributes(),
            r#" kg="1" factor="0.001""#
        );
    }

    #[test]
    fn radians_are_displayed_in_degrees() {
        // 180 / pi = 57.295779513082320876..., which f64 prints as below.
        let deg = vec![("deg".to_string(), 57.29577951308232)];
        assert_eq!(display_units("rad"), deg);
        assert_eq!(display_units("rad/s")[0].0, "deg/s");
        assert_eq!(display_units("rad/s2")[0].0, "deg/s2");
        assert_eq!(
            format!("{}", display_units("rad/s2")[0].1),
            "57.29577951308232"
        );
        assert!(display_units("m").is_empty());
        assert!(display_units("rad2/s").is_empty());
        assert!(display_units("1/rad").is_empty());
    }
}
