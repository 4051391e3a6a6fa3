//! What a run's MCAP trace holds (`--trace-format mcap`): the trace's
//! columns grouped into channels ([`layout`]), the scenario as a metadata
//! record (every key's value, as `--set` takes it back) and the run's
//! summary as another ([`summary_metadata`]), the board's counts among it.

use std::io;
use std::path::Path;

use super::closed_loop::TraceRow;
use super::run::RunSummary;
use crate::output::{ChannelSpec, Field, FieldKind, McapLayout};
use crate::scenario::{Scenario, KEYS};

/// The status word's bits as the `/status` channel's booleans: its name,
/// the bit, what it says. `BoardStatus` bits 0–9, `HostStatus` 14–15 (a
/// test checks this against both).
pub const STATUS_BITS: [(&str, u16, &str); 12] = [
    ("fault", 0, "the board latched a fault (safe state)"),
    ("adc_crc", 1, "the last ADC frame failed its CRC"),
    ("adc_stale", 2, "the last ADC frame was stale"),
    ("adc_range", 3, "a channel was at full scale"),
    ("limited", 4, "the command was clipped by a limit"),
    ("active", 5, "the law is ramped in"),
    ("ext_fault", 6, "the interlock or the amplifier's fault contact was seen"),
    ("adc_stuck", 7, "the sensor samples are frozen"),
    ("chatter", 8, "the chatter detector is on"),
    ("law_diverged", 9, "the law's output or state went non-finite"),
    ("zeroed", 14, "the amplifier's watchdog forced zero force"),
    ("held", 15, "no usable actuator frame: the amplifier held the last command"),
];

/// The column of `name` in [`TraceRow::COLUMNS`] (and `law_crc` after them).
fn column(name: &str) -> usize {
    TraceRow::COLUMNS.iter().position(|c| *c == name).unwrap_or(TraceRow::COLUMNS.len())
}

fn f64_field(name: &'static str, unit: &'static str, what: &'static str) -> Field {
    Field { name, column: column(name), kind: FieldKind::F64, unit, what }
}

/// The channels of a run's trace: `/plant` (the state), `/measurements`
/// (what the board reads), `/commands` (the command and the force it gave),
/// `/status` (the status word, its bits, the active law's CRC when the
/// trace has that column). Each message starts with its tick's `t_s`.
pub fn layout(law_crc: bool) -> McapLayout {
    let t = || f64_field("t_s", "s", "simulated time of the tick");
    let channel = |topic, schema, what, fields: Vec<Field>| ChannelSpec {
        topic,
        schema,
        what,
        fields: std::iter::once(t()).chain(fields).collect(),
    };
    let mut status = vec![Field {
        name: "status",
        column: column("status"),
        kind: FieldKind::U16,
        unit: "1",
        what: "the board's status bits (0-9) and the host's (14-15) in one word",
    }];
    if law_crc {
        status.push(Field {
            name: TraceRow::LAW_CRC,
            column: TraceRow::COLUMNS.len(),
            kind: FieldKind::U32,
            unit: "1",
            what: "CRC-32 of the configuration the board ran this tick with",
        });
    }
    status.extend(STATUS_BITS.iter().map(|&(name, bit, what)| Field {
        name,
        column: column("status"),
        kind: FieldKind::Bit(bit),
        unit: "1",
        what,
    }));
    McapLayout {
        time_column: column("t_s"),
        channels: vec![
            channel(
                "/plant",
                "mill_chatter/msg/Plant",
                "mill-chatter: the roll's state at a control tick (SI units)",
                vec![
                    f64_field("x_m", "m", "horizontal roll displacement"),
                    f64_field("y_m", "m", "vertical roll displacement"),
                    f64_field("z_m", "m", "entry film thickness"),
                    f64_field("xdot_m_s", "m/s", "horizontal roll velocity"),
                    f64_field("ydot_m_s", "m/s", "vertical roll velocity"),
                ],
            ),
            channel(
                "/measurements",
                "mill_chatter/msg/Measurements",
                "mill-chatter: what the board read at a control tick (SI units)",
                vec![
                    f64_field("y_meas_m", "m", "the displacement probe's vertical displacement"),
                    f64_field("ydd_meas_m_s2", "m/s^2", "the accelerometer's vertical acceleration"),
                ],
            ),
            channel(
                "/commands",
                "mill_chatter/msg/Commands",
                "mill-chatter: the actuator at a control tick (SI units)",
                vec![
                    f64_field("u_cmd_n", "N", "force the amplifier was commanded this tick"),
                    f64_field("u_y_n", "N", "actuator force applied over the period"),
                ],
            ),
            channel("/status", "mill_chatter/msg/Status", "mill-chatter: the statuses at a control tick", status),
        ],
    }
}

/// The CSV text of a run's MCAP trace, byte for byte what the same run
/// writes as CSV (the report reads CSV).
pub fn csv_text(path: &Path) -> io::Result<String> {
    let bytes = std::fs::read(path)?;
    let bad = |why: String| io::Error::other(format!("{}: {why}", path.display()));
    let summary = ::mcap::Summary::read(&bytes).map_err(|e| bad(e.to_string()))?;
    // A run with a schedule has the law's column: its status schema names it.
    let law_crc = summary
        .is_some_and(|s| s.schemas.values().any(|schema| String::from_utf8_lossy(&schema.data).contains(" law_crc ")));
    let mut columns = TraceRow::COLUMNS.to_vec();
    if law_crc {
        columns.push(TraceRow::LAW_CRC);
    }
    let rows = crate::output::read_rows(&bytes, &layout(law_crc), columns.len())?;
    let mut text = format!("{}\n", columns.join(",")).into_bytes();
    for row in rows {
        if row.iter().any(|v| v.is_nan()) {
            return Err(bad("a row without all its channels' messages".into()));
        }
        for (i, &v) in row.iter().enumerate() {
            if i > 0 {
                text.push(b',');
            }
            crate::output::push_f64(&mut text, v);
        }
        text.push(b'\n');
    }
    String::from_utf8(text).map_err(|e| bad(e.to_string()))
}

/// The scenario as metadata: every key that has a value, as a file or a
/// `--set` gives it.
pub fn scenario_metadata(sc: &Scenario) -> Vec<(String, String)> {
    KEYS.iter().filter_map(|k| k.get(sc).map(|v| (k.name.to_string(), v.to_string()))).collect()
}

/// The run's summary as metadata (values exact: `{:?}`), with the
/// counts of the board's receiver and the plant's.
pub fn summary_metadata(s: &RunSummary) -> Vec<(String, String)> {
    let f = &s.faults;
    let mut pairs: Vec<(&str, String)> = vec![
        ("digest", s.digest.clone()),
        ("samples", s.samples.to_string()),
        ("duration_s", format!("{:?}", s.duration_s)),
        ("link", s.link_name.to_string()),
        ("y_amplitude_m", format!("{:?}", s.y.amplitude())),
        ("x_amplitude_m", format!("{:?}", s.x.amplitude())),
        ("poincare_y_spread_m", format!("{:?}", s.y.strobe_spread())),
        ("peak_y_m", format!("{:?}", s.peak_y_m)),
        ("peak_ydot_m_s", format!("{:?}", s.peak_ydot_m_s)),
        ("limit_ydot_m_s", format!("{:?}", s.limit_ydot_m_s)),
        ("valid", s.kinematics_valid().to_string()),
        ("peak_force_n", format!("{:?}", s.peak_force_n)),
        ("peak_command_n", format!("{:?}", s.peak_command_n)),
        ("limited_ticks", s.limited_ticks.to_string()),
        ("status_seen", s.status_seen.to_string()),
        ("held_ticks", f.held_ticks.to_string()),
        ("zeroed_ticks", f.zeroed_ticks.to_string()),
        ("host_rx_missing", f.host_rx.missing.to_string()),
        ("host_rx_corrupt", f.host_rx.corrupt.to_string()),
        ("host_rx_duplicate", f.host_rx.duplicate.to_string()),
        ("host_rx_late", f.host_rx.late.to_string()),
        ("retunes_accepted", s.retunes.accepted.to_string()),
        ("retunes_refused", s.retunes.refused.to_string()),
    ];
    // What the board reports rides on its actuator frames: with none
    // arrived its counts are unknown, and left out.
    if f.board_reported {
        pairs.extend([
            ("fault_ticks", s.fault_ticks.to_string()),
            ("board_rx_missing", f.board_rx.missing.to_string()),
            ("board_rx_corrupt", f.board_rx.corrupt.to_string()),
            ("board_rx_duplicate", f.board_rx.duplicate.to_string()),
            ("board_rx_late", f.board_rx.late.to_string()),
        ]);
    }
    pairs.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::HostStatus;
    use shared::wire::BoardStatus;

    #[test]
    fn the_status_bits_are_the_board_s_and_the_host_s() {
        let board = BoardStatus::all().iter_names().map(|(name, b)| (name.to_lowercase(), b.bits()));
        let host = HostStatus::all().iter_names().map(|(name, b)| (name.to_lowercase(), b.bits()));
        let mut want: Vec<(String, u16)> = board.chain(host).collect();
        want.sort_by_key(|w| w.1);
        let ours: Vec<(String, u16)> = STATUS_BITS.iter().map(|&(n, b, _)| (n.to_string(), 1 << b)).collect();
        assert_eq!(ours, want);
    }

    #[test]
    fn every_column_is_in_one_channel_and_t_s_in_each() {
        let l = layout(true);
        let mut seen: Vec<usize> = l
            .channels
            .iter()
            .flat_map(|c| c.fields.iter().filter(|f| !matches!(f.kind, FieldKind::Bit(_)) && f.name != "t_s"))
            .map(|f| f.column)
            .collect();
        seen.sort_unstable();
        assert_eq!(seen, (1..=TraceRow::COLUMNS.len()).collect::<Vec<_>>());
        assert!(l.channels.iter().all(|c| c.fields[0].name == "t_s" && c.fields[0].column == 0));
        for c in &l.channels {
            for f in &c.fields {
                let name = if f.column < TraceRow::COLUMNS.len() { TraceRow::COLUMNS[f.column] } else { "law_crc" };
                assert!(matches!(f.kind, FieldKind::Bit(_)) || f.name == name, "{}", f.name);
            }
        }
    }
}
