//! CSV input and output of the batch commands (cli-contract.md): named columns in,
//! shortest round-trip floats out.

use std::fmt::Write as _;
use std::io::{Read, Write};

/// A CSV input that could not be read; the message names the line and column.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CsvError {
    /// 1-based line of the input (0 when not tied to a line).
    pub line: u64,
    /// 1-based column (0 when not tied to a column).
    pub column: usize,
    /// What went wrong.
    pub message: String,
}

impl std::fmt::Display for CsvError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.line, self.column) {
            (0, _) => write!(f, "input: {}", self.message),
            (l, 0) => write!(f, "input line {l}: {}", self.message),
            (l, c) => write!(f, "input line {l}, column {c}: {}", self.message),
        }
    }
}

impl std::error::Error for CsvError {}

/// Reads the named columns of a CSV (in any order; extra columns are ignored) chunk by chunk,
/// so that a batch command's memory stays flat in the input size. Fields must parse as f64
/// (`nan`, `inf` are accepted and flagged later by the kernels).
pub struct ColumnReader<R: Read> {
    rdr: csv::Reader<R>,
    index: Vec<usize>,
    width: usize,
    names: Vec<String>,
    record: csv::StringRecord,
    /// The chunk row by row, before it is laid out as columns.
    rows_buf: Vec<f64>,
    /// Rows read so far.
    pub rows: usize,
}

impl<R: Read> ColumnReader<R> {
    /// Reads the header line; every column of `names` must be in it.
    pub fn new(input: R, names: &[&str]) -> Result<Self, CsvError> {
        let mut rdr = csv::ReaderBuilder::new().has_headers(true).trim(csv::Trim::All).from_reader(input);
        let headers = rdr
            .headers()
            .map_err(|e| CsvError { line: 1, column: 0, message: format!("cannot read the header: {e}") })?
            .clone();
        let mut index = Vec::with_capacity(names.len());
        for name in names {
            match headers.iter().position(|h| h.eq_ignore_ascii_case(name)) {
                Some(i) => index.push(i),
                None => {
                    return Err(CsvError {
                        line: 1,
                        column: 0,
                        message: format!(
                            "the header lacks column `{name}` (expected {}; found {})",
                            names.join(","),
                            headers.iter().collect::<Vec<_>>().join(",")
                        ),
                    });
                }
            }
        }
        Ok(ColumnReader {
            rdr,
            index,
            width: headers.len(),
            names: names.iter().map(|n| n.to_string()).collect(),
            record: csv::StringRecord::new(),
            rows_buf: Vec::new(),
            rows: 0,
        })
    }

    /// Reads up to `max_rows` rows into `soa` (cleared first) as structure-of-arrays columns
    /// (`soa[k * n + row]`) and returns `n`, the rows read (0 at the end of the input).
    pub fn read_chunk(&mut self, max_rows: usize, soa: &mut Vec<f64>) -> Result<usize, CsvError> {
        let k = self.index.len();
        let rows = &mut self.rows_buf;
        rows.clear();
        let mut n = 0;
        while n < max_rows {
            match self.rdr.read_record(&mut self.record) {
                Ok(false) => break,
                Ok(true) => {}
                Err(e) => {
                    let line = e.position().map(|p| p.line()).unwrap_or(0);
                    return Err(CsvError { line, column: 0, message: e.to_string() });
                }
            }
            let line = self.record.position().map(|p| p.line()).unwrap_or(0);
            if self.record.len() != self.width {
                return Err(CsvError {
                    line,
                    column: 0,
                    message: format!("{} fields, the header has {}", self.record.len(), self.width),
                });
            }
            for (c, &i) in self.index.iter().enumerate() {
                let field = &self.record[i];
                let v = parse_f64(field).ok_or_else(|| CsvError {
                    line,
                    column: i + 1,
                    message: format!("`{field}` is not a number (column `{}`)", self.names[c]),
                })?;
                rows.push(v);
            }
            n += 1;
        }
        self.rows += n;
        soa.clear();
        soa.resize(k * n, 0.0);
        for (r, row) in rows.chunks_exact(k.max(1)).enumerate() {
            for (c, v) in row.iter().enumerate() {
                soa[c * n + r] = *v;
            }
        }
        Ok(n)
    }
}

/// One CSV field as f64: a number, or `nan`, `inf`, `-inf` (and their `+`/`infinity` forms).
pub(crate) fn parse_f64(s: &str) -> Option<f64> {
    match s.to_ascii_lowercase().as_str() {
        "nan" | "+nan" | "-nan" => Some(f64::NAN),
        "inf" | "+inf" | "infinity" | "+infinity" => Some(f64::INFINITY),
        "-inf" | "-infinity" => Some(f64::NEG_INFINITY),
        _ => s.parse::<f64>().ok(),
    }
}

/// Appends the shortest string that reads back to the same f64 (`nan`, `inf`, `-inf` for
/// non-finite values).
pub fn push_f64(out: &mut String, x: f64) {
    if x.is_nan() {
        out.push_str("nan");
    } else if x.is_infinite() {
        out.push_str(if x > 0.0 { "inf" } else { "-inf" });
    } else {
        // `{:?}` is the shortest round-trip form, with an exponent for tiny and huge values.
        let _ = write!(out, "{x:?}");
    }
}

/// A row-oriented CSV writer over a buffered sink.
pub struct CsvOut<W: Write> {
    w: std::io::BufWriter<W>,
    line: String,
}

impl<W: Write> CsvOut<W> {
    /// Starts the output with its header line.
    pub fn new(w: W, header: &[&str]) -> std::io::Result<Self> {
        let mut w = std::io::BufWriter::with_capacity(1 << 16, w);
        writeln!(w, "{}", header.join(","))?;
        Ok(CsvOut { w, line: String::with_capacity(1024) })
    }

    /// Writes one row of pre-formatted fields: numbers then trailing text fields.
    pub fn row(&mut self, numbers: &[f64], text: &[&str]) -> std::io::Result<()> {
        self.line.clear();
        for (k, x) in numbers.iter().enumerate() {
            if k > 0 {
                self.line.push(',');
            }
            push_f64(&mut self.line, *x);
        }
        for t in text {
            if !self.line.is_empty() {
                self.line.push(',');
            }
            self.line.push_str(t);
        }
        self.line.push('\n');
        self.w.write_all(self.line.as_bytes())
    }

    /// Like [`CsvOut::row`] with leading text fields before the numbers.
    pub fn row_prefixed(&mut self, prefix: &[&str], numbers: &[f64], text: &[&str]) -> std::io::Result<()> {
        self.line.clear();
        for t in prefix {
            self.line.push_str(t);
            self.line.push(',');
        }
        for (k, x) in numbers.iter().enumerate() {
            if k > 0 {
                self.line.push(',');
            }
            push_f64(&mut self.line, *x);
        }
        for t in text {
            self.line.push(',');
            self.line.push_str(t);
        }
        self.line.push('\n');
        self.w.write_all(self.line.as_bytes())
    }

    /// Flushes the output.
    pub fn finish(mut self) -> std::io::Result<()> {
        self.w.flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_are_written_in_shortest_round_trip_form() {
        for x in [0.1, 1.616879469818539e-14, -1280.0, 1e300, 5e-324, 661.8912297349165] {
            let mut s = String::new();
            push_f64(&mut s, x);
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), x.to_bits(), "{s}");
        }
        let mut s = String::new();
        push_f64(&mut s, f64::NAN);
        assert_eq!(s, "nan");
    }

    /// The whole input as SoA columns.
    fn read_all(text: &str, names: &[&str]) -> Result<Vec<f64>, CsvError> {
        let mut soa = Vec::new();
        ColumnReader::new(text.as_bytes(), names)?.read_chunk(usize::MAX, &mut soa)?;
        Ok(soa)
    }

    #[test]
    fn unreadable_fields_name_line_and_column() {
        let text = "x,y\n1,2\n3,abc\n";
        let e = read_all(text, &["x", "y"]).unwrap_err();
        assert_eq!((e.line, e.column), (3, 2));
        let e = read_all("x,y\n1\n", &["x", "y"]).unwrap_err();
        assert_eq!(e.line, 2);
        let e = read_all("x,z\n1,2\n", &["x", "y"]).unwrap_err();
        assert!(e.message.contains("`y`"));
        let ok = read_all("y, x\n2, nan\n", &["x", "y"]).unwrap();
        assert!(ok[0].is_nan() && ok[1] == 2.0);
    }
}
