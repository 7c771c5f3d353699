//! `harness identify`: the delay and the gain of Eq. 17 from a result CSV, through
//! [`kite_core::identify`].
//!
//! The CSV needs a uniform time column and columns for u, θ, φ and either ψ̇ or ψ. Two
//! things about harness results decide how the columns are paired:
//!
//! - **When u was applied.** The harness records every output *after* the step that
//!   produced it, so in a closed-loop result the row at `t_k` holds the controller's
//!   `u` computed at `t_{k-1}`, the input the plant held over `[t_{k-1}, t_k)`
//!   ([`IdentifyOptions::u_recorded_after_step`], the default). An input table sampled at
//!   the communication points, or the plant's `u_delayed`, holds in row `k` the input
//!   applied from `t_k` on: set it to `false`. Getting this wrong shifts `N_d` by one.
//! - **ψ̇.** The plant's `psi_dot` is the rate with the input that acts from `t_k` on, the
//!   pairing [`kite_core::identify::TurnRate::Measured`] expects. Without that column (or
//!   with [`IdentifyOptions::psi_dot`] `None`), ψ̇ comes from finite differences of ψ
//!   over each interval. One exception: with `τ = 0` the plant's `psi_dot` at `t_k` is
//!   that of the step just finished (its outputs change only in `fmi2DoStep`), so this
//!   column gives `N_d = 1` where the differenced ψ gives 0.

use cosim_master::error::{Error, Result};
use cosim_master::record::Table;
use kite_core::identify::{self, Airspeed, Identification, Log, TurnRate};
use std::fmt;
use std::path::{Path, PathBuf};

/// Relative tolerance on the time step: every step must be within this of the mean.
pub const TIME_STEP_TOLERANCE: f64 = 1e-9;

/// What `harness identify` reads and fits. Every field maps to one flag; the defaults
/// ([`Default`]) match a harness closed-loop result (`harness/systems/closed_loop.ssd`).
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifyOptions {
    /// The time column \[s\]. Default `time`.
    pub time: String,
    /// The input column. Default `controller.u`. An open-loop plant result has no input
    /// column (only `plant.u_delayed`): add the applied input to the CSV and name it here.
    pub u: String,
    /// Whether row `k` of the `u` column holds the input applied over the step that *ends*
    /// at `t_k` (`[t_{k-1}, t_k)`), as the harness records a controller's output; `false`:
    /// the input applied from `t_k` on (`[t_k, t_{k+1})`), as in an input table sampled at
    /// the communication points or `plant.u_delayed`. Default `true`. With `true` the first
    /// row's `u` and the last row's states are not used.
    pub u_recorded_after_step: bool,
    /// θ \[rad\]. Default `plant.theta`.
    pub theta: String,
    /// φ \[rad\]. Default `plant.phi`.
    pub phi: String,
    /// ψ \[rad\] (may be wrapped), used when there is no ψ̇ column. Default `plant.psi`.
    pub psi: String,
    /// The measured ψ̇ [rad/s], the rate with the input acting from each row's time on.
    /// Used when the CSV has this column; otherwise (or with `None`) ψ̇ comes from finite
    /// differences of `psi` (the report says which). Default `Some("plant.psi_dot")`.
    pub psi_dot: Option<String>,
    /// The largest candidate delay `N_d'` \[samples\]: candidates are `0 ..= n_max`.
    /// Default 20 (0.6 s at Ts = 0.03 s).
    pub n_max: usize,
    /// The wind speed `w` [m/s] for the normalised gain `g = ḡ / w̄`, `w̄ = w E cos θ`.
    /// Default `None` (no normalised gain). Needs `glide_ratio` too.
    pub wind: Option<f64>,
    /// The glide ratio `E`, with `wind`. Default `None`.
    pub glide_ratio: Option<f64>,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        IdentifyOptions {
            time: "time".into(),
            u: "controller.u".into(),
            u_recorded_after_step: true,
            theta: "plant.theta".into(),
            phi: "plant.phi".into(),
            psi: "plant.psi".into(),
            psi_dot: Some("plant.psi_dot".into()),
            n_max: 20,
            wind: None,
            glide_ratio: None,
        }
    }
}

/// What `harness identify` found, with where it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifyReport {
    /// The CSV.
    pub path: PathBuf,
    /// Its data rows.
    pub rows: usize,
    /// The rows passed to the identification (after the notes' adjustments).
    pub rows_used: usize,
    /// The time step found \[s\].
    pub ts: f64,
    /// The input column, and whether it was shifted by one row.
    pub u_column: String,
    /// See [`IdentifyOptions::u_recorded_after_step`].
    pub u_recorded_after_step: bool,
    /// The ψ̇ column used, or `None` when ψ̇ came from differences of [`Self::psi_column`].
    pub psi_dot_column: Option<String>,
    /// The ψ column differenced (when `psi_dot_column` is `None`).
    pub psi_column: String,
    /// Adjustments made to the rows, one sentence each.
    pub notes: Vec<String>,
    /// The fit, Eq. 17.
    pub identification: Identification,
}

/// Reads a result CSV and identifies the delay and gain of Eq. 17 (see the module
/// documentation for the pairing of columns). Bad files, missing columns, a non-uniform
/// time step and logs that carry no information are [`Error::Usage`].
///
/// A final row that repeats the previous time (a run that ended with a discard, such as a
/// crash) and a final shorter step (a stop time that is not a whole number of steps) are
/// dropped, with a note.
pub fn identify_csv(path: &Path, options: &IdentifyOptions) -> Result<IdentifyReport> {
    let table = Table::read(path)?;
    let bad = |why: String| Error::Usage(format!("{}: {why}", path.display()));
    let column = |name: &str| {
        table.column(name).ok_or_else(|| {
            bad(format!(
                "no column \"{name}\" (columns: {})",
                table.columns.join(", ")
            ))
        })
    };
    let airspeed = match (options.wind, options.glide_ratio) {
        (Some(w), Some(e)) => Some(Airspeed { w, e }),
        (None, None) => None,
        _ => {
            return Err(Error::Usage(
                "the normalised gain needs both the wind w and the glide ratio E".into(),
            ))
        }
    };

    let time = column(&options.time)?;
    let rows = time.len();
    let mut notes = Vec::new();
    let mut used = rows;
    if used < 3 {
        return Err(bad(format!("{rows} rows are too few to identify anything")));
    }
    if let Some(t) = time.iter().find(|t| !t.is_finite()) {
        return Err(bad(format!("time {t} is not finite")));
    }
    if time[used - 1] == time[used - 2] {
        used -= 1;
        notes.push(format!(
            "dropped the last row, which repeats the time {} (a run that ended with a \
             discard)",
            time[used]
        ));
    }
    let first_step = time[1] - time[0];
    let last_step = time[used - 1] - time[used - 2];
    if used > 3
        && last_step > 0.0
        && last_step < first_step * (1.0 - TIME_STEP_TOLERANCE)
        && (time[used - 2] - time[used - 3] - first_step).abs() <= TIME_STEP_TOLERANCE * first_step
    {
        used -= 1;
        notes.push(format!(
            "dropped the last row, whose step {last_step} s is shorter than the others (a \
             stop time that is not a whole number of steps)"
        ));
    }
    let ts = (time[used - 1] - time[0]) / (used - 1) as f64;
    if !(ts.is_finite() && ts > 0.0) {
        return Err(bad(format!("time does not increase (mean step {ts} s)")));
    }
    for k in 1..used {
        let step = time[k] - time[k - 1];
        if (step - ts).abs() > TIME_STEP_TOLERANCE * ts {
            return Err(bad(format!(
                "the time step is not uniform: {step} s from t = {} to t = {} (CSV line {}), \
                 mean {ts} s",
                time[k - 1],
                time[k],
                k + 2
            )));
        }
    }

    let mut u = column(&options.u)?;
    let mut theta = column(&options.theta)?;
    let mut phi = column(&options.phi)?;
    let psi_dot_column = options
        .psi_dot
        .as_ref()
        .filter(|name| table.columns.iter().any(|c| c == *name))
        .cloned();
    if let (Some(name), None) = (&options.psi_dot, &psi_dot_column) {
        notes.push(format!(
            "no column \"{name}\": psi_dot by finite differences of \"{}\"",
            options.psi
        ));
    }
    let mut heading = match &psi_dot_column {
        Some(name) => column(name)?,
        None => column(&options.psi)?,
    };
    for signal in [&mut u, &mut theta, &mut phi, &mut heading] {
        signal.truncate(used);
    }
    if options.u_recorded_after_step {
        // Row k + 1 holds the input applied over [t_k, t_{k+1}).
        u.remove(0);
        for signal in [&mut theta, &mut phi, &mut heading] {
            signal.pop();
        }
        used -= 1;
    }
    let log = Log {
        ts,
        u: &u,
        theta: &theta,
        phi: &phi,
        turn_rate: match psi_dot_column {
            Some(_) => TurnRate::Measured(&heading),
            None => TurnRate::Heading(&heading),
        },
    };
    let identification = identify::identify(
        &log,
        &identify::Options {
            n_max: options.n_max,
            airspeed,
        },
    )
    .map_err(|e| bad(e.to_string()))?;
    Ok(IdentifyReport {
        path: path.to_path_buf(),
        rows,
        rows_used: used,
        ts,
        u_column: options.u.clone(),
        u_recorded_after_step: options.u_recorded_after_step,
        psi_dot_column,
        psi_column: options.psi.clone(),
        notes,
        identification,
    })
}

impl fmt::Display for IdentifyReport {
    /// The source, then one line per quantity and a table of the L1 residual per candidate.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "file              {}", self.path.display())?;
        writeln!(
            f,
            "rows              {} of {} (Ts = {} s)",
            self.rows_used, self.rows, self.ts
        )?;
        writeln!(
            f,
            "input             {} ({})",
            self.u_column,
            if self.u_recorded_after_step {
                "recorded after the step it drove: shifted by one row"
            } else {
                "applied from each row's time on"
            }
        )?;
        match &self.psi_dot_column {
            Some(c) => writeln!(f, "turn rate         {c} (measured)")?,
            None => writeln!(
                f,
                "turn rate         finite differences of {}",
                self.psi_column
            )?,
        }
        for note in &self.notes {
            writeln!(f, "note              {note}")?;
        }
        write!(f, "{}", self.identification)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// A closed-loop-like CSV: `controller.u` one row late, Eq. 5 in `plant.psi_dot`.
    fn write_log(path: &Path, rows: usize, n_d: usize, extra: &str) {
        let mut file = std::fs::File::create(path).unwrap();
        writeln!(
            file,
            "time,controller.u,plant.theta,plant.phi,plant.psi,plant.psi_dot"
        )
        .unwrap();
        // Not periodic: a quadratic residue sequence modulo a prime larger than the log.
        let applied = |k: usize| 0.03 * ((k * k % 211) as f64 / 105.0 - 1.0);
        for k in 0..rows {
            let recorded = if k == 0 { 0.0 } else { applied(k - 1) };
            let psi_dot = if k >= n_d {
                9.0 * applied(k - n_d)
            } else {
                0.0
            };
            writeln!(file, "{},{recorded},0.5,0,0,{psi_dot}", k as f64 * 0.03).unwrap();
        }
        write!(file, "{extra}").unwrap();
    }

    #[test]
    fn closed_loop_columns_are_paired_with_the_applied_input() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.csv");
        write_log(&path, 200, 6, "");
        let report = identify_csv(&path, &IdentifyOptions::default()).unwrap();
        println!("{report}");
        assert_eq!(report.identification.n_d, 6);
        assert!((report.identification.g_bar - 9.0).abs() < 1e-9);
        assert_eq!(report.rows, 200);
        assert_eq!(report.rows_used, 199);
        assert!((report.ts - 0.03).abs() < 1e-15);
        // Read as applied from each row on, the same column is one sample late.
        let options = IdentifyOptions {
            u_recorded_after_step: false,
            ..IdentifyOptions::default()
        };
        assert_eq!(identify_csv(&path, &options).unwrap().identification.n_d, 5);
    }

    #[test]
    fn a_discarded_last_row_is_dropped_and_bad_files_are_usage_errors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.csv");
        // A repeated last time, as after a discard.
        let last = format!("{},0.1,0.5,0,0,100\n", 99.0 * 0.03);
        write_log(&path, 100, 3, &last);
        let report = identify_csv(&path, &IdentifyOptions::default()).unwrap();
        assert_eq!(report.rows, 101);
        assert_eq!(report.rows_used, 99);
        assert_eq!(report.notes.len(), 1, "{:?}", report.notes);
        assert_eq!(report.identification.n_d, 3);

        let usage = |path: &Path, options: &IdentifyOptions| match identify_csv(path, options) {
            Err(Error::Usage(message)) => message,
            other => panic!("{other:?}"),
        };
        // A gap in time.
        write_log(&path, 100, 3, "3.5,0.1,0.5,0,0,1\n3.53,0.1,0.5,0,0,1\n");
        let message = usage(&path, &IdentifyOptions::default());
        assert!(message.contains("not uniform"), "{message}");
        // A missing column.
        write_log(&path, 100, 3, "");
        let options = IdentifyOptions {
            u: "plant.u".into(),
            ..IdentifyOptions::default()
        };
        let message = usage(&path, &options);
        assert!(message.contains("no column \"plant.u\""), "{message}");
        // Only one of w and E.
        let options = IdentifyOptions {
            wind: Some(7.0),
            ..IdentifyOptions::default()
        };
        usage(&path, &options);
        // A log without information (too few rows for the candidates).
        let options = IdentifyOptions {
            n_max: 95,
            ..IdentifyOptions::default()
        };
        let message = usage(&path, &options);
        assert!(message.contains("too few samples"), "{message}");
    }
}
