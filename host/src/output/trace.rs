//! A trace, CSV or MCAP ([`TraceFormat`]), with its digest (the
//! determinism contract's SHA-256) and its fingerprint (where two traces
//! first differ), written through an [`AtomicFile`]. The digest and the
//! fingerprint hash the values' bits, so they are the same in either format.

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use super::mcap::{McapLayout, McapSink};
use super::AtomicFile;

/// The file format of a trace.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TraceFormat {
    /// Text, one row a line, each value in its shortest round-trip form.
    #[default]
    Csv,
    /// An MCAP recording, a channel per group of columns ([`McapLayout`]).
    Mcap,
}

impl shared::Words for TraceFormat {
    const ALL: &'static [Self] = &[Self::Csv, Self::Mcap];
    const WORDS: &'static [&'static str] = &["csv", "mcap"];

    fn as_str(self) -> &'static str {
        match self {
            Self::Csv => "csv",
            Self::Mcap => "mcap",
        }
    }
}

impl TraceFormat {
    /// The file name's extension.
    pub fn extension(self) -> &'static str {
        shared::Words::as_str(self)
    }
}

/// Appends `v` exactly as `format!("{v:?}")` writes it, through `zmij`
/// (four to six times faster, `docs/performance.md`): the
/// shortest digits that read back to the same bits, in decimal for zero
/// and 1e-4 <= |v| < 1e16, else as `d.ddde-7`, `1e16` (no `+`). They
/// differ in three places, handled here: zmij writes `e+16` for `e16`; it
/// writes [1e-5, 1e-4) as `0.0000ddd`, Debug as `d.ddde-5`; and on a tie,
/// a `v` exactly halfway between the two nearest shortest candidates (an
/// f32's value in an f64, as the board's readings are), zmij rounds to
/// even and Debug up, so there Debug itself writes it. `v` must be finite.
pub fn push_f64(out: &mut Vec<u8>, v: f64) {
    let mut b = zmij::Buffer::new();
    let s = b.format_finite(v).as_bytes();
    if is_tie(v, s) {
        // Writing into a Vec cannot fail.
        let _ = write!(out, "{v:?}");
        return;
    }
    let a = v.abs();
    if a < 1e-4 {
        let (sign, body) = s.split_at(usize::from(s[0] == b'-'));
        // Only [1e-5, 1e-4) starts so (1e-4 and up is 0.000d with d > 0).
        if let Some(digits) = body.strip_prefix(b"0.0000") {
            out.extend_from_slice(sign);
            out.push(digits[0]);
            if digits.len() > 1 {
                out.push(b'.');
                out.extend_from_slice(&digits[1..]);
            }
            out.extend_from_slice(b"e-5");
            return;
        }
    } else if a >= 1e16 {
        if let Some(e) = s.iter().position(|&c| c == b'+') {
            out.extend_from_slice(&s[..e]);
            out.extend_from_slice(&s[e + 1..]);
            return;
        }
    }
    out.extend_from_slice(s);
}

/// A CSV row's text, each column's last value kept with its text: a value
/// that did not change since the row before (a constant film thickness, a
/// status word, a zero force) is copied, not formatted again.
struct CsvLine {
    text: Vec<u8>,
    /// Per column: the last value's bits and its text (at most 24 bytes:
    /// `-2.2250738585072014e-308`).
    last: Vec<(u64, [u8; 32], usize)>,
}

impl CsvLine {
    fn new(width: usize) -> Self {
        // A NaN's bits: no finite value matches.
        Self { text: Vec::with_capacity(512), last: vec![(f64::NAN.to_bits(), [0; 32], 0); width] }
    }

    /// The line of `values`, with its newline.
    fn of(&mut self, values: &[f64]) -> &[u8] {
        self.text.clear();
        for (i, (&v, last)) in values.iter().zip(self.last.iter_mut()).enumerate() {
            if i > 0 {
                self.text.push(b',');
            }
            if v.to_bits() == last.0 {
                self.text.extend_from_slice(&last.1[..last.2]);
                continue;
            }
            let start = self.text.len();
            // Shortest round-trip form: the file holds the exact bits.
            push_f64(&mut self.text, v);
            let t = &self.text[start..];
            if t.len() <= last.1.len() {
                last.1[..t.len()].copy_from_slice(t);
                *last = (v.to_bits(), last.1, t.len());
            }
        }
        self.text.push(b'\n');
        &self.text
    }
}

/// Whether `v`'s exact decimal value has one significant digit more than
/// `shortest` (zmij's text of it), that digit a 5: then two candidates of
/// that length are equally near and the rounding rule decides. `v` is
/// m·2^-k exactly, m odd, whose digits are m·5^k's: more than 18 once
/// k > 25, past any shortest form's 17 + 1. An integer below 2^53 is
/// written exact; above, where a tie could be too, this says yes.
fn is_tie(v: f64, shortest: &[u8]) -> bool {
    let bits = v.to_bits();
    let (exp, frac) = (((bits >> 52) & 0x7ff) as i32, bits & ((1 << 52) - 1));
    let (mut m, mut e2) = if exp == 0 { (frac, -1074) } else { (frac | 1 << 52, exp - 1075) };
    if m == 0 {
        return false;
    }
    let tz = m.trailing_zeros();
    m >>= tz;
    e2 += tz as i32;
    if e2 >= 0 {
        return (64 - m.leading_zeros()) as i32 + e2 > 53;
    }
    let k = (-e2) as u32;
    if k > 25 {
        return false;
    }
    // m < 2^53, 5^25 < 2^59: within a u128. Ends in 5 (m odd): no trailing zeros.
    let exact = u128::from(m) * 5u128.pow(k);
    // The shortest form's significant digits: from its first non-zero
    // digit to its last, before any exponent.
    let (mut n, mut first, mut last) = (0, None, 0);
    for &c in shortest.iter().take_while(|&&c| c != b'e') {
        if c.is_ascii_digit() {
            if c != b'0' {
                first.get_or_insert(n);
                last = n;
            }
            n += 1;
        }
    }
    let significant = first.map_or(0, |f| last - f + 1);
    exact.ilog10() as usize + 1 == significant + 1
}

/// `trace.csv` → `trace.incomplete.csv`: where a failed run's rows go.
pub fn incomplete_path(path: &Path) -> PathBuf {
    let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    path.with_file_name(format!("{stem}.incomplete{ext}"))
}

/// The SHA-256 of a trace: its header, then every value's IEEE-754 bits in
/// little-endian order. The text formatting does not enter, only the bits.
#[derive(Clone)]
pub struct TraceDigest(Sha256);

impl TraceDigest {
    /// Starts a digest for these columns.
    pub fn new(columns: &[&str]) -> Self {
        let mut h = Sha256::new();
        h.update(columns.join(",").as_bytes());
        Self(h)
    }

    /// Adds one row.
    pub fn row(&mut self, values: &[f64]) {
        for v in values {
            self.0.update(v.to_le_bytes());
        }
    }

    /// `sha256:` and the hex digest.
    pub fn finish(self) -> String {
        let bytes = self.0.finalize();
        let mut s = String::from("sha256:");
        for b in bytes {
            s.push_str(&format!("{b:02x}"));
        }
        s
    }
}

/// Rows per fingerprint block (10 ms at 10 kHz).
pub const BLOCK_ROWS: usize = 100;

/// Per-column FNV-1a hashes of consecutive blocks of rows: where two traces
/// first differ (signal and time window) without keeping either trace.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Fingerprint {
    /// Column names.
    pub columns: Vec<String>,
    /// Rows per block.
    pub block_rows: usize,
    /// One hash per column per block of `block_rows` rows.
    pub blocks: Vec<Vec<u64>>,
    /// First value of the first column (time) of each block.
    pub block_start: Vec<f64>,
}

impl Fingerprint {
    /// An empty fingerprint for about `rows` rows.
    pub fn new(columns: &[&str], rows: usize, block_rows: usize) -> Self {
        let block_rows = block_rows.max(1);
        Self {
            columns: columns.iter().map(|c| c.to_string()).collect(),
            block_rows,
            blocks: Vec::with_capacity(rows / block_rows + 1),
            block_start: Vec::with_capacity(rows / block_rows + 1),
        }
    }

    /// Adds row number `index`.
    pub fn row(&mut self, index: u64, values: &[f64]) {
        const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
        const PRIME: u64 = 0x0000_0100_0000_01b3;
        if (index as usize).is_multiple_of(self.block_rows) {
            self.blocks.push(vec![OFFSET; values.len()]);
            self.block_start.push(values[0]);
        }
        if let Some(block) = self.blocks.last_mut() {
            for (h, v) in block.iter_mut().zip(values) {
                for b in v.to_le_bytes() {
                    *h = (*h ^ u64::from(b)).wrapping_mul(PRIME);
                }
            }
        }
    }

    /// The first (block start time, column) where `self` and `other` differ.
    pub fn first_difference(&self, other: &Fingerprint) -> Option<(f64, String)> {
        if self.columns != other.columns {
            return Some((0.0, format!("columns ({} vs {})", self.columns.join(","), other.columns.join(","))));
        }
        for (i, (a, b)) in self.blocks.iter().zip(&other.blocks).enumerate() {
            if let Some(c) = a.iter().zip(b).position(|(x, y)| x != y) {
                return Some((self.block_start[i], self.columns[c].clone()));
            }
        }
        if self.blocks.len() != other.blocks.len() {
            let n = self.blocks.len().min(other.blocks.len());
            let t = self.block_start.get(n).or(other.block_start.get(n)).copied().unwrap_or(0.0);
            return Some((t, "length".into()));
        }
        None
    }
}

/// Where a trace's rows go.
enum Sink {
    /// The CSV file and its line's text.
    Csv { file: AtomicFile, line: CsvLine },
    /// Boxed: the MCAP writer's state is large, the sink is made once.
    Mcap(Box<McapSink>),
}

impl Sink {
    /// The file, with what is written so far complete (an MCAP's summary
    /// section and footer written).
    fn into_file(self) -> io::Result<AtomicFile> {
        match self {
            Sink::Csv { file, .. } => Ok(file),
            Sink::Mcap(m) => (*m).finish(),
        }
    }
}

/// A trace with its digest, written atomically when `path` is given.
pub struct TraceWriter {
    file: Option<Sink>,
    digest: TraceDigest,
    fingerprint: Option<Fingerprint>,
    rows: u64,
    width: usize,
}

impl TraceWriter {
    /// A CSV trace: writes the header; `path` `None` computes the digest only.
    pub fn create(path: Option<&Path>, columns: &[&str]) -> io::Result<Self> {
        let mut file = path.map(AtomicFile::create).transpose()?;
        if let Some(f) = file.as_mut() {
            writeln!(f.out(), "{}", columns.join(","))?;
        }
        let file = file.map(|file| Sink::Csv { file, line: CsvLine::new(columns.len()) });
        Ok(Self { file, digest: TraceDigest::new(columns), fingerprint: None, rows: 0, width: columns.len() })
    }

    /// An MCAP trace of `layout`'s channels over `columns`, with these
    /// metadata records (a name and its pairs: the scenario); `path` `None`
    /// computes the digest only, as a CSV's.
    pub fn create_mcap(
        path: Option<&Path>,
        columns: &[&str],
        layout: McapLayout,
        metadata: &[(&str, Vec<(String, String)>)],
    ) -> io::Result<Self> {
        let file = match path {
            Some(p) => Some(Sink::Mcap(Box::new(McapSink::create(AtomicFile::create(p)?, columns, layout, metadata)?))),
            None => None,
        };
        Ok(Self { file, digest: TraceDigest::new(columns), fingerprint: None, rows: 0, width: columns.len() })
    }

    /// Also keeps a [`Fingerprint`] of about `rows` rows (for `regress`).
    pub fn with_fingerprint(mut self, columns: &[&str], rows: usize) -> Self {
        self.fingerprint = Some(Fingerprint::new(columns, rows, BLOCK_ROWS));
        self
    }

    /// The fingerprint so far, if kept.
    pub fn take_fingerprint(&mut self) -> Option<Fingerprint> {
        self.fingerprint.take()
    }

    /// Appends a row; every value must be finite (no NaN ever reaches a file).
    pub fn row(&mut self, values: &[f64]) -> io::Result<()> {
        debug_assert_eq!(values.len(), self.width);
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(io::Error::new(io::ErrorKind::InvalidData, format!("non-finite value in trace column {i}")));
        }
        self.digest.row(values);
        if let Some(f) = self.fingerprint.as_mut() {
            f.row(self.rows, values);
        }
        self.rows += 1;
        match self.file.as_mut() {
            Some(Sink::Csv { file, line }) => file.out().write_all(line.of(values))?,
            Some(Sink::Mcap(m)) => m.row(values)?,
            None => {}
        }
        Ok(())
    }

    /// A metadata record `name` of these pairs, where the format keeps
    /// them (MCAP; a CSV has no place for them).
    pub fn metadata(&mut self, name: &str, pairs: &[(String, String)]) -> io::Result<()> {
        match self.file.as_mut() {
            Some(Sink::Mcap(m)) => m.metadata(name, pairs),
            _ => Ok(()),
        }
    }

    /// The digest of the rows so far.
    pub fn digest(&self) -> String {
        self.digest.clone().finish()
    }

    /// Rows written.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Commits the file under its name, removes a failed run's
    /// `NAME.incomplete.csv` beside it (this trace supersedes it); returns
    /// the digest.
    pub fn finish(self) -> io::Result<String> {
        if let Some(sink) = self.file {
            let f = sink.into_file()?;
            let in_place = f.in_place();
            let written = f.commit()?;
            if !in_place {
                match std::fs::remove_file(incomplete_path(&written)) {
                    Err(e) if e.kind() != io::ErrorKind::NotFound => return Err(e),
                    _ => {}
                }
            }
        }
        Ok(self.digest.finish())
    }

    /// Keeps what was written under the `.incomplete` name (an MCAP
    /// finished, so that a viewer opens the rows so far); returns that
    /// path. Written in place (a device, a FIFO), nothing can be kept: `None`.
    pub fn abandon(self) -> io::Result<Option<PathBuf>> {
        let Some(sink) = self.file else { return Ok(None) };
        let f = sink.into_file()?;
        if f.in_place() {
            return Ok(None);
        }
        let target = incomplete_path(f.path());
        f.commit_as(&target).map(Some)
    }
}

#[cfg(test)]
mod tests {
    use super::super::names;
    use super::*;

    #[test]
    fn digest_depends_on_bits_not_on_text() {
        let mut a = TraceDigest::new(&["t"]);
        a.row(&[0.1 + 0.2]);
        let mut b = TraceDigest::new(&["t"]);
        b.row(&[0.3]);
        assert_ne!(a.finish(), b.finish());
    }

    #[test]
    fn incomplete_name() {
        assert_eq!(incomplete_path(Path::new("/x/trace.csv")), PathBuf::from("/x/trace.incomplete.csv"));
        assert_eq!(incomplete_path(Path::new("t")), PathBuf::from("t.incomplete"));
    }

    #[test]
    fn a_complete_trace_removes_a_stale_incomplete_one_and_keeps_the_mode() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.csv");
        let mut t = TraceWriter::create(Some(&p), &["a"]).unwrap();
        t.row(&[1.0]).unwrap();
        assert_eq!(t.abandon().unwrap(), Some(dir.path().join("t.incomplete.csv")));
        std::fs::write(&p, "old").unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o600)).unwrap();
        let mut t = TraceWriter::create(Some(&p), &["a"]).unwrap();
        t.row(&[2.0]).unwrap();
        t.finish().unwrap();
        assert_eq!(names(dir.path()), ["t.csv"]);
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "a\n2.0\n");
        assert_eq!(std::fs::metadata(&p).unwrap().permissions().mode() & 0o777, 0o600);
    }

    /// `{v:?}`'s text and `push_f64`'s for `v`.
    fn both(v: f64) -> (String, String) {
        let mut out = Vec::new();
        push_f64(&mut out, v);
        (format!("{v:?}"), String::from_utf8(out).unwrap())
    }

    #[test]
    fn push_f64_writes_what_debug_writes() {
        // Every decade's edges and their neighbours, both signs.
        // A tie (an f32 reading: ...3125 exactly, Debug's ...313, ryu's ...312).
        let mut v = vec![0.0, -0.0, f64::MIN_POSITIVE, f64::MAX, 5e-324, 1.0, 0.1 + 0.2, -31.607986450195312];
        // Every f32 of a trace's ranges in an f64, as the board's values are.
        let mut f = 1e-7f32;
        while f < 1e7 {
            v.push(f64::from(f));
            f = f32::from_bits(f.to_bits() + 997);
        }
        for e in -324..=308 {
            let x: f64 = format!("1e{e}").parse().unwrap();
            v.extend([x, f64::from_bits(x.to_bits() + 1), f64::from_bits(x.to_bits().saturating_sub(1))]);
            v.push(x * 1.2345678901234567);
        }
        // And random bit patterns: xorshift, every exponent alike, and
        // magnitudes of a trace (1e-9 .. 1e7).
        let mut r = 0x9e37_79b9_7f4a_7c15u64;
        for i in 0..400_000 {
            r ^= r << 13;
            r ^= r >> 7;
            r ^= r << 17;
            let x = if i % 2 == 0 {
                f64::from_bits(r)
            } else {
                10f64.powf((r >> 11) as f64 / (1u64 << 53) as f64 * 16.0 - 9.0)
            };
            if x.is_finite() {
                v.push(x);
            }
        }
        for x in v.into_iter().flat_map(|x| [x, -x]) {
            let (debug, ours) = both(x);
            assert_eq!(debug, ours, "{:#x}", x.to_bits());
        }
    }

    #[test]
    fn nan_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut t = TraceWriter::create(Some(&dir.path().join("t.csv")), &["a"]).unwrap();
        assert!(t.row(&[f64::NAN]).is_err());
    }
}
