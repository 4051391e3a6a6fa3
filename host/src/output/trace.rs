//! A CSV trace with its digest (the determinism contract's SHA-256) and
//! its fingerprint (where two traces first differ), written through an
//! [`AtomicFile`].

use std::io::{self, Write};
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use super::AtomicFile;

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

/// A CSV trace with its digest, written atomically when `path` is given.
pub struct TraceWriter {
    file: Option<AtomicFile>,
    digest: TraceDigest,
    fingerprint: Option<Fingerprint>,
    rows: u64,
    width: usize,
}

impl TraceWriter {
    /// Writes the header; `path` `None` computes the digest only.
    pub fn create(path: Option<&Path>, columns: &[&str]) -> io::Result<Self> {
        let mut file = path.map(AtomicFile::create).transpose()?;
        if let Some(f) = file.as_mut() {
            writeln!(f.out(), "{}", columns.join(","))?;
        }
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
        if let Some(f) = self.file.as_mut() {
            let out = f.out();
            for (i, v) in values.iter().enumerate() {
                if i > 0 {
                    out.write_all(b",")?;
                }
                // Shortest round-trip form: the file holds the exact bits.
                write!(out, "{v:?}")?;
            }
            out.write_all(b"\n")?;
        }
        Ok(())
    }

    /// Rows written.
    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Commits the file under its name, removes a failed run's
    /// `NAME.incomplete.csv` beside it (this trace supersedes it); returns
    /// the digest.
    pub fn finish(self) -> io::Result<String> {
        if let Some(f) = self.file {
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

    /// Keeps what was written under the `.incomplete` name; returns that
    /// path. Written in place (a device, a FIFO), nothing can be kept: `None`.
    pub fn abandon(self) -> io::Result<Option<PathBuf>> {
        match self.file {
            Some(f) if f.in_place() => Ok(None),
            Some(f) => {
                let target = incomplete_path(f.path());
                f.commit_as(&target).map(Some)
            }
            None => Ok(None),
        }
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

    #[test]
    fn nan_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut t = TraceWriter::create(Some(&dir.path().join("t.csv")), &["a"]).unwrap();
        assert!(t.row(&[f64::NAN]).is_err());
    }
}
