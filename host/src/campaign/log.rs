//! Records per shard: each worker appends its cases' records to a log of
//! its own, `records/I-of-N.A.log` (shard I of N, attempt A: a new file
//! each time a worker of the shard starts), so a campaign of a million
//! cases is a few files per shard, not a million.
//!
//! ```text
//! file   = "millrec1" lanes:u32le frame*
//! frame  = length:u32le crc:u32le index:u64le lane:u32le payload
//! ```
//!
//! `payload` is the record as JSON ([`super::Record`]), `index` the case's
//! place in the plan, `crc` the CRC-32 of index, lane and payload. A
//! worker's threads are its lanes: each takes the plan's cases in
//! increasing order, so each lane's frames are in case order and the merge
//! streams every log into the table in plan order with one cursor per lane
//! ([`Records`]). A frame is written with one `write` as its case ends
//! (not synced): a killed worker leaves at most a torn last frame, which
//! fails its length or CRC check; its case counts as not run.
//!
//! Claims: `records/claims` holds one byte per case. A worker holds an
//! exclusive lock on byte k (`fcntl` open-file-description lock, which the
//! kernel lets go when the worker dies) while it runs case k, and marks
//! the byte once the record is written, so that a worker that gets the lock
//! later sees the case done without reading the others' logs. The marks
//! are a hint between live workers; the logs are what is judged.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use super::Shard;

const MAGIC: &[u8; 8] = b"millrec1";
const HEAD: usize = 20;
/// A payload longer than this is no record's (a torn or foreign length).
const PAYLOAD_MAX: u32 = 1 << 24;

/// One frame of the records' format.
pub fn frame(index: u64, lane: u32, payload: &[u8]) -> Vec<u8> {
    let mut crc = crc32fast::Hasher::new();
    crc.update(&index.to_le_bytes());
    crc.update(&lane.to_le_bytes());
    crc.update(payload);
    let mut out = Vec::with_capacity(HEAD + payload.len());
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(&crc.finalize().to_le_bytes());
    out.extend_from_slice(&index.to_le_bytes());
    out.extend_from_slice(&lane.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// The file header of a log written by `lanes` threads.
pub fn header(lanes: u32) -> Vec<u8> {
    let mut h = MAGIC.to_vec();
    h.extend_from_slice(&lanes.to_le_bytes());
    h
}

/// A whole frame read from a log.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The case's place in the plan.
    pub index: u64,
    /// The worker thread that wrote it.
    pub lane: u32,
    /// The record (JSON).
    pub payload: Vec<u8>,
    /// Where it starts in its log.
    pub offset: u64,
}

/// What reading a log gives next.
#[derive(Debug)]
pub enum Next {
    /// A whole frame.
    Frame(Frame),
    /// The end of the log.
    End,
    /// A frame that is not whole (a killed worker's last): where and why.
    Torn(u64, &'static str),
}

/// A log read from its start, frame by frame.
pub struct Reader {
    input: BufReader<File>,
    offset: u64,
    /// The lanes its header declares.
    pub lanes: u32,
}

/// Reads as much of `buf` as there is: the bytes read.
fn fill(r: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match r.read(&mut buf[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

impl Reader {
    /// Opens a log: `Err` with why when it is none (no header).
    pub fn open(path: &Path) -> Result<Self, String> {
        let file = File::open(path).map_err(|e| crate::text::io_reason(&e))?;
        let mut input = BufReader::with_capacity(1 << 16, file);
        let mut head = [0u8; 12];
        let n = fill(&mut input, &mut head).map_err(|e| crate::text::io_reason(&e))?;
        if n < 12 || &head[..8] != MAGIC {
            return Err("not a record log (no millrec1 header)".into());
        }
        let lanes = u32::from_le_bytes([head[8], head[9], head[10], head[11]]);
        Ok(Self { input, offset: 12, lanes })
    }

    /// The next frame.
    pub fn next_frame(&mut self) -> Next {
        let mut head = [0u8; HEAD];
        match fill(&mut self.input, &mut head) {
            Ok(0) => return Next::End,
            Ok(n) if n < HEAD => return Next::Torn(self.offset, "a torn record (its header cut short)"),
            Ok(_) => {}
            Err(_) => return Next::Torn(self.offset, "an unreadable record"),
        }
        let word = |i: usize| u32::from_le_bytes([head[i], head[i + 1], head[i + 2], head[i + 3]]);
        let (len, crc) = (word(0), word(4));
        if len > PAYLOAD_MAX {
            return Next::Torn(self.offset, "a torn record (a length no record has)");
        }
        let mut payload = vec![0u8; len as usize];
        if fill(&mut self.input, &mut payload).map_or(true, |n| n < payload.len()) {
            return Next::Torn(self.offset, "a torn record (cut short)");
        }
        let mut check = crc32fast::Hasher::new();
        check.update(&head[8..]);
        check.update(&payload);
        if check.finalize() != crc {
            return Next::Torn(self.offset, "a torn record (its checksum does not match)");
        }
        let index = u64::from_le_bytes(head[8..16].try_into().unwrap_or([0; 8]));
        let frame = Frame { index, lane: word(16), payload, offset: self.offset };
        self.offset += (HEAD + len as usize) as u64;
        Next::Frame(frame)
    }
}

/// The shard and attempt a log's name gives (`I-of-N.A.log`).
pub fn parse_name(name: &str) -> Option<(Shard, u64)> {
    let stem = name.strip_suffix(".log")?;
    let (shard, attempt) = stem.rsplit_once('.')?;
    let (i, n) = shard.split_once("-of-")?;
    let (index, count) = (i.parse().ok()?, n.parse().ok()?);
    (index < count).then_some((Shard { index, count }, attempt.parse().ok()?))
}

/// The logs of a records folder, by name (the merge's order).
pub fn logs(records: &Path) -> Vec<(PathBuf, Shard)> {
    let mut out: Vec<(PathBuf, Shard)> = std::fs::read_dir(records)
        .map(|d| {
            d.flatten()
                .filter_map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    parse_name(&name).map(|(s, _)| (e.path(), s))
                })
                .collect()
        })
        .unwrap_or_default();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// Whether two shards can own a case in common: an id that is I mod N and
/// I' mod N' exists only when I ≡ I' modulo gcd(N, N').
pub fn overlap(a: Shard, b: Shard) -> bool {
    let g = gcd(a.count, b.count);
    a.index % g == b.index % g
}

/// A worker's own log, appended one frame per record.
pub struct ShardLog {
    file: File,
    /// Its path.
    pub path: PathBuf,
}

impl ShardLog {
    /// Creates the next attempt's log of `shard` (a file of its own: two
    /// workers of one shard never share one), held with an exclusive
    /// `flock` while the worker lives.
    pub fn create(records: &Path, shard: Shard, lanes: u32) -> std::io::Result<Self> {
        let mut attempt = 0u64;
        loop {
            let path = records.join(format!("{}-of-{}.{attempt}.log", shard.index, shard.count));
            match std::fs::OpenOptions::new().append(true).create_new(true).open(&path) {
                Ok(mut file) => {
                    // SAFETY: `file` is an open descriptor for the duration of the call.
                    unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
                    file.write_all(&header(lanes))?;
                    return Ok(Self { file, path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => attempt += 1,
                Err(e) => return Err(e),
            }
        }
    }

    /// Appends one record: one `write` of the whole frame.
    pub fn append(&mut self, index: u64, lane: u32, payload: &[u8]) -> std::io::Result<()> {
        self.file.write_all(&frame(index, lane, payload))
    }
}

/// Cuts the torn last frame of a log no live worker holds (the killed
/// worker's): `Some(offset)` when it cut.
pub fn cut_torn(path: &Path, offset: u64) -> Option<u64> {
    let file = std::fs::OpenOptions::new().write(true).open(path).ok()?;
    // SAFETY: `file` is an open descriptor for the duration of the calls.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        return None;
    }
    let cut = file.set_len(offset).is_ok().then_some(offset);
    // SAFETY: as above.
    unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_UN) };
    cut
}

/// The claims file of a folder ([module docs](self)).
pub struct Claims {
    file: File,
}

/// A worker's hold on one case: let go on drop, marked done if recorded.
pub struct Claim<'a> {
    claims: &'a Claims,
    index: u64,
    /// Set once the case's record is written.
    pub recorded: bool,
}

impl Claims {
    /// Opens (or creates) `records/claims`.
    pub fn open(records: &Path) -> std::io::Result<Self> {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(records.join("claims"))?;
        Ok(Self { file })
    }

    fn lock(&self, index: u64, kind: libc::c_int) -> bool {
        // SAFETY: a zeroed flock is a valid value of the C struct.
        let mut l: libc::flock = unsafe { std::mem::zeroed() };
        l.l_type = kind as libc::c_short;
        l.l_whence = libc::SEEK_SET as libc::c_short;
        l.l_start = index as libc::off_t;
        l.l_len = 1;
        // SAFETY: the descriptor is open and `l` a valid flock for the call.
        unsafe { libc::fcntl(self.file.as_raw_fd(), libc::F_OFD_SETLK, &l) == 0 }
    }

    /// The cases marked recorded now: taken before a worker judges the
    /// logs, so that a mark it finds later on a case it found not done is
    /// told apart: set since (another worker recorded the case) or stale
    /// (its record was found torn or refused: the case runs again).
    pub fn snapshot(&self, cases: usize) -> std::io::Result<super::store::Bits> {
        let mut marked = super::store::Bits::new(cases);
        let mut input = BufReader::with_capacity(1 << 16, &self.file);
        let (mut at, mut chunk) = (0u64, vec![0u8; 1 << 16]);
        loop {
            let n = input.read(&mut chunk)?;
            if n == 0 {
                return Ok(marked);
            }
            for (i, m) in chunk[..n].iter().enumerate() {
                if *m != 0 {
                    marked.set(at + i as u64);
                }
            }
            at += n as u64;
        }
    }

    /// Claims case `index`: `None` when another live worker holds it or it
    /// was recorded meanwhile (a mark that is not `stale`).
    pub fn claim(&self, index: u64, stale: bool) -> std::io::Result<Option<Claim<'_>>> {
        if !self.lock(index, libc::F_WRLCK) {
            let e = std::io::Error::last_os_error();
            return match e.raw_os_error() {
                Some(libc::EAGAIN | libc::EACCES) => Ok(None),
                _ => Err(e),
            };
        }
        let claim = Claim { claims: self, index, recorded: false };
        let mut mark = [0u8];
        let n = self.file.read_at(&mut mark, index)?;
        Ok((n == 0 || mark[0] == 0 || stale).then_some(claim))
    }
}

impl Drop for Claim<'_> {
    fn drop(&mut self) {
        if self.recorded {
            let _ = self.claims.file.write_at(&[1], self.index);
        }
        self.claims.lock(self.index, libc::F_UNLCK);
    }
}

/// The whole frames of a folder's logs in case order: one cursor per
/// log and lane, the lowest index first (ties by log name, then lane).
pub struct Records {
    cursors: Vec<(Reader, u32, PathBuf)>,
    heap: BinaryHeap<Reverse<(u64, usize)>>,
    pending: Vec<Option<Frame>>,
    /// Torn tails met, `(log, offset, why)`, once per log.
    pub torn: Vec<(PathBuf, u64, &'static str)>,
    /// Logs that could not be read, and why.
    pub unreadable: Vec<(PathBuf, String)>,
}

impl Records {
    /// The records of the logs that can hold a case of `shard` (every log
    /// for `None`).
    pub fn open(records: &Path, shard: Option<Shard>) -> Self {
        let mut r = Self {
            cursors: Vec::new(),
            heap: BinaryHeap::new(),
            pending: Vec::new(),
            torn: Vec::new(),
            unreadable: Vec::new(),
        };
        for (path, of) in logs(records) {
            if shard.is_some_and(|s| !overlap(s, of)) {
                continue;
            }
            let lanes = match Reader::open(&path) {
                Ok(reader) => reader.lanes.max(1),
                Err(why) => {
                    r.unreadable.push((path, why));
                    continue;
                }
            };
            for lane in 0..lanes {
                if let Ok(reader) = Reader::open(&path) {
                    r.cursors.push((reader, lane, path.clone()));
                    r.pending.push(None);
                    let c = r.cursors.len() - 1;
                    r.advance(c);
                }
            }
        }
        r
    }

    /// Reads cursor `c`'s next frame of its lane into the heap.
    fn advance(&mut self, c: usize) {
        let (reader, lane, path) = &mut self.cursors[c];
        loop {
            match reader.next_frame() {
                Next::Frame(f) if f.lane == *lane => {
                    self.heap.push(Reverse((f.index, c)));
                    self.pending[c] = Some(f);
                    return;
                }
                Next::Frame(_) => {}
                Next::End => return,
                Next::Torn(at, why) => {
                    if !self.torn.iter().any(|(p, _, _)| p == path) {
                        self.torn.push((path.clone(), at, why));
                    }
                    return;
                }
            }
        }
    }

    /// The frames of case `index`, with their logs; frames of lower
    /// indices not taken before (out of order) are dropped.
    pub fn take(&mut self, index: u64) -> Vec<(Frame, PathBuf)> {
        let mut out = Vec::new();
        while let Some(&Reverse((i, c))) = self.heap.peek() {
            if i > index {
                break;
            }
            self.heap.pop();
            if let Some(f) = self.pending[c].take() {
                if i == index {
                    out.push((f, self.cursors[c].2.clone()));
                }
            }
            self.advance(c);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_torn_or_altered_frame_is_told_from_a_whole_one() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("0-of-1.0.log");
        let mut bytes = header(1);
        bytes.extend(frame(3, 0, b"{\"a\":1}"));
        bytes.extend(frame(7, 0, b"{\"b\":2}"));
        std::fs::write(&path, &bytes).unwrap();
        let read = |b: &[u8]| {
            std::fs::write(&path, b).unwrap();
            let mut r = Reader::open(&path).unwrap();
            let mut seen = Vec::new();
            loop {
                match r.next_frame() {
                    Next::Frame(f) => seen.push(f.index),
                    Next::End => return (seen, None),
                    Next::Torn(at, _) => return (seen, Some(at)),
                }
            }
        };
        assert_eq!(read(&bytes), (vec![3, 7], None));
        let second = 12 + HEAD as u64 + 7;
        // Cut anywhere inside the last frame: torn where it starts.
        for cut in [1, 5, HEAD, HEAD + 3] {
            assert_eq!(read(&bytes[..second as usize + cut]), (vec![3], Some(second)), "cut {cut}");
        }
        // A flipped byte of the payload, or of the index.
        for at in [bytes.len() - 2, second as usize + 9] {
            let mut b = bytes.clone();
            b[at] ^= 0x20;
            assert_eq!(read(&b), (vec![3], Some(second)), "byte {at}");
        }
        assert!(Reader::open(dir.path().join("none").as_path()).is_err());
        std::fs::write(dir.path().join("x.log"), b"{}").unwrap();
        assert!(Reader::open(&dir.path().join("x.log")).is_err());
    }

    #[test]
    fn lanes_are_merged_in_case_order() {
        let dir = tempfile::tempdir().unwrap();
        let mut a = header(2);
        for (i, lane) in [(0, 0), (2, 1), (1, 0), (5, 1), (4, 0)] {
            a.extend(frame(i, lane, format!("{i}").as_bytes()));
        }
        std::fs::write(dir.path().join("0-of-2.0.log"), a).unwrap();
        let mut b = header(1);
        for i in [3, 4, 6] {
            b.extend(frame(i, 0, format!("{i}").as_bytes()));
        }
        std::fs::write(dir.path().join("1-of-2.0.log"), b).unwrap();
        let mut r = Records::open(dir.path(), None);
        let got: Vec<usize> = (0..8).map(|i| r.take(i).len()).collect();
        assert_eq!(got, [1, 1, 1, 1, 2, 1, 1, 0]);
        assert!(overlap(Shard { index: 1, count: 2 }, Shard { index: 3, count: 4 }));
        assert!(!overlap(Shard { index: 0, count: 2 }, Shard { index: 3, count: 4 }));
        assert_eq!(parse_name("3-of-8.2.log"), Some((Shard { index: 3, count: 8 }, 2)));
        assert_eq!(parse_name("8-of-8.0.log"), None);
    }
}
