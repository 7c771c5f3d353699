//! Results as CSV: `time`, then `<component>.<variable>` columns, written as the run goes.

use crate::error::{Error, Result};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// How often buffered rows reach the file, so that an interrupted run keeps all but the
/// last fraction of a second without a system call per row.
const FLUSH_EVERY: Duration = Duration::from_millis(250);

/// Writes rows of numbers with full f64 round-trip precision: whole numbers below 2^53 as
/// integers (Booleans as 0/1), other finite values as the shortest representation that
/// parses back to the same bits (ryu: `0.03`, `1e-7`), and `NaN`, `inf`, `-inf`.
pub struct CsvRecorder {
    path: PathBuf,
    writer: BufWriter<File>,
    columns: usize,
    last_flush: Instant,
    line: String,
}

impl CsvRecorder {
    /// Creates the file (and its folder) and writes the header `time,<columns...>`.
    pub fn create(path: impl AsRef<Path>, columns: &[String]) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let file = File::create(&path).map_err(|e| Error::io(&path, e))?;
        let mut recorder = CsvRecorder {
            path,
            writer: BufWriter::with_capacity(1 << 16, file),
            columns: columns.len(),
            last_flush: Instant::now(),
            line: String::new(),
        };
        let header = std::iter::once("time")
            .chain(columns.iter().map(String::as_str))
            .map(quote)
            .collect::<Vec<_>>()
            .join(",");
        recorder.write_line(&header)?;
        Ok(recorder)
    }

    fn write_line(&mut self, line: &str) -> Result<()> {
        self.writer
            .write_all(line.as_bytes())
            .and_then(|()| self.writer.write_all(b"\n"))
            .map_err(|e| Error::io(&self.path, e))
    }

    /// Appends one row.
    pub fn row(&mut self, time: f64, values: &[f64]) -> Result<()> {
        debug_assert_eq!(values.len(), self.columns);
        let mut line = std::mem::take(&mut self.line);
        line.clear();
        let mut digits = ryu::Buffer::new();
        push_number(&mut line, &mut digits, time);
        for v in values {
            line.push(',');
            push_number(&mut line, &mut digits, *v);
        }
        let result = self.write_line(&line);
        self.line = line;
        result?;
        if self.last_flush.elapsed() >= FLUSH_EVERY {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes everything buffered to the file.
    pub fn flush(&mut self) -> Result<()> {
        self.last_flush = Instant::now();
        self.writer.flush().map_err(|e| Error::io(&self.path, e))
    }
}

impl Drop for CsvRecorder {
    fn drop(&mut self) {
        let _ = self.writer.flush();
    }
}

/// Appends `v` as [`CsvRecorder`] writes it.
fn push_number(line: &mut String, digits: &mut ryu::Buffer, v: f64) {
    use std::fmt::Write as _;
    const EXACT_INTEGERS: f64 = 9_007_199_254_740_992.0; // 2^53
    if v.fract() == 0.0 && v.abs() < EXACT_INTEGERS {
        // -0.0 stays "-0", as it parses back.
        if v == 0.0 && v.is_sign_negative() {
            line.push_str("-0");
        } else {
            let _ = write!(line, "{}", v as i64);
        }
    } else if v.is_finite() {
        line.push_str(digits.format_finite(v));
    } else {
        let _ = write!(line, "{v}");
    }
}

fn quote(name: &str) -> String {
    if name.contains([',', '"', '\n']) {
        format!("\"{}\"", name.replace('"', "\"\""))
    } else {
        name.to_string()
    }
}

/// A result CSV read back: column names and rows of numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    pub columns: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Reads a CSV of numbers with a header row.
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bad = |why: String| Error::Usage(format!("{}: {why}", path.display()));
        let mut reader = csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
        let columns = reader
            .headers()
            .map_err(|e| bad(e.to_string()))?
            .iter()
            .map(str::to_string)
            .collect();
        let mut rows = Vec::new();
        for (i, record) in reader.records().enumerate() {
            let record = record.map_err(|e| bad(e.to_string()))?;
            let row = record
                .iter()
                .map(|f| f.trim().parse::<f64>())
                .collect::<std::result::Result<Vec<f64>, _>>()
                .map_err(|_| bad(format!("row {} has a field that is not a number", i + 2)))?;
            rows.push(row);
        }
        Ok(Table { columns, rows })
    }

    /// The values of one column, or `None` if there is no such column.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let index = self.columns.iter().position(|c| c == name)?;
        Some(self.rows.iter().map(|r| r[index]).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_trip_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.csv");
        let values = [
            0.1 + 0.2,
            -1e-300,
            123456.789e10,
            1.0 / 3.0,
            -0.0,
            1.0,
            9_007_199_254_740_993.0,
            f64::MAX,
            f64::MIN_POSITIVE / 3.0,
        ];
        {
            let mut rec = CsvRecorder::create(
                &path,
                &(0..values.len())
                    .map(|i| format!("a.v{i}"))
                    .collect::<Vec<_>>(),
            )
            .unwrap();
            rec.row(0.03, &values).unwrap();
            rec.row(f64::NAN, &[f64::INFINITY; 9]).unwrap();
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines[1],
            "0.03,0.30000000000000004,-1e-300,1234567890000000,0.3333333333333333,-0,1,\
             9007199254740992.0,1.7976931348623157e308,7.41691286169067e-309"
        );
        assert_eq!(lines[2], format!("NaN{}", ",inf".repeat(9)));
        let table = Table::read(&path).unwrap();
        assert_eq!(table.columns[0], "time");
        for (read, written) in table.rows[0][1..].iter().zip(values) {
            assert_eq!(read.to_bits(), written.to_bits());
        }
    }
}
