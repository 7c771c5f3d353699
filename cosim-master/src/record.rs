//! Results as CSV: `time`, then `<component>.<variable>` columns, written as the run goes.

use crate::error::{Error, Result};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How often buffered rows reach the file, so that an interrupted run keeps all but the
/// last fraction of a second without a system call per row.
const FLUSH_EVERY: Duration = Duration::from_millis(250);

/// Rows handed to the writer thread at once.
const BATCH_ROWS: usize = 256;

/// Batches in flight to the writer thread: a writer that falls behind (a slow disk) holds
/// the run back rather than the memory growing.
const BATCHES_IN_FLIGHT: usize = 4;

/// What the recording thread is sent.
enum Message {
    /// Rows of `time` and the values, one after another.
    Rows(Vec<f64>),
    /// Write out what is buffered; answer with the outcome when asked.
    Flush(Option<mpsc::Sender<std::io::Result<()>>>),
}

/// Writes rows of numbers with full f64 round-trip precision: whole numbers below 2^53 as
/// integers (Booleans as 0/1), other finite values as the shortest representation that
/// parses back to the same bits (ryu: `0.03`, `1e-7`), and `NaN`, `inf`, `-inf`.
///
/// The rows are formatted and written on a thread of their own, so that a run steps
/// while its previous rows are written; [`CsvRecorder::flush`] (and dropping the recorder)
/// waits until everything handed over is in the file.
pub struct CsvRecorder {
    path: PathBuf,
    columns: usize,
    batch: Vec<f64>,
    last_flush: Instant,
    to_writer: Option<mpsc::SyncSender<Message>>,
    spare: mpsc::Receiver<Vec<f64>>,
    writer: Option<JoinHandle<std::io::Result<()>>>,
    /// Why the writer stopped, once it has: every later call reports it.
    failure: Option<(std::io::ErrorKind, String)>,
}

impl CsvRecorder {
    /// Creates the file (and its folder) and writes the header `time,<columns...>`.
    pub fn create(path: impl AsRef<Path>, columns: &[String]) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let file = File::create(&path).map_err(|e| Error::io(&path, e))?;
        let mut file = BufWriter::with_capacity(1 << 16, file);
        let header = std::iter::once("time")
            .chain(columns.iter().map(String::as_str))
            .map(quote)
            .collect::<Vec<_>>()
            .join(",");
        writeln!(file, "{header}").map_err(|e| Error::io(&path, e))?;
        let (to_writer, from_recorder) = mpsc::sync_channel(BATCHES_IN_FLIGHT);
        let (to_recorder, spare) = mpsc::channel();
        let width = columns.len() + 1;
        let writer = std::thread::Builder::new()
            .name("csv-recorder".into())
            .spawn(move || write_rows(file, width, from_recorder, to_recorder))
            .map_err(|e| Error::io(&path, e))?;
        Ok(CsvRecorder {
            path,
            columns: columns.len(),
            batch: Vec::with_capacity(BATCH_ROWS * width),
            last_flush: Instant::now(),
            to_writer: Some(to_writer),
            spare,
            writer: Some(writer),
            failure: None,
        })
    }

    /// Appends one row.
    pub fn row(&mut self, time: f64, values: &[f64]) -> Result<()> {
        debug_assert_eq!(values.len(), self.columns);
        self.batch.push(time);
        self.batch.extend_from_slice(values);
        if self.batch.len() >= BATCH_ROWS * (self.columns + 1) {
            self.hand_over()?;
        }
        if self.last_flush.elapsed() >= FLUSH_EVERY {
            self.hand_over()?;
            self.last_flush = Instant::now();
            self.send(Message::Flush(None))?;
        }
        Ok(())
    }

    /// Writes everything handed over to the file, and waits until it is there.
    pub fn flush(&mut self) -> Result<()> {
        self.hand_over()?;
        self.last_flush = Instant::now();
        let (answer, outcome) = mpsc::channel();
        self.send(Message::Flush(Some(answer)))?;
        match outcome.recv() {
            Ok(result) => result.map_err(|e| Error::io(&self.path, e)),
            Err(_) => Err(self.writer_error()),
        }
    }

    /// Sends the rows so far to the writer, with a spare buffer (one it returned) for the
    /// next ones.
    fn hand_over(&mut self) -> Result<()> {
        if self.batch.is_empty() {
            return Ok(());
        }
        let mut next = self.spare.try_recv().unwrap_or_default();
        next.clear();
        let rows = std::mem::replace(&mut self.batch, next);
        self.send(Message::Rows(rows))
    }

    fn send(&mut self, message: Message) -> Result<()> {
        let sent = self.to_writer.as_ref().map(|to| to.send(message));
        match sent {
            Some(Ok(())) => Ok(()),
            _ => Err(self.writer_error()),
        }
    }

    /// Why the writer stopped (it ends only on a write error, or a panic), the same on
    /// every call.
    fn writer_error(&mut self) -> Error {
        self.to_writer = None;
        let writer = self.writer.take();
        let (kind, text) = self
            .failure
            .get_or_insert_with(|| match writer.map(JoinHandle::join) {
                Some(Ok(Err(e))) => (e.kind(), e.to_string()),
                _ => (std::io::ErrorKind::Other, "the CSV writer stopped".into()),
            });
        Error::io(&self.path, std::io::Error::new(*kind, text.clone()))
    }
}

impl Drop for CsvRecorder {
    fn drop(&mut self) {
        let _ = self.hand_over();
        // Closing the channel ends the writer once it has written everything.
        self.to_writer = None;
        if let Some(writer) = self.writer.take() {
            let _ = writer.join();
        }
    }
}

/// The writer thread: formats the rows it is sent (each `width` numbers), returns their
/// buffers, flushes when asked; ends when the recorder is dropped, or at the first error.
fn write_rows(
    mut file: BufWriter<File>,
    width: usize,
    rows: mpsc::Receiver<Message>,
    spare: mpsc::Sender<Vec<f64>>,
) -> std::io::Result<()> {
    let mut line = String::new();
    let mut digits = ryu::Buffer::new();
    for message in rows {
        match message {
            Message::Rows(batch) => {
                for row in batch.chunks(width) {
                    line.clear();
                    for (i, v) in row.iter().enumerate() {
                        if i > 0 {
                            line.push(',');
                        }
                        push_number(&mut line, &mut digits, *v);
                    }
                    line.push('\n');
                    file.write_all(line.as_bytes())?;
                }
                let _ = spare.send(batch);
            }
            Message::Flush(answer) => {
                let result = file.flush();
                let failed = result
                    .as_ref()
                    .err()
                    .map(|e| std::io::Error::new(e.kind(), e.to_string()));
                if let Some(answer) = answer {
                    let _ = answer.send(result);
                }
                if let Some(e) = failed {
                    return Err(e);
                }
            }
        }
    }
    file.flush()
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

    /// The rows are written on another thread: a write that fails there (a full disk) is
    /// still the caller's error, at the latest when it flushes.
    #[test]
    fn a_failed_write_is_an_error_of_the_run() {
        let mut rec = CsvRecorder::create("/dev/full", &["a.x".into()]).unwrap();
        let mut failed = false;
        for k in 0..100_000 {
            if rec.row(k as f64, &[1.5]).is_err() {
                failed = true;
                break;
            }
        }
        let flushed = rec.flush();
        assert!(failed || flushed.is_err(), "a full disk went unnoticed");
        // Every later call reports the cause (ENOSPC), not only the first.
        for _ in 0..2 {
            let e = rec.flush().unwrap_err().to_string();
            assert!(e.contains("/dev/full") && e.contains("space"), "{e}");
        }
    }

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
