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
