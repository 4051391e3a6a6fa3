//! The FMU's communication step beside the in-process plant period:
//! `cargo bench -p mill-fmu --bench fmu`.
//!
//! One communication step as an importer pays it through the C functions:
//! fmi2SetReal (u_cmd_y, the commanded force, through the actuator model),
//! fmi2DoStep (one control period), fmi2GetReal (the state and the two
//! measured channels). The plant period is
//! `cargo bench -p shared --bench plant`'s (same spec: P2 = 7e4 N, on the
//! steady orbit), in the same run; so is the actuator model's period alone
//! (`ActuatorModel::step`, the default piezo), its share of the FMU step.

use std::hint::black_box;
use std::os::raw::c_uint;

use criterion::{criterion_group, criterion_main, Criterion};
use host::fmu::by_name;
use mill_stand::{fmi2DoStep, fmi2EnterInitializationMode, fmi2ExitInitializationMode, fmi2FreeInstance};
use mill_stand::{fmi2GetReal, fmi2Instantiate, fmi2SetReal, fmi2SetupExperiment, Component, OK};
use shared::devices::{ActuatorConfig, ActuatorModel};
use shared::plant::{Fidelity, Plant, PlantSpec};

const WARM_UP: u64 = 5000;
const PERIOD: f64 = 1e-4;

fn spec(fidelity: Fidelity) -> PlantSpec {
    let mut s = PlantSpec { fidelity, ..PlantSpec::default() };
    s.disturbance.p2_n = 7e4;
    s
}

/// An initialized instance over resources made for it (`sets` baked in).
fn instance(dir: &std::path::Path, sets: &str) -> Component {
    std::fs::write(dir.join("guid.txt"), "bench").unwrap();
    std::fs::write(dir.join("scenario.toml"), "").unwrap();
    std::fs::write(dir.join("sets.txt"), sets).unwrap();
    let uri = std::ffi::CString::new(format!("file://{}", dir.display())).unwrap();
    // SAFETY: NUL-terminated strings that outlive the call; no callbacks
    // (a null pointer is allowed: nothing is logged).
    let c = unsafe { fmi2Instantiate(c"bench".as_ptr(), 1, c"bench".as_ptr(), uri.as_ptr(), std::ptr::null(), 0, 0) };
    assert!(!c.is_null());
    assert_eq!(fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0), OK);
    assert_eq!(fmi2EnterInitializationMode(c), OK);
    assert_eq!(fmi2ExitInitializationMode(c), OK);
    c
}

fn vr(name: &str) -> c_uint {
    by_name(name).unwrap().vr
}

fn step(c: Component, k: u64, input: &[c_uint; 1], outputs: &[c_uint; 7], out: &mut [f64; 7]) {
    let u = [0.0f64];
    // SAFETY: arrays of the lengths passed, alive over the calls; `c` is a
    // live instance.
    unsafe {
        assert_eq!(fmi2SetReal(c, input.as_ptr(), 1, u.as_ptr()), OK);
        assert_eq!(fmi2DoStep(c, k as f64 * PERIOD, PERIOD, 1), OK);
        assert_eq!(fmi2GetReal(c, outputs.as_ptr(), 7, out.as_mut_ptr()), OK);
    }
}

fn fmu_vs_plant(cr: &mut Criterion) {
    let mut g = cr.benchmark_group("fmu_step_vs_plant_period");
    let input = [vr("u_cmd_y_n")];
    let outputs = ["x_m", "y_m", "z_m", "xdot_m_s", "ydot_m_s", "y_meas_m", "ydd_meas_m_s2"].map(vr);
    let mut actuator = ActuatorModel::new(ActuatorConfig::piezo(), PERIOD).unwrap();
    let mut k = 0u32;
    g.bench_function("actuator_period", |b| {
        b.iter(|| {
            k = k.wrapping_add(1);
            actuator.step(black_box(f64::from(k % 7) * 1e5))
        })
    });
    for (name, fidelity) in [("reduced", Fidelity::Reduced), ("full", Fidelity::Full)] {
        let mut plant = Plant::new(&spec(fidelity)).unwrap();
        for _ in 0..WARM_UP {
            plant.step([0.0, 0.0]).unwrap();
        }
        g.bench_function(format!("plant_period_{name}"), |b| b.iter(|| plant.step(black_box([0.0, 0.0])).unwrap()));
        for (sensor, noise) in
            [("noise_free", "sensor.probe_noise_m=0\nsensor.accel_noise_m_s2=0\n"), ("sensor_noise", "")]
        {
            let dir = tempfile::tempdir().unwrap();
            let c = instance(dir.path(), &format!("disturbance.p2_n=7e4\nsim.model={name}\n{noise}"));
            let mut out = [0.0; 7];
            let mut k = 0;
            while k < WARM_UP {
                step(c, k, &input, &outputs, &mut out);
                k += 1;
            }
            g.bench_function(format!("fmu_step_{name}_{sensor}"), |b| {
                b.iter(|| {
                    step(c, k, &input, &outputs, &mut out);
                    k += 1;
                    black_box(out[1])
                })
            });
            fmi2FreeInstance(c);
        }
    }
    g.finish();
}

criterion_group!(benches, fmu_vs_plant);
criterion_main!(benches);
