//! CSV outputs: numeric time series ([`SeriesTable`]) and event logs ([`EventLog`]), plus a
//! reader that parses them back (for tests and for tools that post-process runs).
//!
//! The dialect is RFC 4180 quoting (a field holding a comma, quote, CR or LF is quoted, with
//! quotes doubled) with `\n` line ends, one header line, and numbers in the shortest text that
//! round-trips the `f64` ([`format_f64`]), so a series read back equals the one written bit
//! for bit. The reader also accepts `\r\n`.

use super::atomic::write_atomic;
use super::numfmt::format_f64;
use super::OutputError;
use std::io::{self, Write};
use std::path::Path;

/// A table of numbers with named columns, e.g. `t, vesicles_remaining, mean_distance`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SeriesTable {
    /// Column names, written as the header line.
    pub columns: Vec<String>,
    /// One entry per row; each row must have one value per column (checked on write).
    pub rows: Vec<Vec<f64>>,
}

impl SeriesTable {
    /// An empty table with these column names.
    pub fn new<S: Into<String>>(columns: impl IntoIterator<Item = S>) -> Self {
        Self {
            columns: columns.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    /// Appends a row; its length is checked when the table is written, so that building a
    /// table never fails half-way.
    pub fn push(&mut self, row: Vec<f64>) {
        self.rows.push(row);
    }

    /// The values of the named column, or `None` if there is no such column. Rows too
    /// short to hold it are skipped.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let i = self.columns.iter().position(|c| c == name)?;
        Some(self.rows.iter().filter_map(|r| r.get(i).copied()).collect())
    }

    /// Writes the table as CSV to `path` (atomically). Fails, writing nothing, if any row's
    /// length differs from the header's.
    pub fn write_csv(&self, path: &Path) -> Result<(), OutputError> {
        self.write_csv_with_text(path, None)
    }

    /// As [`SeriesTable::write_csv`], with one more column of text after the numbers:
    /// `(name, cells)`, a cell per row, for identifiers no `f64` holds (64-bit hashes).
    pub fn write_csv_with_text(
        &self,
        path: &Path,
        text: Option<(&str, &[String])>,
    ) -> Result<(), OutputError> {
        if self.columns.is_empty() {
            return Err(OutputError::new(path, "series table has no columns"));
        }
        for (i, row) in self.rows.iter().enumerate() {
            if row.len() != self.columns.len() {
                return Err(OutputError::new(
                    path,
                    format!(
                        "row {} has {} values but the header has {} columns ({})",
                        i + 1,
                        row.len(),
                        self.columns.len(),
                        self.columns.join(", ")
                    ),
                ));
            }
        }
        if let Some((name, cells)) = text {
            if cells.len() != self.rows.len() {
                return Err(OutputError::new(
                    path,
                    format!(
                        "column {name} has {} cells for {} rows",
                        cells.len(),
                        self.rows.len()
                    ),
                ));
            }
        }
        write_atomic(path, |w| {
            let header = self.columns.iter().map(String::as_str);
            write_record(w, header.chain(text.map(|(name, _)| name)))?;
            let mut cells = Vec::with_capacity(self.columns.len() + 1);
            for (r, row) in self.rows.iter().enumerate() {
                cells.clear();
                cells.extend(row.iter().map(|&v| format_f64(v)));
                if let Some((_, texts)) = text {
                    cells.push(texts[r].clone());
                }
                write_record(w, cells.iter().map(String::as_str))?;
            }
            Ok(())
        })
    }
}

/// One line of an event log: when, what kind, and free-form detail fields.
#[derive(Clone, Debug, PartialEq)]
pub struct EventRecord {
    /// Simulated time of the event.
    pub t: f64,
    /// Event kind, e.g. `action_potential`, `fusion`, `escape`.
    pub kind: String,
    /// Further fields, in the order of [`EventLog::detail_columns`].
    pub detail: Vec<String>,
}

/// A log of discrete events written as CSV with header `t,kind,<detail columns...>`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EventLog {
    /// Names of the detail columns after `t` and `kind`.
    pub detail_columns: Vec<String>,
    /// The events, in the order they are written.
    pub events: Vec<EventRecord>,
}

impl EventLog {
    /// An empty log whose rows carry these detail columns.
    pub fn new<S: Into<String>>(detail_columns: impl IntoIterator<Item = S>) -> Self {
        Self {
            detail_columns: detail_columns.into_iter().map(Into::into).collect(),
            events: Vec::new(),
        }
    }

    /// Appends an event.
    pub fn push<S: Into<String>>(
        &mut self,
        t: f64,
        kind: impl Into<String>,
        detail: impl IntoIterator<Item = S>,
    ) {
        self.events.push(EventRecord {
            t,
            kind: kind.into(),
            detail: detail.into_iter().map(Into::into).collect(),
        });
    }

    /// Writes the log as CSV (atomically). Rows with fewer detail fields than columns are
    /// padded with empty fields, so every record has the header's field count as RFC 4180
    /// asks; a row with more fields than columns is an error, since its extra data would
    /// have no name.
    pub fn write_csv(&self, path: &Path) -> Result<(), OutputError> {
        let width = self.detail_columns.len();
        for (i, e) in self.events.iter().enumerate() {
            if e.detail.len() > width {
                return Err(OutputError::new(
                    path,
                    format!(
                        "event {} ({} at t = {}) has {} detail fields but the log has {} detail columns",
                        i + 1,
                        e.kind,
                        format_f64(e.t),
                        e.detail.len(),
                        width
                    ),
                ));
            }
        }
        write_atomic(path, |w| {
            let header = ["t", "kind"]
                .into_iter()
                .chain(self.detail_columns.iter().map(String::as_str));
            write_record(w, header)?;
            for e in &self.events {
                let t = format_f64(e.t);
                let fields = [t.as_str(), e.kind.as_str()]
                    .into_iter()
                    .chain(e.detail.iter().map(String::as_str))
                    .chain(std::iter::repeat("").take(width - e.detail.len()));
                write_record(w, fields)?;
            }
            Ok(())
        })
    }
}

/// Writes one CSV record and its line end.
fn write_record<'a>(w: &mut dyn Write, fields: impl Iterator<Item = &'a str>) -> io::Result<()> {
    for (i, f) in fields.enumerate() {
        if i > 0 {
            w.write_all(b",")?;
        }
        if f.contains([',', '"', '\r', '\n']) {
            w.write_all(b"\"")?;
            w.write_all(f.replace('"', "\"\"").as_bytes())?;
            w.write_all(b"\"")?;
        } else {
            w.write_all(f.as_bytes())?;
        }
    }
    w.write_all(b"\n")
}

/// Reads a CSV file: the header fields and every following record as strings. Handles
/// quoted fields (with embedded commas, doubled quotes and line breaks) and both `\n` and
/// `\r\n` line ends. An empty file is an error (there is no header).
pub fn read_csv(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>), OutputError> {
    let text = std::fs::read_to_string(path).map_err(|e| OutputError::io(path, "reading", e))?;
    let mut records = parse_csv(&text).map_err(|reason| OutputError::new(path, reason))?;
    if records.is_empty() {
        return Err(OutputError::new(path, "empty CSV file: no header line"));
    }
    let header = records.remove(0);
    Ok((header, records))
}

/// Reads a CSV written by [`SeriesTable::write_csv`] back into a table; every field must
/// parse as a number and every row must match the header's width.
pub fn read_series_table(path: &Path) -> Result<SeriesTable, OutputError> {
    let (columns, records) = read_csv(path)?;
    let mut rows = Vec::with_capacity(records.len());
    for (i, rec) in records.iter().enumerate() {
        if rec.len() != columns.len() {
            return Err(OutputError::new(
                path,
                format!(
                    "line {} has {} fields but the header has {}",
                    i + 2,
                    rec.len(),
                    columns.len()
                ),
            ));
        }
        let row = rec
            .iter()
            .zip(&columns)
            .map(|(f, c)| {
                f.trim().parse::<f64>().map_err(|_| {
                    OutputError::new(
                        path,
                        format!("line {}, column {c}: {f:?} is not a number", i + 2),
                    )
                })
            })
            .collect::<Result<Vec<f64>, _>>()?;
        rows.push(row);
    }
    Ok(SeriesTable { columns, rows })
}

/// RFC 4180 parser over the whole text. A final line end is optional; an unterminated
/// quote is an error, since the file was then cut short.
fn parse_csv(text: &str) -> Result<Vec<Vec<String>>, String> {
    let mut records = Vec::new();
    let mut record = Vec::new();
    let mut field = String::new();
    let mut chars = text.chars().peekable();
    let mut in_quotes = false;
    // Whether the current record has begun: distinguishes "no more records" from an
    // empty last field.
    let mut started = false;
    let mut line = 1usize;
    while let Some(c) = chars.next() {
        if in_quotes {
            match c {
                '"' if chars.peek() == Some(&'"') => {
                    chars.next();
                    field.push('"');
                }
                '"' => in_quotes = false,
                _ => {
                    if c == '\n' {
                        line += 1;
                    }
                    field.push(c);
                }
            }
            continue;
        }
        match c {
            '"' if field.is_empty() => {
                in_quotes = true;
                started = true;
            }
            ',' => {
                record.push(std::mem::take(&mut field));
                started = true;
            }
            '\r' if chars.peek() == Some(&'\n') => {}
            '\n' => {
                line += 1;
                record.push(std::mem::take(&mut field));
                records.push(std::mem::take(&mut record));
                started = false;
            }
            _ => {
                field.push(c);
                started = true;
            }
        }
    }
    if in_quotes {
        return Err(format!(
            "unterminated quoted field (file ends in line {line})"
        ));
    }
    if started {
        record.push(field);
        records.push(record);
    }
    Ok(records)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::testutil::scratch_dir;

    #[test]
    fn series_round_trips_exactly() {
        let dir = scratch_dir("csv-series");
        let path = dir.join("series.csv");
        let mut t = SeriesTable::new(["t", "vesicles", "distance"]);
        t.push(vec![0.0, 200.0, 0.4123456789012345]);
        t.push(vec![1e-7, 199.0, 1.0 / 3.0]);
        t.push(vec![1e9 + 1e-6, 0.0, f64::NAN]);
        t.write_csv(&path).unwrap();

        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("t,vesicles,distance"));
        // Integral values without ".0".
        assert_eq!(lines.next(), Some("0,200,0.4123456789012345"));

        let back = read_series_table(&path).unwrap();
        assert_eq!(back.columns, t.columns);
        assert_eq!(back.rows.len(), 3);
        for (a, b) in back.rows.iter().zip(&t.rows) {
            for (x, y) in a.iter().zip(b) {
                assert!(x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()));
            }
        }
        assert_eq!(back.column("vesicles"), Some(vec![200.0, 199.0, 0.0]));
        assert_eq!(back.column("nope"), None);
    }

    #[test]
    fn ragged_row_is_rejected_and_nothing_written() {
        let dir = scratch_dir("csv-ragged");
        let path = dir.join("bad.csv");
        let mut t = SeriesTable::new(["a", "b"]);
        t.push(vec![1.0, 2.0]);
        t.push(vec![3.0]);
        let err = t.write_csv(&path).unwrap_err();
        assert!(err.to_string().contains("bad.csv"), "{err}");
        assert!(err.reason().contains("row 2 has 1 values"), "{err}");
        assert!(!path.exists());
    }

    #[test]
    fn event_log_quotes_and_pads() {
        let dir = scratch_dir("csv-events");
        let path = dir.join("events.csv");
        let mut log = EventLog::new(["ids", "note"]);
        log.push(600.0, "action_potential", Vec::<String>::new());
        log.push(620.5, "fusion", ["17", "said \"hi\", then\nleft"]);
        log.write_csv(&path).unwrap();

        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with("t,kind,ids,note\n600,action_potential,,\n"));
        assert!(text.contains("\"said \"\"hi\"\", then\nleft\""), "{text}");

        let (header, rows) = read_csv(&path).unwrap();
        assert_eq!(header, ["t", "kind", "ids", "note"]);
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0], ["600", "action_potential", "", ""]);
        assert_eq!(
            rows[1],
            ["620.5", "fusion", "17", "said \"hi\", then\nleft"]
        );
    }

    #[test]
    fn event_with_too_many_fields_is_rejected() {
        let dir = scratch_dir("csv-events-bad");
        let path = dir.join("events.csv");
        let mut log = EventLog::new(["ids"]);
        log.push(1.0, "escape", ["1", "2"]);
        let err = log.write_csv(&path).unwrap_err();
        assert!(err.reason().contains("2 detail fields"), "{err}");
        assert!(!path.exists());
    }

    #[test]
    fn reader_handles_crlf_and_missing_final_newline() {
        let recs = parse_csv("a,b\r\n1,\"x\r\ny\"\r\n2,3").unwrap();
        assert_eq!(
            recs,
            vec![vec!["a", "b"], vec!["1", "x\r\ny"], vec!["2", "3"]]
        );
        let recs = parse_csv("a\n\n").unwrap();
        assert_eq!(recs, vec![vec!["a"], vec![""]]);
    }

    #[test]
    fn reader_reports_cut_files_and_bad_numbers() {
        assert!(parse_csv("a,\"unterminated\n").is_err());
        let dir = scratch_dir("csv-badnum");
        let path = dir.join("n.csv");
        std::fs::write(&path, "a,b\n1,zz\n").unwrap();
        let err = read_series_table(&path).unwrap_err();
        assert!(err.reason().contains("column b"), "{err}");
        let empty = dir.join("empty.csv");
        std::fs::write(&empty, "").unwrap();
        assert!(read_csv(&empty).unwrap_err().reason().contains("empty"));
        let missing = dir.join("missing.csv");
        assert!(read_csv(&missing)
            .unwrap_err()
            .to_string()
            .contains("missing.csv"));
    }
}
