//! `harness sweep`: one system over a grid of parameters and many seeds, in parallel.
//!
//! Every run is independent: its own FMU instances (one loaded copy of each FMU serves all
//! threads; the FMUs keep no global state) and its own seed; it writes no file: the columns
//! the metrics read stay in memory and [`crate::metrics`] evaluates them. A run that fails is a row that says
//! why, not the end of the sweep. Because a run depends only on its parameters and seed, a
//! sweep too large for one machine is split by seed range (`--seeds 1..500` on one
//! machine, `--seeds 501..1000` on the next, ...) and the summary files concatenated.

use crate::metrics::{self, EvaluateOptions, Metrics};
use cosim_master::error::{Error, Result};
use cosim_master::master::{Outcome, ParamOverride, RunOptions, Simulation};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// One parameter swept over a list of values.
#[derive(Debug, Clone, PartialEq)]
pub struct Axis {
    /// `component.variable`.
    pub target: String,
    /// The values, as text.
    pub values: Vec<String>,
}

impl Axis {
    /// Parses `controller.k_p=10,12,16`.
    pub fn parse(text: &str) -> Result<Self> {
        let (target, values) = text.split_once('=').ok_or_else(|| {
            Error::Usage(format!(
                "--grid \"{text}\": expected component.variable=v1,v2,..."
            ))
        })?;
        let values: Vec<String> = values
            .split(',')
            .map(|v| v.trim().to_string())
            .filter(|v| !v.is_empty())
            .collect();
        if values.is_empty() || !target.contains('.') {
            return Err(Error::Usage(format!(
                "--grid \"{text}\": expected component.variable=v1,v2,..."
            )));
        }
        Ok(Axis {
            target: target.trim().to_string(),
            values,
        })
    }
}

/// Parses a seed range `A..B` (inclusive) or a single seed.
pub fn parse_seeds(text: &str) -> Result<Vec<i64>> {
    let bad = || {
        Error::Usage(format!(
            "--seeds \"{text}\": expected FIRST..LAST (inclusive) or one seed"
        ))
    };
    let range = match text.split_once("..") {
        Some((a, b)) => (
            a.trim().parse::<i64>().map_err(|_| bad())?,
            b.trim().parse::<i64>().map_err(|_| bad())?,
        ),
        None => {
            let s = text.trim().parse::<i64>().map_err(|_| bad())?;
            (s, s)
        }
    };
    if range.1 < range.0 || range.0 < 0 || range.1 - range.0 > 10_000_000 {
        return Err(bad());
    }
    Ok((range.0..=range.1).collect())
}

/// What to sweep.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The grid; runs are its Cartesian product, times the seeds.
    pub axes: Vec<Axis>,
    /// The seeds.
    pub seeds: Vec<i64>,
    /// The parameter each seed goes to (default `plant.seed`).
    pub seed_parameter: String,
    /// Fixed overrides of every run.
    pub params: Vec<ParamOverride>,
    /// Stop time \[s\] (default: the system's).
    pub stop: Option<f64>,
    /// Threads (default: all cores).
    pub jobs: Option<usize>,
    /// Settling time of the metrics \[s\].
    pub settle: f64,
}

/// One run's summary.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// The grid values, in axis order.
    pub point: Vec<String>,
    /// The seed.
    pub seed: i64,
    /// `completed`, `crashed` or `failed`.
    pub outcome: &'static str,
    /// The metrics (None when the run failed).
    pub metrics: Option<Metrics>,
    /// Why the run failed or stopped.
    pub message: String,
}

/// Statistics of one grid point over its seeds.
#[derive(Debug, Clone)]
pub struct PointStats {
    /// The grid values.
    pub point: Vec<String>,
    /// Runs.
    pub runs: usize,
    /// Runs that crashed.
    pub crashed: usize,
    /// Runs that failed.
    pub failed: usize,
    /// Median RMS cross-track of the completed runs \[deg\].
    pub median_rms: f64,
    /// 95th percentile of the RMS cross-track \[deg\].
    pub p95_rms: f64,
    /// Median of the max cross-track \[deg\].
    pub median_max: f64,
}

fn quantile(values: &mut [f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    // Nearest rank: the smallest value with at least q of the sample at or below it.
    let rank = ((q * values.len() as f64).ceil() as usize).clamp(1, values.len());
    values[rank - 1]
}

/// Runs the sweep; the summaries come back in run order (grid point, then seed).
pub fn sweep(system: &Path, options: &SweepOptions) -> Result<(Vec<RunSummary>, Vec<PointStats>)> {
    let simulation = Simulation::load(cosim_master::SystemDef::load(system)?)?;
    let mut points: Vec<Vec<String>> = vec![Vec::new()];
    for axis in &options.axes {
        points = points
            .into_iter()
            .flat_map(|p| {
                axis.values
                    .iter()
                    .map(move |v| [p.clone(), vec![v.clone()]].concat())
            })
            .collect();
    }
    let runs: Vec<(Vec<String>, i64)> = points
        .iter()
        .flat_map(|p| options.seeds.iter().map(move |s| (p.clone(), *s)))
        .collect();
    let paths = metrics::PathCache::default();
    let one = |point: &[String], seed: i64| -> RunSummary {
        let mut params = options.params.clone();
        for (axis, value) in options.axes.iter().zip(point) {
            params.push(
                ParamOverride::parse(&format!("{}={value}", axis.target)).expect("parsed axis"),
            );
        }
        let seed_override = ParamOverride::parse(&format!("{}={seed}", options.seed_parameter));
        let summary = |outcome, metrics, message: String| RunSummary {
            point: point.to_vec(),
            seed,
            outcome,
            metrics,
            message,
        };
        let seed_override = match seed_override {
            Ok(p) => p,
            Err(e) => return summary("failed", None, e.to_string()),
        };
        params.push(seed_override);
        let evaluate = EvaluateOptions {
            settle: options.settle,
            ..EvaluateOptions::default()
        };
        // Only the metrics' columns are kept, in memory: a run writes no file.
        let mut run_options = RunOptions::in_memory();
        run_options.stop = options.stop;
        run_options.params = params.clone();
        run_options.keep = evaluate.columns();
        let result = simulation.run(&run_options).and_then(|report| {
            let path = paths.path_of(&simulation, &params).ok_or_else(|| {
                Error::Usage(
                    "the system has no kite_controller component to take the path from".into(),
                )
            })??;
            let metrics = metrics::evaluate(&report.kept, &path, &evaluate);
            Ok((report, metrics))
        });
        match result {
            Ok((report, metrics)) => {
                let (outcome, message) = match &report.outcome {
                    Outcome::Completed => ("completed", String::new()),
                    Outcome::Discarded { reason, .. } => ("crashed", reason.clone()),
                    Outcome::Failed { component, error } => {
                        ("failed", format!("{component}: {error}"))
                    }
                    Outcome::Interrupted { time } => {
                        ("failed", format!("interrupted after t = {time} s"))
                    }
                };
                match metrics {
                    Ok(m) => summary(
                        if m.crashed { "crashed" } else { outcome },
                        Some(m),
                        message,
                    ),
                    Err(e) => summary(outcome, None, format!("{message} {e}").trim().to_string()),
                }
            }
            Err(e) => summary("failed", None, e.to_string()),
        }
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.jobs.unwrap_or(0))
        .build()
        .map_err(|e| Error::Usage(format!("cannot start the worker threads: {e}")))?;
    let summaries: Vec<RunSummary> = pool.install(|| {
        runs.par_iter()
            .map(|(point, seed)| one(point, *seed))
            .collect()
    });
    let stats = points
        .iter()
        .map(|point| {
            let of_point: Vec<&RunSummary> =
                summaries.iter().filter(|s| &s.point == point).collect();
            let mut rms: Vec<f64> = of_point
                .iter()
                .filter(|s| s.outcome == "completed")
                .filter_map(|s| s.metrics.as_ref().map(|m| m.rms_deg))
                .collect();
            let mut max: Vec<f64> = of_point
                .iter()
                .filter(|s| s.outcome == "completed")
                .filter_map(|s| s.metrics.as_ref().map(|m| m.max_deg))
                .collect();
            PointStats {
                point: point.clone(),
                runs: of_point.len(),
                crashed: of_point.iter().filter(|s| s.outcome == "crashed").count(),
                failed: of_point.iter().filter(|s| s.outcome == "failed").count(),
                median_rms: quantile(&mut rms, 0.5),
                p95_rms: quantile(&mut rms, 0.95),
                median_max: quantile(&mut max, 0.5),
            }
        })
        .collect();
    Ok((summaries, stats))
}

fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\"").replace('\n', " "))
    } else {
        text.to_string()
    }
}

/// The summary CSV: one row per run.
pub fn summary_csv(axes: &[Axis], summaries: &[RunSummary]) -> String {
    let mut out = String::new();
    let names: Vec<String> = axes.iter().map(|a| csv_field(&a.target)).collect();
    let _ = writeln!(
        out,
        "{}seed,outcome,rms_deg,mean_deg,max_deg,laps,min_elevation_deg,saturated_fraction,end_time,message",
        names.iter().map(|n| format!("{n},")).collect::<String>()
    );
    for s in summaries {
        let values: String = s
            .point
            .iter()
            .map(|v| format!("{},", csv_field(v)))
            .collect();
        let m = s.metrics.as_ref();
        let number = |f: fn(&Metrics) -> f64| m.map_or(String::new(), |m| format!("{}", f(m)));
        let _ = writeln!(
            out,
            "{values}{},{},{},{},{},{},{},{},{},{}",
            s.seed,
            s.outcome,
            number(|m| m.rms_deg),
            number(|m| m.mean_deg),
            number(|m| m.max_deg),
            m.map_or(String::new(), |m| m.laps.to_string()),
            number(|m| m.min_elevation_deg),
            m.and_then(|m| m.saturated_fraction)
                .map_or(String::new(), |x| x.to_string()),
            number(|m| m.end_time),
            csv_field(&s.message)
        );
    }
    out
}

/// The statistics table, for the terminal.
pub fn stats_table(axes: &[Axis], stats: &[PointStats]) -> String {
    let mut out = String::new();
    let header: String = axes.iter().map(|a| format!("{} | ", a.target)).collect();
    let _ = writeln!(out, "| {header}runs | crashed | failed | median RMS [deg] | 95th pct RMS [deg] | median max [deg] |");
    for s in stats {
        let values: String = s.point.iter().map(|v| format!("{v} | ")).collect();
        let _ = writeln!(
            out,
            "| {values}{} | {} ({:.0}%) | {} | {:.3} | {:.3} | {:.3} |",
            s.runs,
            s.crashed,
            100.0 * s.crashed as f64 / s.runs.max(1) as f64,
            s.failed,
            s.median_rms,
            s.p95_rms,
            s.median_max
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_nearest_rank() {
        let mut v: Vec<f64> = (1..=20).map(f64::from).collect();
        assert_eq!(quantile(&mut v, 0.5), 10.0);
        assert_eq!(quantile(&mut v, 0.95), 19.0);
        assert!(quantile(&mut [], 0.5).is_nan());
    }

    #[test]
    fn seeds_and_axes_parse() {
        assert_eq!(parse_seeds("3..5").unwrap(), vec![3, 4, 5]);
        assert_eq!(parse_seeds("7").unwrap(), vec![7]);
        assert!(parse_seeds("5..3").is_err());
        let axis = Axis::parse("controller.k_p=10, 12,16").unwrap();
        assert_eq!(axis.values, ["10", "12", "16"]);
        assert!(Axis::parse("k_p=1").is_err());
    }
}
