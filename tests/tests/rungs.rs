//! A law as data on every rung: one law file gives one trace digest
//! in-process, over iceoryx2, over a Unix socket, on the board image under
//! QEMU and on its USART through a pty, each rung confirming the CRC of the
//! configuration the host computed; and a law whose output goes non-finite
//! puts the board in its safe state, with no NaN written anywhere.
//!
//! The QEMU rungs are skipped with a message when QEMU or the thumb target
//! is missing, unless `MILL_REQUIRE_QEMU` is set (then they fail). The tests
//! take one lock: QEMU, the firmware process and the host each want a core.

use std::process::Command;

use host::link::{EndpointKind, LinkChoice, ProcessOptions, SerialOptions};
use host::scenario::Scenario;
use host::sim::{simulate, simulate_inproc, RunSummary};
use shared::wire::BoardStatus;
use tests::laws::LawFile;
use tests::{binary, qemu_or_skip, scenario, serial, Prefix};

/// The jump case (`force.b7=1.87e16`).
const JUMP: &str = "force.b7=1.87e16";

/// The velocity law the host designs for the jump case, exported as a law
/// file (observer and gain as one state space: `host::lti::LinearLaw`).
fn velocity_law() -> LawFile {
    let sc = scenario(&[JUMP, "controller.law=velocity"]);
    let model = host::sim::build_model(&sc.plant).expect("the plant");
    let design = host::design::design(&sc, &model).expect("the design");
    LawFile::of(&design.board.law.law, "the designed velocity law of the jump case")
}

/// The CRC of the board configuration the host designs for `sc`.
fn host_crc(sc: &Scenario) -> u32 {
    let model = host::sim::build_model(&sc.plant).expect("the plant");
    firmware::stream::config_crc(&host::design::design(sc, &model).expect("the design").board)
}

#[test]
fn one_law_as_data_gives_one_digest_and_one_crc_on_every_rung() {
    let _g = serial();
    let law = velocity_law();
    // It damps: the resonance of the jump case, with the law and without.
    let long = |set: &str| simulate_inproc(&scenario(&[JUMP, "sim.duration_s=0.5", set]), None).unwrap();
    let (with, without) = (long(&law.set()), long("controller.law=off"));
    eprintln!(
        "y amplitude over 0.5 s: {:.3e} m with the law, {:.3e} m without",
        with.y.amplitude(),
        without.y.amplitude()
    );
    assert!(with.y.amplitude() < 0.5 * without.y.amplitude(), "the exported law damps");

    // 500 ticks: the serial rung over a pty takes about 1 ms a tick.
    let sc = scenario(&[JUMP, "sim.duration_s=0.05", &law.set()]);
    assert_eq!(sc.controller.law, shared::control::LawKind::Lti);
    let crc = host_crc(&sc);
    let inproc = simulate_inproc(&sc, None).unwrap();
    let check = |name: &str, run: RunSummary| {
        assert_eq!(run.digest, inproc.digest, "{name}: the in-process digest");
        assert_eq!(run.samples, inproc.samples, "{name}: rows");
        assert_eq!(run.link.and_then(|l| l.config_crc), Some(crc), "{name}: the CRC the board confirmed");
        eprintln!("{name}: digest {} and config CRC {crc:08x}", run.digest);
    };
    let prefix = Prefix::unique();
    for endpoint in [EndpointKind::Iceoryx2, EndpointKind::Uds] {
        let o = ProcessOptions { endpoint, prefix: prefix.0.clone(), ..ProcessOptions::default() };
        check(&format!("{endpoint:?}"), simulate(&sc, &LinkChoice::Process(o), None).expect("process run"));
    }
    // The law at the board's capacity (1,380 bytes of configuration) too.
    let capacity = LawFile::states_at_capacity();
    let big = scenario(&[JUMP, "sim.duration_s=0.02", &capacity.set()]);
    let (big_crc, big_inproc) = (host_crc(&big), simulate_inproc(&big, None).unwrap());
    for endpoint in [EndpointKind::Iceoryx2, EndpointKind::Uds] {
        let o = ProcessOptions { endpoint, prefix: prefix.0.clone(), ..ProcessOptions::default() };
        let run = simulate(&big, &LinkChoice::Process(o), None).expect("process run at capacity");
        assert_eq!(run.digest, big_inproc.digest, "{endpoint:?}: 16 states on 4 inputs");
        assert_eq!(run.link.and_then(|l| l.config_crc), Some(big_crc), "{endpoint:?}: 16 states on 4 inputs");
    }
    if !qemu_or_skip() {
        return;
    }
    check("qemu", simulate(&sc, &LinkChoice::Qemu, None).expect("run over qemu"));
    let run = simulate(&big, &LinkChoice::Qemu, None).expect("run over qemu at capacity");
    assert_eq!((run.digest, run.link.and_then(|l| l.config_crc)), (big_inproc.digest.clone(), Some(big_crc)));
    let image = host::link::qemu::board_image().expect("board image");
    let (mut qemu, pty) = host::link::qemu::spawn_usart(&image, "quiet").expect("QEMU on the USART");
    let run = simulate(&sc, &LinkChoice::Serial(SerialOptions { device: pty, baud: 115_200 }), None);
    let _ = qemu.kill();
    let _ = qemu.wait();
    check("serial", run.expect("run over the pty"));
}

/// x_{k+1} = 1.5 x_k + y_k (unstable, which a law may be): x grows until
/// it overflows f32 some hundred ticks in, the force at its limit by then.
const DIVERGING: &str = "inputs = [\"y_m\"]\ngain = 1e11\na = [[1.5]]\nb = [[1.0]]\nc = [[1.0]]\nd = [[0.0]]\n";

/// `mill-host simulate --link LINK` of the diverging law: the summary and
/// the trace's text.
fn diverging_run(link: &str) -> (String, String) {
    let law = LawFile::write(DIVERGING);
    let out = law.path.with_file_name("trace.csv");
    let run = Command::new(binary("mill-host"))
        .args(["simulate", "--link", link, "--set", JUMP, "--set", "sim.duration_s=0.1", "--set", &law.set(), "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{link}: {err}");
    (String::from_utf8_lossy(&run.stdout).to_string(), std::fs::read_to_string(&out).expect("the trace"))
}

/// What a diverging run must show: the bit seen, the fault latched from
/// that tick on, the command at zero before the end, no NaN or infinity.
fn assert_safe_state(link: &str, summary: &str, trace: &str) {
    for (what, text) in [("summary", summary), ("trace", trace)] {
        let lower = text.to_lowercase();
        let bad = lower.split(|c: char| !c.is_ascii_alphanumeric()).find(|w| ["nan", "inf", "infinity"].contains(w));
        assert!(bad.is_none(), "{link}: a non-finite number ({bad:?}) in the {what}");
    }
    let mut lines = trace.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("no column {name}"));
    let (status, command) = (col("status"), col("u_cmd_n"));
    let rows: Vec<(u16, f64)> = lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            (v[status].parse::<f64>().unwrap() as u16, v[command].parse().unwrap())
        })
        .collect();
    let diverged = BoardStatus::LAW_DIVERGED.bits();
    let first = rows.iter().position(|r| r.0 & diverged != 0).unwrap_or_else(|| panic!("{link}: LAW_DIVERGED seen"));
    assert!(rows[first..].iter().all(|r| r.0 & BoardStatus::FAULT.bits() != 0), "{link}: the fault latches");
    assert!(rows[..first].iter().any(|r| r.1 != 0.0), "{link}: a force before the divergence");
    let zero = rows[first..].iter().position(|r| r.1 == 0.0).expect("the command reaches zero") + first;
    assert!(rows[zero..].iter().all(|r| r.1 == 0.0), "{link}: and stays there");
    eprintln!("{link}: diverged at row {first} of {}, command zero from row {zero}", rows.len());
    let json: serde_json::Value = serde_json::from_str(summary).expect("the summary is JSON");
    let seen = json["status_seen"].as_u64().expect("status_seen") as u16;
    assert!(seen & diverged != 0 && seen & BoardStatus::FAULT.bits() != 0, "{link}: the summary's status {seen}");
}

#[test]
fn a_diverging_law_puts_the_board_in_its_safe_state_with_no_nan_written() {
    let _g = serial();
    let (summary, trace) = diverging_run("inproc");
    assert_safe_state("inproc", &summary, &trace);
    if !qemu_or_skip() {
        return;
    }
    let (q_summary, q_trace) = diverging_run("qemu");
    assert_safe_state("qemu", &q_summary, &q_trace);
    assert_eq!(q_trace, trace, "the board image's trace is the in-process one");
}
