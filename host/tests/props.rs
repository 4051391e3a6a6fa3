//! No panic is reachable from input: property tests over scenario values,
//! scenario text and frame bytes.

use proptest::prelude::*;
use proptest::strategy::ValueTree;

use host::scenario::{Kind, Scenario, KEYS};
use shared::channel::RxCounters;
use shared::devices::AdcFrame;
use shared::wire::{self, ActuatorFrame, SensorFrame, WIRE_MAX};

/// A value for a key: usually in or near its range, sometimes anything.
fn value_for(kind: Kind) -> BoxedStrategy<String> {
    let any_number = prop_oneof![
        any::<f64>().prop_map(|v| format!("{v:e}")),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        any::<i64>().prop_map(|v| v.to_string()),
    ];
    let words = prop_oneof![
        Just("full".to_string()),
        Just("velocity".to_string()),
        Just("\"x\"".to_string()),
        "[a-z:0-9.-]{0,12}",
    ];
    match kind {
        Kind::Real { min, max, .. } => {
            let (lo, hi) = (min.max(-1e30), max.min(1e30));
            prop_oneof![4 => (lo..=hi).prop_map(|v| format!("{v:e}")), 1 => any_number, 1 => words].boxed()
        }
        Kind::Integer { min, max, .. } => {
            prop_oneof![4 => (min..=max.min(1 << 40)).prop_map(|v| v.to_string()), 1 => any_number, 1 => words].boxed()
        }
        Kind::Choice { words: w, .. } => {
            let w: Vec<String> = w.iter().map(|s| s.to_string()).collect();
            prop_oneof![4 => proptest::sample::select(w), 1 => words].boxed()
        }
        Kind::Range { .. } => prop_oneof![
            (-100.0f64..100.0, 0.0f64..100.0, 1usize..5).prop_map(|(a, d, n)| format!("\"{a}:{}:{n}\"", a + d)),
            words
        ]
        .boxed(),
        Kind::Matrix { .. } => prop_oneof![
            4 => proptest::collection::vec(proptest::collection::vec(-2.0f64..2.0, 1..4), 1..4).prop_map(|rows| {
                let rows: Vec<String> = rows
                    .iter()
                    .map(|r| format!("[{}]", r.iter().map(|x| format!("{x:e}")).collect::<Vec<_>>().join(", ")))
                    .collect();
                format!("[{}]", rows.join(", "))
            }),
            1 => any_number,
            1 => words
        ]
        .boxed(),
        Kind::Signals { .. } => prop_oneof![
            4 => proptest::sample::subsequence(vec!["\"y_m\"", "\"ydd_m_s2\"", "\"x_m\"", "\"xdd_m_s2\""], 0..4)
                .prop_map(|v| format!("[{}]", v.join(", "))),
            1 => words
        ]
        .boxed(),
        // A path: files that do not exist, or folders.
        Kind::LawFile { .. } => {
            prop_oneof![Just("\"/nonexistent/law.toml\"".to_string()), Just("\"/\"".to_string()), words].boxed()
        }
        // Inline tables: gains at times in and out of order, or a missing law file.
        Kind::Schedule { .. } => prop_oneof![
            4 => (0.0f64..3.0, -1e8f64..1e8).prop_map(|(at, g)| format!("[{{ at_s = {at:e}, gain = {g:e} }}]")),
            1 => Just("[{ at_s = 0.1, law_file = \"/nonexistent/law.toml\" }]".to_string()),
            1 => words
        ]
        .boxed(),
    }
}

fn sets() -> impl Strategy<Value = Vec<String>> {
    let one =
        (0..KEYS.len()).prop_flat_map(|i| value_for(KEYS[i].kind).prop_map(move |v| format!("{}={v}", KEYS[i].name)));
    proptest::collection::vec(one, 1..4)
}

/// The value generator reaches the model builder often, not only the parser.
#[test]
fn most_generated_scenarios_reach_the_model() {
    let mut runner = proptest::test_runner::TestRunner::default();
    let mut loaded = 0;
    for _ in 0..200 {
        let v = sets().new_tree(&mut runner).unwrap().current();
        loaded += u32::from(Scenario::load(None, &v).is_ok());
    }
    assert!(loaded > 60, "{loaded} of 200 loaded");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]

    /// Loading, building the model and designing the controller return
    /// values or errors, never panic, never NaN in what they accept.
    #[test]
    fn scenario_values_never_panic(sets in sets()) {
        if let Ok(mut sc) = Scenario::load(None, &sets) {
            sc.duration_s = sc.duration_s.min(1e-3);
            if let Ok(model) = host::sim::build_model(&sc.plant) {
                prop_assert!(model.modal.omega2_rad_s.is_finite() && model.gap.steady().forces.y_n.is_finite());
                let _ = host::design::design(&sc, &model);
            }
        }
    }

    #[test]
    fn scenario_text_never_panics(chars in proptest::collection::vec(proptest::sample::select(
        "[]abcmilsx_.=\" 0123456789e+-\n#".chars().collect::<Vec<char>>()), 0..80)) {
        let text: String = chars.into_iter().collect();
        let mut sc = Scenario::default();
        let _ = sc.apply_toml(&format!("[mill]\n{text}"), "prop.toml");
        let _ = sc.apply_toml(&text, "prop.toml");
    }

    #[test]
    fn frame_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..80)) {
        let _ = wire::decode::<SensorFrame>(&bytes);
        let _ = wire::decode::<ActuatorFrame>(&bytes);
        if bytes.len() >= 18 {
            let mut adc = [0u8; 18];
            adc.copy_from_slice(&bytes[..18]);
            let _ = AdcFrame::decode(&adc);
        }
    }

    #[test]
    fn every_frame_round_trips(seq in any::<u32>(), tick in any::<u64>(), status in any::<u16>(),
                               adc in proptest::array::uniform18(any::<u8>()),
                               dac in proptest::array::uniform3(any::<u8>()), exec_ns in any::<u32>(),
                               rx in proptest::array::uniform4(any::<u32>())) {
        let mut buf = [0u8; WIRE_MAX];
        let s = SensorFrame { seq, tick, status: shared::wire::SensorStatus::from_bits_retain(status), adc };
        let n = wire::encode(&s, &mut buf).unwrap();
        prop_assert_eq!(wire::decode::<SensorFrame>(&buf[..n]), Ok(s));
        let rx = RxCounters { missing: rx[0], corrupt: rx[1], duplicate: rx[2], late: rx[3] };
        let a = ActuatorFrame { seq, tick, status: shared::wire::BoardStatus::from_bits_retain(status), dac, exec_ns, rx };
        let n = wire::encode(&a, &mut buf).unwrap();
        prop_assert_eq!(wire::decode::<ActuatorFrame>(&buf[..n]), Ok(a));
    }
}
