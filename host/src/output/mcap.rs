//! A trace as an MCAP recording: the rows' columns grouped into channels
//! (a [`McapLayout`]), one message per channel per row, in chunks with
//! their message indexes and a summary section, so that Foxglove and
//! PlotJuggler open it and seek in it.
//!
//! Messages are ROS 2 CDR (`cdr`, schemas `ros2msg`), the binary encoding
//! both viewers read without a plug-in: an f64 is its eight IEEE-754 bytes,
//! so a value reads back with the bits the CSV's shortest round-trip text
//! gives, by construction, and writing it costs a copy instead of a float
//! formatting (the trace's cost, `docs/performance.md`). The schema text
//! names each field's unit and meaning in its comment. Chunks are not
//! compressed: that would add work over every byte of a trace already
//! costlier than the goal (`mcap compress` shrinks a file afterwards).
//!
//! Written through an [`AtomicFile`] without seeking (the chunk is built in
//! memory and then written), so a FIFO or a device takes it as a CSV does.

use std::collections::BTreeMap;
use std::io;

use ::mcap::records::{MessageHeader, Metadata};
use ::mcap::write::{NoSeek, WriteOptions, Writer};

use super::AtomicFile;

/// How a field is stored, and what it holds of its column.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FieldKind {
    /// The column's value, `float64`.
    F64,
    /// The column's value, an integer below 2^16 held exactly in an f64, `uint16`.
    U16,
    /// The column's value, an integer below 2^32 held exactly in an f64, `uint32`.
    U32,
    /// One bit of an integer column (the status word), `bool`.
    Bit(u16),
}

impl FieldKind {
    /// The `ros2msg` type and its size (CDR aligns a field to its size).
    fn ros2(self) -> (&'static str, usize) {
        match self {
            FieldKind::F64 => ("float64", 8),
            FieldKind::U16 => ("uint16", 2),
            FieldKind::U32 => ("uint32", 4),
            FieldKind::Bit(_) => ("bool", 1),
        }
    }
}

/// One field of a channel's messages.
#[derive(Clone, Copy, Debug)]
pub struct Field {
    /// The field's name (a trace column's, or a status bit's).
    pub name: &'static str,
    /// The trace column it comes from.
    pub column: usize,
    /// How it is stored.
    pub kind: FieldKind,
    /// Its unit (`m`, `N`, `1` for a bit).
    pub unit: &'static str,
    /// What it is, for the schema's comment.
    pub what: &'static str,
}

/// One channel: a topic, its schema's name and its fields.
#[derive(Clone, Debug)]
pub struct ChannelSpec {
    /// The topic (`/plant`).
    pub topic: &'static str,
    /// The schema's name (`mill_chatter/msg/Plant`).
    pub schema: &'static str,
    /// What a message is, the schema's first comment.
    pub what: &'static str,
    /// The fields, in the schema's order.
    pub fields: Vec<Field>,
}

impl ChannelSpec {
    /// The `ros2msg` schema text: a comment line, then `TYPE NAME  # [UNIT] what`
    /// (a bit's: `# [1] bit N of COLUMN: what`, COLUMN as `columns` names it).
    pub fn schema_text(&self, columns: &[&str]) -> String {
        let mut s = format!("# {}\n", self.what);
        for f in &self.fields {
            let of = match f.kind {
                FieldKind::Bit(b) => format!("bit {b} of {}: ", columns.get(f.column).copied().unwrap_or("?")),
                _ => String::new(),
            };
            s.push_str(&format!("{} {}  # [{}] {of}{}\n", f.kind.ros2().0, f.name, f.unit, f.what));
        }
        s
    }
}

/// The channels of a trace, and the column whose value (in seconds) is
/// each message's log time.
#[derive(Clone, Debug)]
pub struct McapLayout {
    /// The channels.
    pub channels: Vec<ChannelSpec>,
    /// The time column (simulated seconds).
    pub time_column: usize,
}

/// The writer of a trace's MCAP file (the rows' values already checked finite).
pub struct McapSink {
    writer: Writer<NoSeek<AtomicFile>>,
    layout: McapLayout,
    /// The channel ids, in the layout's order.
    ids: Vec<u16>,
    /// One message's bytes, reused.
    buf: Vec<u8>,
    sequence: u32,
}

fn mcap_error(e: ::mcap::McapError) -> io::Error {
    match e {
        ::mcap::McapError::Io(e) => e,
        e => io::Error::other(format!("MCAP: {e}")),
    }
}

/// The CDR header of a little-endian message (representation `CDR_LE`).
const CDR_LE: [u8; 4] = [0, 1, 0, 0];

impl McapSink {
    /// Writes the header, the schemas and channels of `layout` over
    /// `columns`, and each of `metadata` (a name and its pairs) into `file`.
    pub fn create(
        file: AtomicFile,
        columns: &[&str],
        layout: McapLayout,
        metadata: &[(&str, Vec<(String, String)>)],
    ) -> io::Result<Self> {
        let options = WriteOptions::new()
            .profile("")
            .compression(None)
            .disable_seeking(true)
            // A chunk's CRC is fed by every field of every record, a few
            // bytes at a time (7 % of a traced run's profile); the data
            // section's CRC, over whole chunks, covers the same bytes.
            .calculate_chunk_crcs(false)
            .library(concat!("mill-host ", env!("CARGO_PKG_VERSION")));
        let writer = options.create(NoSeek::new(file)).map_err(mcap_error)?;
        let mut me = Self { writer, layout, ids: Vec::new(), buf: Vec::with_capacity(128), sequence: 0 };
        // The metadata first: a metadata record ends a chunk, and the
        // schemas and channels open the first, which the messages then fill.
        for (name, pairs) in metadata {
            me.metadata(name, pairs)?;
        }
        for c in &me.layout.channels {
            let text = c.schema_text(columns);
            let schema = me.writer.add_schema(c.schema, "ros2msg", text.as_bytes()).map_err(mcap_error)?;
            me.ids.push(me.writer.add_channel(schema, c.topic, "cdr", &BTreeMap::new()).map_err(mcap_error)?);
        }
        Ok(me)
    }

    /// A metadata record `name` of these pairs.
    pub fn metadata(&mut self, name: &str, pairs: &[(String, String)]) -> io::Result<()> {
        let metadata = pairs.iter().cloned().collect();
        self.writer.write_metadata(&Metadata { name: name.into(), metadata }).map_err(mcap_error)
    }

    /// One message per channel of a row, logged at its simulated time.
    pub fn row(&mut self, values: &[f64]) -> io::Result<()> {
        // Simulated seconds to ns; a run starts at 0, so this is never negative.
        let log_time = (values[self.layout.time_column] * 1e9).round() as u64;
        for (c, &channel_id) in self.layout.channels.iter().zip(&self.ids) {
            encode(&mut self.buf, &c.fields, values);
            let header = MessageHeader { channel_id, sequence: self.sequence, log_time, publish_time: log_time };
            self.writer.write_to_known_channel(&header, &self.buf).map_err(mcap_error)?;
        }
        self.sequence = self.sequence.wrapping_add(1);
        Ok(())
    }

    /// Writes the summary section and footer; returns the file to commit.
    pub fn finish(mut self) -> io::Result<AtomicFile> {
        self.writer.finish().map_err(mcap_error)?;
        Ok(self.writer.into_inner().into_inner())
    }
}

/// A message of `fields` from a row, ROS 2 CDR little-endian: each field
/// aligned to its size from the end of the 4-byte header.
pub fn encode(buf: &mut Vec<u8>, fields: &[Field], values: &[f64]) {
    buf.clear();
    buf.extend_from_slice(&CDR_LE);
    for f in fields {
        let v = values[f.column];
        let size = f.kind.ros2().1;
        while !(buf.len() - CDR_LE.len()).is_multiple_of(size) {
            buf.push(0);
        }
        match f.kind {
            FieldKind::F64 => buf.extend_from_slice(&v.to_le_bytes()),
            FieldKind::U16 => buf.extend_from_slice(&(v as u16).to_le_bytes()),
            FieldKind::U32 => buf.extend_from_slice(&(v as u32).to_le_bytes()),
            FieldKind::Bit(bit) => buf.push(u8::from((v as u32) & (1 << bit) != 0)),
        }
    }
}

/// The rows of an MCAP trace written with `layout` over `width` columns:
/// each row's values from its channels' messages (one sequence number per
/// row), the bits (derived from the status word) not read back.
pub fn read_rows(bytes: &[u8], layout: &McapLayout, width: usize) -> io::Result<Vec<Vec<f64>>> {
    let mut rows: Vec<Vec<f64>> = Vec::new();
    for m in ::mcap::MessageStream::new(bytes).map_err(mcap_error)? {
        let m = m.map_err(mcap_error)?;
        let Some(c) = layout.channels.iter().find(|c| c.topic == m.channel.topic) else { continue };
        let i = m.sequence as usize;
        if rows.len() <= i {
            rows.resize(i + 1, vec![f64::NAN; width]);
        }
        decode(&m.data, &c.fields, &mut rows[i]).ok_or_else(|| {
            io::Error::other(format!("MCAP: a {} message of {} bytes is short", c.topic, m.data.len()))
        })?;
    }
    Ok(rows)
}

/// [`encode`]'s inverse into `row`; `None` when the message is short.
fn decode(data: &[u8], fields: &[Field], row: &mut [f64]) -> Option<()> {
    let body = data.get(CDR_LE.len()..)?;
    let mut at: usize = 0;
    for f in fields {
        let size = f.kind.ros2().1;
        at = at.next_multiple_of(size);
        let bytes = body.get(at..at + size)?;
        at += size;
        row[f.column] = match f.kind {
            FieldKind::F64 => f64::from_le_bytes(bytes.try_into().ok()?),
            FieldKind::U16 => f64::from(u16::from_le_bytes(bytes.try_into().ok()?)),
            FieldKind::U32 => f64::from(u32::from_le_bytes(bytes.try_into().ok()?)),
            FieldKind::Bit(_) => continue,
        };
    }
    Some(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(name: &'static str, column: usize, kind: FieldKind) -> Field {
        Field { name, column, kind, unit: "m", what: "w" }
    }

    #[test]
    fn cdr_aligns_each_field_to_its_size_after_the_header() {
        let fields = [
            field("s", 1, FieldKind::U16),
            field("a", 0, FieldKind::F64),
            field("b", 1, FieldKind::Bit(2)),
            field("c", 2, FieldKind::U32),
        ];
        let mut buf = Vec::new();
        encode(&mut buf, &fields, &[1.5, 4.0, 7.0]);
        let mut want = CDR_LE.to_vec();
        want.extend([4, 0, 0, 0, 0, 0, 0, 0]);
        want.extend(1.5f64.to_le_bytes());
        want.extend([1, 0, 0, 0]);
        want.extend(7u32.to_le_bytes());
        assert_eq!(buf, want);
    }

    #[test]
    fn a_file_reads_back_with_the_bits_it_was_given_and_an_abandoned_one_is_readable() {
        let layout = McapLayout {
            time_column: 0,
            channels: vec![
                ChannelSpec { topic: "/a", schema: "p/msg/A", what: "a", fields: vec![field("t", 0, FieldKind::F64)] },
                ChannelSpec {
                    topic: "/b",
                    schema: "p/msg/B",
                    what: "b",
                    fields: vec![
                        field("t", 0, FieldKind::F64),
                        field("s", 2, FieldKind::U16),
                        field("x", 1, FieldKind::F64),
                    ],
                },
            ],
        };
        let rows = [[0.0, 0.1 + 0.2, 3.0], [1e-4, -2.6506e-5, 32768.0], [2e-4, f64::MIN_POSITIVE, 0.0]];
        let dir = tempfile::tempdir().unwrap();
        for (name, keep) in [("t.mcap", true), ("u.mcap", false)] {
            let p = dir.path().join(name);
            let meta = [("scenario", vec![("k".to_string(), "v".to_string())])];
            let mut t =
                super::super::TraceWriter::create_mcap(Some(&p), &["t", "x", "s"], layout.clone(), &meta).unwrap();
            for r in &rows {
                t.row(r).unwrap();
            }
            let written = if keep {
                t.finish().unwrap();
                p
            } else {
                t.abandon().unwrap().unwrap()
            };
            let bytes = std::fs::read(&written).unwrap();
            let back = read_rows(&bytes, &layout, 3).unwrap();
            let bits = |r: &[f64]| r.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(back.iter().map(|r| bits(r)).collect::<Vec<_>>(), rows.map(|r| bits(&r)).to_vec());
            let summary = ::mcap::Summary::read(&bytes).unwrap().expect("a summary section");
            assert_eq!(summary.stats.unwrap().message_count, 6);
            assert!(!summary.chunk_indexes.is_empty() && summary.metadata_indexes.len() == 1);
        }
        assert_eq!(super::super::names(dir.path()), ["t.mcap", "u.incomplete.mcap"]);
    }

    #[test]
    fn the_schema_names_each_unit() {
        let c = ChannelSpec {
            topic: "/t",
            schema: "p/msg/T",
            what: "a test",
            fields: vec![Field { name: "y_m", column: 0, kind: FieldKind::F64, unit: "m", what: "height" }],
        };
        assert_eq!(c.schema_text(&["y_m"]), "# a test\nfloat64 y_m  # [m] height\n");
        let bit = ChannelSpec { fields: vec![field("held", 0, FieldKind::Bit(15))], ..c };
        assert_eq!(bit.schema_text(&["status"]), "# a test\nbool held  # [m] bit 15 of status: w\n");
    }
}
