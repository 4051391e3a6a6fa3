//! Laws as data from the command line: every bad input exits 2 before any
//! work, in one line naming the key or entry and what is allowed; and what
//! `linearize` and `law export` write.

use super::{bad_input, mill, ok_json};

#[test]
fn every_bad_law_is_refused_naming_its_key_or_entry() {
    let sim = |sets: &[&str]| -> Vec<String> {
        let mut v: Vec<String> = vec!["simulate".into(), "--set".into(), "controller.law=lti".into()];
        for s in sets {
            v.push("--set".into());
            v.push((*s).into());
        }
        v
    };
    let one = [
        "controller.lti.inputs=[\"y_m\"]",
        "controller.lti.a=[[0.5]]",
        "controller.lti.b=[[1.0]]",
        "controller.lti.c=[[1.0]]",
    ];
    let with = |extra: &[&str]| -> Vec<String> {
        let mut s: Vec<&str> = one.to_vec();
        s.extend_from_slice(extra);
        sim(&s)
    };
    let cases: Vec<(Vec<String>, &str)> = vec![
        (sim(&[]), "controller.law = lti: needs controller.lti.a, b, c"),
        (with(&["controller.lti.a=[[nan]]"]), "controller.lti.a[0][0] = NaN: must be finite"),
        (with(&["controller.lti.a=[[0.5, 1.0]]"]), "controller.lti.a is 1 × 2: must be 1 × 1 (n × n)"),
        (with(&["controller.lti.b=[[1.0, 2.0]]"]), "controller.lti.b is 1 × 2: must be 1 × 1"),
        (with(&["controller.lti.d=[[1.0, 2.0]]"]), "controller.lti.d is 1 × 2: must be 1 × 1"),
        (
            with(&["controller.lti.dt=2e-4"]),
            "controller.lti.dt = 0.0002: the law's sample time must be the control period",
        ),
        (
            with(&["controller.lti.inputs=[\"z_m\"]"]),
            "controller.lti.inputs: \"z_m\" is not a measurement: must be one of y_m, ydd_m_s2, x_m, xdd_m_s2",
        ),
        (with(&["controller.lti.inputs=[\"y_m\", \"y_m\"]"]), "controller.lti.inputs: y_m is named twice"),
        (with(&["controller.lti.a=\"big\""]), "controller.lti.a = \"big\": must be an array of rows of numbers"),
        (with(&["controller.lti.gain=inf"]), "controller.lti.gain = inf: must be in"),
        (
            with(&["controller.lti.sos=[[1, 0, 0, 1, 0, 0]]"]),
            "controller.lti: give a, b, c (and d) for a state space or sos for sections, not both",
        ),
        (
            sim(&["controller.lti.inputs=[\"y_m\", \"x_m\"]", "controller.lti.sos=[[1, 0, 0, 1, 0, 0]]"]),
            "controller.lti.inputs: second-order sections take one input, got 2",
        ),
        (
            sim(&["controller.lti.inputs=[\"y_m\"]", "controller.lti.sos=[[1, 0, 0, 0, 0.5, 0]]"]),
            "controller.lti.sos[0][3] = 0: a0 must be nonzero",
        ),
        (
            sim(&["controller.lti.inputs=[\"y_m\"]", "controller.lti.sos=[[1, 0, 0, 1, 0]]"]),
            "controller.lti.sos[0] has 5 entries",
        ),
        (
            sim(&["controller.law_file=/nonexistent/law.toml"]),
            "controller.law_file = /nonexistent/law.toml: cannot read /nonexistent/law.toml: no such file or directory",
        ),
    ];
    for (args, needle) in cases {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        bad_input(&args, needle);
    }
    // Order beyond capacity, and a law file with a key it may not hold.
    let dir = tempfile::tempdir().unwrap();
    let n = 17;
    let rows = |r: usize, c: usize| format!("[{}]", vec![format!("[{}]", vec!["0.0"; c].join(", ")); r].join(", "));
    let big = dir.path().join("big.toml");
    std::fs::write(&big, format!("inputs = [\"y_m\"]\na = {}\nb = {}\nc = {}\n", rows(n, n), rows(n, 1), rows(1, n)))
        .unwrap();
    bad_input(
        &["simulate", "--set", &format!("controller.law_file={}", big.display())],
        "controller.lti.a: order 17 exceeds the board's capacity of 16 states",
    );
    let odd = dir.path().join("odd.toml");
    std::fs::write(&odd, "inputs = [\"y_m\"]\nlaw = \"velocity\"\n").unwrap();
    bad_input(
        &["simulate", "--set", &format!("controller.law_file={}", odd.display())],
        "unknown key `law` in a law file",
    );
}

#[test]
fn linearize_and_export_write_what_the_scenario_reads() {
    let dir = tempfile::tempdir().unwrap();
    let plant = dir.path().join("plant.json");
    let out = mill(&["linearize", "--out", plant.to_str().unwrap(), "--set", "actuator.kind=hydraulic"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let p: serde_json::Value = serde_json::from_slice(&std::fs::read(&plant).unwrap()).unwrap();
    // The hydraulic cylinder has two states, its delay one queued command.
    let states: Vec<&str> = p["discrete"]["states"].as_array().unwrap().iter().map(|s| s.as_str().unwrap()).collect();
    assert!(states.contains(&"actuator_force_rate_n_s"), "{states:?}");
    assert_eq!(p["discrete"]["A"].as_array().unwrap().len(), states.len());
    assert_eq!(p["discrete"]["C"].as_array().unwrap().len(), 4);
    assert_eq!(p["loop"]["actuator"], "hydraulic");
    let names: Vec<&str> =
        p["discrete"]["outputs"].as_array().unwrap().iter().map(|o| o["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["y_m", "ydd_m_s2", "x_m", "xdd_m_s2"]);
    // An output over the law file it reads is refused; a built-in exported runs.
    let law = dir.path().join("velocity.toml");
    let out = mill(&["law", "export", "velocity", "--out", law.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s = ok_json(&[
        "simulate",
        "--set",
        &format!("controller.law_file={}", law.display()),
        "--set",
        "sim.duration_s=0.05",
    ]);
    assert_eq!(s["controller"]["law"], "lti");
    assert_eq!(s["controller"]["lti"]["order"], 3);
    assert_eq!(s["controller"]["margins"]["closed_loop_stable"], true);
    let out = mill(&[
        "law",
        "export",
        "velocity",
        "--out",
        law.to_str().unwrap(),
        "--set",
        &format!("controller.law_file={}", law.display()),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    bad_input(&["law", "export", "lti"], "law export lti: must be a built-in law");
}
