//! Input signals for open-loop runs: constants, steps, sines and CSV tables.

use crate::error::{Error, Result};
use std::path::Path;

/// A signal `u(t)`, sampled at each communication point and held over the step.
#[derive(Debug, Clone, PartialEq)]
pub enum Signal {
    Constant(f64),
    /// `before` until `time`, `after` from `time` on.
    Step {
        time: f64,
        before: f64,
        after: f64,
    },
    /// `offset + amplitude sin(2π frequency t + phase)`.
    Sine {
        amplitude: f64,
        frequency: f64,
        offset: f64,
        phase: f64,
    },
    /// Linear interpolation between `(time, value)` rows, held beyond the ends.
    Table {
        times: Vec<f64>,
        values: Vec<f64>,
    },
}

/// The syntax of `--input`, for error messages and `--help`.
pub const SIGNAL_SYNTAX: &str = "const:V | step:T:BEFORE:AFTER | sine:AMPLITUDE:FREQUENCY_HZ[:OFFSET[:PHASE]] | csv:FILE (columns time,value)";

impl Signal {
    /// Parses `const:0.1`, `step:2:0:0.1`, `sine:0.05:0.2`, `csv:u.csv`.
    pub fn parse(text: &str) -> Result<Self> {
        let bad = |why: &str| {
            Error::Usage(format!(
                "input signal \"{text}\": {why}; expected {SIGNAL_SYNTAX}"
            ))
        };
        let (kind, rest) = text.split_once(':').ok_or_else(|| bad("no kind"))?;
        if kind == "csv" {
            return Self::from_csv(Path::new(rest));
        }
        let numbers = rest
            .split(':')
            .map(|n| n.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
            .collect::<Option<Vec<f64>>>()
            .ok_or_else(|| bad("not a finite number"))?;
        match (kind, numbers.as_slice()) {
            ("const", [v]) => Ok(Signal::Constant(*v)),
            ("step", [time, before, after]) => Ok(Signal::Step {
                time: *time,
                before: *before,
                after: *after,
            }),
            ("sine", [amplitude, frequency, rest @ ..]) if rest.len() <= 2 => Ok(Signal::Sine {
                amplitude: *amplitude,
                frequency: *frequency,
                offset: rest.first().copied().unwrap_or(0.0),
                phase: rest.get(1).copied().unwrap_or(0.0),
            }),
            _ => Err(bad("unknown kind or wrong number of values")),
        }
    }

    /// Reads a table from a CSV file with a header; column 1 is time, column 2 the value.
    pub fn from_csv(path: &Path) -> Result<Self> {
        let bad = |why: String| Error::Usage(format!("input table {}: {why}", path.display()));
        let mut reader = csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
        let (mut times, mut values) = (Vec::new(), Vec::new());
        for (row, record) in reader.records().enumerate() {
            let record = record.map_err(|e| bad(e.to_string()))?;
            let field = |i: usize| {
                record
                    .get(i)
                    .and_then(|f| f.trim().parse::<f64>().ok())
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| {
                        bad(format!(
                            "row {}: column {} is not a finite number",
                            row + 2,
                            i + 1
                        ))
                    })
            };
            let t = field(0)?;
            if times.last().is_some_and(|last| t < *last) {
                return Err(bad(format!("row {}: time {t} goes backwards", row + 2)));
            }
            times.push(t);
            values.push(field(1)?);
        }
        if times.is_empty() {
            return Err(bad("no rows".into()));
        }
        Ok(Signal::Table { times, values })
    }

    /// The value at time `t`.
    pub fn value_at(&self, t: f64) -> f64 {
        match self {
            Signal::Constant(v) => *v,
            Signal::Step {
                time,
                before,
                after,
            } => {
                if t >= *time - 1e-9 {
                    *after
                } else {
                    *before
                }
            }
            Signal::Sine {
                amplitude,
                frequency,
                offset,
                phase,
            } => offset + amplitude * (std::f64::consts::TAU * frequency * t + phase).sin(),
            Signal::Table { times, values } => {
                let i = times.partition_point(|x| *x <= t);
                if i == 0 {
                    values[0]
                } else if i == times.len() {
                    values[i - 1]
                } else {
                    let (t0, t1) = (times[i - 1], times[i]);
                    let (v0, v1) = (values[i - 1], values[i]);
                    if t == t0 {
                        v0
                    } else {
                        v0 + (v1 - v0) * (t - t0) / (t1 - t0)
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_each_kind() {
        assert_eq!(Signal::parse("const:0.1").unwrap(), Signal::Constant(0.1));
        assert_eq!(
            Signal::parse("step:2:0:0.1").unwrap(),
            Signal::Step {
                time: 2.0,
                before: 0.0,
                after: 0.1
            }
        );
        let sine = Signal::parse("sine:0.05:0.25").unwrap();
        assert!((sine.value_at(1.0) - 0.05).abs() < 1e-15);
        assert!(Signal::parse("sine:x:1").is_err());
        assert!(Signal::parse("ramp:1").is_err());
        assert!(Signal::parse("const:nan").is_err());
    }

    #[test]
    fn tables_interpolate_linearly_and_hold_at_the_ends() {
        let table = Signal::Table {
            times: vec![0.0, 1.0, 3.0],
            values: vec![0.0, 1.0, 0.0],
        };
        assert_eq!(table.value_at(-1.0), 0.0);
        assert_eq!(table.value_at(0.5), 0.5);
        assert_eq!(table.value_at(2.0), 0.5);
        assert_eq!(table.value_at(1.0), 1.0);
        assert_eq!(table.value_at(9.0), 0.0);
    }
}
