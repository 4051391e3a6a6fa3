//! Switching and retuning the board's law at a tick boundary
//! (`[[controller.schedule]]`, `docs/control.md`): one digest on every
//! process rung, and a bad retune refused by `mill-firmware` with the
//! running law going on.

use host::link::{EndpointKind, FirmwareProcess, LinkChoice, Pacing, ProcessOptions, RetuneAck, Transport};
use host::sim::{simulate, simulate_inproc};
use ipc::WaitMode;
use shared::control::{Field, LawParams};
use tests::{serial, Prefix};

/// The default scenario, 0.3 s, velocity feedback retuned at 0.1 s (gain)
/// and switched at 0.2 s to a law file's law.
fn scheduled() -> host::scenario::Scenario {
    let dir = tempfile::tempdir().unwrap().keep();
    let law = dir.join("law.toml");
    std::fs::write(&law, "inputs = [\"y_m\"]\na = [[0.5]]\nb = [[1.0]]\nc = [[-0.5]]\nd = [[1.0]]\ngain = -2e8\n")
        .unwrap();
    let toml = format!(
        "[sim]\nduration_s = 0.3\n[controller]\nlaw = \"velocity\"\n\
         [[controller.schedule]]\nat_s = 0.1\ngain = 1e7\n\
         [[controller.schedule]]\nat_s = 0.2\nlaw_file = {:?}\n",
        law.display().to_string()
    );
    let mut sc = host::scenario::Scenario::default();
    sc.apply_toml(&toml, "scheduled.toml").unwrap();
    sc
}

fn process(prefix: &Prefix, endpoint: EndpointKind) -> ProcessOptions {
    ProcessOptions {
        endpoint,
        pacing: Pacing::Lockstep,
        wait: WaitMode::Poll,
        prefix: prefix.0.clone(),
        ..ProcessOptions::default()
    }
}

#[test]
fn a_scheduled_run_has_one_digest_in_process_over_iceoryx2_and_a_socket() {
    let _g = serial();
    let sc = scheduled();
    let inproc = simulate_inproc(&sc, None).unwrap();
    // Without the schedule the trace (and so the digest) is another.
    let mut plain = sc.clone();
    plain.controller.schedule.clear();
    assert_ne!(simulate_inproc(&plain, None).unwrap().digest, inproc.digest);
    let prefix = Prefix::unique();
    for endpoint in [EndpointKind::Iceoryx2, EndpointKind::Uds] {
        let run = simulate(&sc, &LinkChoice::Process(process(&prefix, endpoint)), None).expect("process run");
        assert_eq!(run.digest, inproc.digest, "{endpoint:?}");
    }
}

#[test]
fn mill_firmware_refuses_a_bad_retune_and_goes_on_with_its_law() {
    let _g = serial();
    let sc = scheduled();
    let model = host::sim::build_model(&sc.plant).unwrap();
    let design = host::design::design(&sc, &model).unwrap();
    let prefix = Prefix::unique();
    for endpoint in [EndpointKind::Iceoryx2, EndpointKind::Uds] {
        let (mut fw, _) = FirmwareProcess::start(&design.board, &sc, &process(&prefix, endpoint)).unwrap();
        let law = design.board.law.law;
        assert_eq!(fw.retune(&law.with_gain(f32::NAN)).unwrap(), RetuneAck::Refused { field: Field::VelocityGain });
        // A law as data whose C is longer than its A: the wrong size.
        let schedule = host::design::schedule(&sc, &design).unwrap();
        let LawParams::Lti(mut lti) = schedule[1].law else { panic!("the second entry is a law file's") };
        if let shared::control::LtiForm::StateSpace { c, .. } = &mut lti.form {
            *c = shared::control::lti::Entries::from_slice(&[c.as_slice(), &[1.0]].concat()).unwrap();
        }
        assert_eq!(fw.retune(&LawParams::Lti(lti)).unwrap(), RetuneAck::Refused { field: Field::LtiShape });
        let mut gained = design.board;
        gained.law.law = law.with_gain(1e7);
        assert_eq!(
            fw.retune(&gained.law.law).unwrap(),
            RetuneAck::Retuned { crc: firmware::stream::config_crc(&gained) },
            "{endpoint:?}: the running law took the good retune after the bad ones"
        );
        fw.close().unwrap();
    }
}

/// A real-time run over iceoryx2 retuned from Python (`examples/retune.py`):
/// a new gain acknowledged with the board's CRC and in the trace from its
/// tick on, bumpless; a non-finite law and one beyond the board's capacity
/// refused, counted in the summary, the running law going on.
#[test]
fn a_realtime_run_is_retuned_from_python_and_a_bad_retune_is_refused() {
    let _g = serial();
    if !tests::python_iceoryx2_or_skip() {
        return;
    }
    let prefix = Prefix::unique();
    let dir = tempfile::tempdir().unwrap();
    let nan = dir.path().join("nan.toml");
    std::fs::write(&nan, "inputs = [\"y_m\"]\na = [[nan]]\nb = [[1.0]]\nc = [[1.0]]\n").unwrap();
    let big = dir.path().join("big.toml");
    let rows = |r: usize, c: usize| format!("[{}]", vec![format!("[{}]", vec!["0.0"; c].join(", ")); r].join(", "));
    std::fs::write(
        &big,
        format!("inputs = [\"y_m\"]\na = {}\nb = {}\nc = {}\n", rows(17, 17), rows(17, 1), rows(1, 17)),
    )
    .unwrap();
    let trace = dir.path().join("trace.csv");
    let host = std::process::Command::new(tests::binary("mill-host"))
        .args(["simulate", "--link", "ipc", "--pacing", "realtime", "--ipc-prefix", &prefix.0, "--run-id", "retuned"])
        .args(["--out", trace.to_str().unwrap()])
        .args(["--set", "controller.law=velocity", "--set", "controller.retune=on", "--set", "sim.duration_s=8"])
        .args(["--set", "link.max_overruns=1000000", "--set", "link.watchdog_periods=100000"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/retune.py");
    let retune = |what: &[&str]| {
        let out = std::process::Command::new("python3")
            .arg(&script)
            .args(["--prefix", &prefix.0, "--run-id", "retuned", "--timeout", "30"])
            .args(what)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        let answer: serde_json::Value = serde_json::from_str(text.trim())
            .unwrap_or_else(|_| panic!("retune.py {what:?}: {text}{}", String::from_utf8_lossy(&out.stderr)));
        (out.status.code(), answer)
    };
    let (code, good) = retune(&["--gain", "1.25e7"]);
    assert_eq!(code, Some(0), "{good}");
    let (code, bad) = retune(&["--law", nan.to_str().unwrap()]);
    assert_eq!((code, &bad["accepted"]), (Some(1), &serde_json::json!(false)), "{bad}");
    assert!(bad["reason"].as_str().unwrap().contains("not finite"), "{bad}");
    let (code, bad) = retune(&["--law", big.to_str().unwrap()]);
    assert_eq!(code, Some(1), "{bad}");
    assert!(bad["reason"].as_str().unwrap().contains("order 17"), "{bad}");
    assert_eq!(bad["refused_so_far"], 2);
    let ran = host.wait_with_output().unwrap();
    assert!(ran.status.success(), "host: {}", String::from_utf8_lossy(&ran.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&ran.stdout).unwrap();
    assert_eq!(summary["retunes"], serde_json::json!({ "accepted": 1, "refused": 2 }), "{summary}");

    // The trace: law_crc changes once, at the acknowledged tick, to the
    // acknowledged CRC; the command's step there within the rate limit.
    let text = std::fs::read_to_string(&trace).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (crc, cmd) = (col("law_crc"), col("u_cmd_n"));
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap()).collect()).collect();
    let switches: Vec<usize> = (1..rows.len()).filter(|&k| rows[k][crc] != rows[k - 1][crc]).collect();
    let tick = good["tick"].as_u64().unwrap() as usize;
    assert_eq!(switches, [tick], "one switch, at the acknowledged tick");
    let acked = u32::from_str_radix(good["crc"].as_str().unwrap(), 16).unwrap();
    assert_eq!(rows[tick][crc], f64::from(acked));
    let step = (rows[tick][cmd] - rows[tick - 1][cmd]).abs();
    assert!(step <= 1e10 * 1e-4, "a step of {step} N at the switch");
}
