//! The live view (`mill-host simulate --live`): a real-time run over
//! iceoryx2 served over the Foxglove WebSocket protocol to a Python client
//! of it (`tests/live_check.py`), at the stated rate, with the trace's
//! values; the law's gain set as a parameter, applied at a tick boundary
//! and in the trace; the tick's budget as without the view.

use std::io::{BufRead, BufReader, Read};
use std::process::{Child, Command, Stdio};

use serde_json::Value;
use tests::{serial, Prefix};

/// The timing test's real-time budget (`tests/tests/timing.rs`): the share
/// of ticks past the grace period whose answer missed its deadline.
const MAX_OVERRUN_FRACTION: f64 = 0.25;
/// A sample of the view at 500 Hz of simulated time, ns.
const VIEW_PERIOD_NS: u64 = 2_000_000;
const GAIN: f64 = 1.25e7;
/// Real-time runs with the view, as the timing test's healthy build: the
/// hypervisor's gaps can spoil one (`tests/tests/timing.rs`).
const ATTEMPTS: usize = 3;
/// How far above the run without the view the watched run may overrun
/// when the machine is too busy for the budget: the spread of such pairs
/// on a busy two-core machine, the Python viewer's own 30 % of a core
/// among it (measured: up to 19 points, load average 3–6). A view that
/// held the loop up would overrun nearly every tick.
const MARGIN: f64 = 0.20;

/// Whether Python has the `websockets` package; skips with a message if not,
/// unless `MILL_REQUIRE_PYTHON_FOXGLOVE` is set (CI): then it fails.
fn python_websockets_or_skip() -> bool {
    let have = Command::new("python3").args(["-c", "import websockets"]).status().is_ok_and(|s| s.success());
    if !have {
        assert!(
            std::env::var_os("MILL_REQUIRE_PYTHON_FOXGLOVE").is_none(),
            "the websockets Python package is required here (pip install -r examples/requirements-live.txt)"
        );
        eprintln!("skipped: the websockets Python package is not installed (CI installs it)");
    }
    have
}

/// A 3 s real-time run over iceoryx2 with velocity feedback, writing its
/// trace to `trace`, with `extra` arguments.
fn start(prefix: &Prefix, trace: &std::path::Path, extra: &[&str]) -> Child {
    Command::new(tests::binary("mill-host"))
        .args(["simulate", "--link", "ipc", "--pacing", "realtime", "--ipc-prefix", &prefix.0])
        .args(["--out", trace.to_str().unwrap()])
        .args(["--set", "controller.law=velocity", "--set", "sim.duration_s=3", "--set", "link.grace_s=0.1"])
        .args(["--set", "link.max_overruns=1000000", "--set", "link.watchdog_periods=1000000"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The share of the run's ticks past its grace period that overran.
fn overrun_fraction(summary: &Value) -> f64 {
    let t = &summary["timing"];
    t["overruns"].as_f64().unwrap() / (t["ticks"].as_f64().unwrap() - 0.1 * 10_000.0)
}

/// The trace's rows by column name.
fn read_trace(path: &std::path::Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(str::to_string).collect();
    (header, lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect())
}

/// What one run with the view and its viewer gave.
struct Watched {
    /// The client's document (`tests/live_check.py`).
    doc: Value,
    /// The run's JSON summary.
    summary: Value,
    /// The trace's header and rows.
    trace: (Vec<String>, Vec<Vec<f64>>),
    /// The gain parameter's name, from the line with the address.
    parameter: String,
    /// The line that counts what the view served and dropped.
    served: String,
}

/// A real-time run with `--live 127.0.0.1:0`, watched by the Python client
/// from the moment the host prints the address it bound.
fn watch(prefix: &Prefix, dir: &std::path::Path, n: usize) -> Watched {
    let trace = dir.join(format!("live-{n}.csv"));
    let mut host = start(prefix, &trace, &["--live", "127.0.0.1:0"]);
    // The address, once it listens: the first line that names it.
    let mut stderr = BufReader::new(host.stderr.take().unwrap());
    let mut line = String::new();
    let (url, parameter) = loop {
        line.clear();
        assert!(stderr.read_line(&mut line).unwrap() > 0, "the host ended before it listened");
        if let Some(rest) = line.strip_prefix("live: ") {
            let url = rest.split_whitespace().next().unwrap().to_string();
            let parameter = rest.trim_end().rsplit(' ').next().unwrap().trim_end_matches(')').to_string();
            break (url, parameter);
        }
    };
    assert!(url.starts_with("ws://127.0.0.1:") && !url.ends_with(":0"), "{line}");
    let rest = std::thread::spawn(move || {
        let mut s = String::new();
        stderr.read_to_string(&mut s).unwrap();
        s
    });
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("live_check.py");
    let client = Command::new("python3")
        .arg(&script)
        .args(["--url", &url, "--name", &parameter, "--gain", &GAIN.to_string()])
        .args(["--before", "1.0", "--after", "0.5"])
        .output()
        .unwrap();
    let ran = host.wait_with_output().unwrap();
    let rest = rest.join().unwrap();
    assert!(client.status.success(), "live_check.py: {}", String::from_utf8_lossy(&client.stderr));
    assert!(ran.status.success(), "host: {rest}");
    let served = rest.lines().find(|l| l.starts_with("live: ") && l.contains("served")).expect(&rest).to_string();
    Watched {
        doc: serde_json::from_slice(&client.stdout).unwrap(),
        summary: serde_json::from_slice(&ran.stdout).unwrap(),
        trace: read_trace(&trace),
        parameter,
        served,
    }
}

#[test]
fn a_realtime_run_is_served_live_to_a_python_foxglove_client_and_its_gain_retuned_from_it() {
    let _g = serial();
    if !python_websockets_or_skip() {
        return;
    }
    let prefix = Prefix::unique();
    let dir = tempfile::tempdir().unwrap();

    // The same run without the view just before: its overruns, to set
    // beside the view's.
    let plain = || {
        let ran = start(&prefix, &dir.path().join("plain.csv"), &[]).wait_with_output().unwrap();
        assert!(ran.status.success(), "{}", String::from_utf8_lossy(&ran.stderr));
        overrun_fraction(&serde_json::from_slice(&ran.stdout).unwrap())
    };
    let without = plain();
    let w = watch(&prefix, dir.path(), 0);
    let (doc, summary, served) = (&w.doc, &w.summary, &w.served);
    let (header, rows) = &w.trace;
    let parameter = &w.parameter;
    assert_eq!(parameter, "controller.velocity_gain_n_s_m");

    // The view's own count: nothing dropped.
    assert!(served.contains(", 0 dropped"), "{served}");
    // The channels are the MCAP trace's, in ROS 2 CDR.
    let mut topics: Vec<&str> =
        doc["advertised"].as_array().unwrap().iter().map(|c| c["topic"].as_str().unwrap()).collect();
    topics.sort_unstable();
    assert_eq!(topics, ["/commands", "/measurements", "/plant", "/status"]);
    assert!(doc["advertised"].as_array().unwrap().iter().all(|c| c["encoding"] == "cdr"
        && c["schemaEncoding"] == "ros2msg"
        && c["schemaName"].as_str().unwrap().starts_with("mill_chatter/msg/")));

    // The rate, in the messages' own (simulated) time: one every 2 ms, none
    // missing, on every channel.
    let col = |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("{name}"));
    for topic in &topics {
        let messages = doc["messages"][topic].as_array().unwrap_or_else(|| panic!("no {topic} message"));
        assert!(messages.len() >= 500, "{topic}: {} messages in the client's 1.5 s", messages.len());
        let times: Vec<u64> = messages.iter().map(|m| m[0].as_u64().unwrap()).collect();
        for w in times.windows(2) {
            assert_eq!(w[1] - w[0], VIEW_PERIOD_NS, "{topic}: a gap at {} ns", w[0]);
        }
        let rate = (times.len() - 1) as f64 / ((times[times.len() - 1] - times[0]) as f64 * 1e-9);
        assert!((rate - 500.0).abs() < 1e-6, "{topic}: {rate} Hz");
        // The values: the trace's row of the message's tick, bit for bit.
        for m in messages {
            let tick = (m[0].as_u64().unwrap() / 100_000) as usize;
            assert_eq!(tick % 20, 0, "{topic}: a message at tick {tick}");
            let row = &rows[tick];
            for (name, v) in m[1].as_object().unwrap() {
                let Some(c) = header.iter().position(|h| h == name) else { continue };
                let want = if matches!(name.as_str(), "status" | "law_crc") { row[c] as u64 } else { row[c].to_bits() };
                assert_eq!(v.as_u64().unwrap(), want, "{topic}.{name} at tick {tick}");
            }
        }
    }

    // The parameter: read, the bad values refused with a reason each, the
    // good one acknowledged with the gain the board holds (an f32).
    let replies = doc["replies"].as_array().unwrap();
    let reply = |id: &str| replies.iter().find(|r| r["id"] == id).unwrap_or_else(|| panic!("no reply {id}: {doc}"));
    let designed = reply("get")["parameters"][0]["value"].as_f64().unwrap();
    assert_eq!(reply("get")["parameters"][0]["name"].as_str(), Some(parameter.as_str()));
    assert_eq!(reply("set")["parameters"][0]["value"].as_f64().unwrap(), f64::from(GAIN as f32));
    let statuses: Vec<&str> =
        doc["statuses"].as_array().unwrap().iter().map(|s| s["message"].as_str().unwrap()).collect();
    for (why, said) in [("unknown parameter", "no.such.key"), ("must be in [", "1e300"), ("must be a number", "")] {
        assert!(
            statuses.iter().any(|s| s.starts_with("refused") && s.contains(why) && s.contains(said)),
            "{why}: {statuses:?}"
        );
    }
    // A NaN is not JSON: the server refuses the message itself.
    assert!(statuses.len() >= 5, "{statuses:?}");
    let applied = statuses.iter().find(|s| s.contains("applied from tick")).unwrap();
    let tick: usize = applied.split("tick ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    let crc: u64 = applied.split("law_crc ").nth(1).unwrap().trim_end_matches(')').parse().unwrap();
    assert_eq!(summary["retunes"], serde_json::json!({ "accepted": 1, "refused": 0 }), "{summary}");

    // The trace: law_crc changes once, at the acknowledged tick (a boundary:
    // the row of that tick ran the new law), to the acknowledged CRC.
    let law = col("law_crc");
    let changes: Vec<usize> = (1..rows.len()).filter(|&i| rows[i][law] != rows[i - 1][law]).collect();
    assert_eq!(changes, [tick], "{applied}");
    assert_eq!(rows[tick][law] as u64, crc);
    assert_ne!(designed, GAIN);

    // The tick's budget: the view's run (its viewer on the same two cores)
    // within the timing test's real-time budget, or, when the machine is
    // too busy for that budget (the run without the view just before
    // misses it too), within MARGIN of that run; in one of three pairs, as
    // the timing test holds a healthy build.
    let mut pairs = vec![(overrun_fraction(summary), without, served.clone())];
    let met = |&(with, without, _): &(f64, f64, String)| with <= MAX_OVERRUN_FRACTION.max(without + MARGIN);
    while !met(pairs.last().unwrap()) && pairs.len() < ATTEMPTS {
        let without = plain();
        let again = watch(&prefix, dir.path(), pairs.len());
        pairs.push((overrun_fraction(&again.summary), without, again.served));
    }
    for (with, without, served) in &pairs {
        eprintln!(
            "overruns past the grace period: {:.2} % with --live, {:.2} % without; {served}",
            100.0 * with,
            100.0 * without
        );
    }
    assert!(met(pairs.last().unwrap()), "with --live, in each of {} pairs: {pairs:?}", pairs.len());
}

/// `--live` where it cannot apply: one line naming what is wrong and what
/// is allowed, exit 2, nothing written (no run folder, no trace).
#[test]
fn live_is_refused_in_one_line_where_it_cannot_apply() {
    let dir = tempfile::tempdir().unwrap();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let busy = taken.local_addr().unwrap().to_string();
    let cases: [(&[&str], &str); 4] = [
        (&["run", "--live"], "run makes two runs"),
        (&["simulate", "--live", "0.0.0.0:8765", "--out", "t.csv"], "loopback only"),
        (&["simulate", "--live", "8765", "--out", "t.csv"], "give HOST:PORT"),
        (&["simulate", "--live", &busy, "--out", "t.csv", "--report", "r"], "cannot listen"),
    ];
    for (args, why) in cases {
        let out = Command::new(tests::binary("mill-host")).args(args).current_dir(dir.path()).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.starts_with("error: --live ") && err.contains(why) && err.lines().count() == 1, "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?}");
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "a refused run wrote something");
}
