//! A fixed workload for benchmarks and instruction counts: the board of the
//! 1780 mill's velocity or delayed law, and the sensor frames of a 0.1 mm,
//! 180 Hz vertical vibration (56 samples per period at 10 kHz).

use shared::channel::Frame;
use shared::control::lti::{Entries, LtiConfig, LtiForm, Section, Signal, INPUTS_MAX, SECTIONS_MAX, STATES_MAX};
use shared::control::{DelayConfig, LawConfig, LawKind, LawParams, VelocityConfig};
use shared::devices::{AdcFrame, STATUS_DRDY, STATUS_WLENGTH_24};
use shared::wire::{self, SensorFrame, SensorStatus, WIRE_MAX};

use crate::BoardConfig;

/// Samples per period of the vibration.
pub const PERIOD_SAMPLES: usize = 56;

/// The board with the designed gains of the jump case (`docs/control.md`);
/// for a law as data, [`lti_at_capacity`] (its sections:
/// [`lti_sections_at_capacity`]).
pub fn board_config(kind: LawKind) -> BoardConfig {
    let law = match kind {
        LawKind::Off => LawParams::Off,
        LawKind::Velocity => LawParams::Velocity(VelocityConfig { gain_n_s_m: 2.5e7, ..VelocityConfig::default() }),
        LawKind::DelayedDisplacement => {
            LawParams::DelayedDisplacement(DelayConfig { gain_n_m: 3.3e9, delay_samples: 11, ..DelayConfig::default() })
        }
        LawKind::Lti => LawParams::Lti(lti_at_capacity()),
    };
    BoardConfig {
        law: LawConfig { law, ..LawConfig::default() },
        adc_full_scale: [2.5e-3, 1000.0, 1e-3, 500.0],
        dac_full_scale_n: 1.5e6,
        bad_sample_tolerance: 0,
        stuck_samples: 0,
        detector: crate::DetectorConfig::default(),
        enable: shared::control::EnableMode::Always,
    }
}

/// A state-space law at full capacity ([`STATES_MAX`] states, all
/// [`INPUTS_MAX`] measurements), dense, stable (every row of A sums below
/// 0.8 in magnitude), its demand of the order of 10⁵ N on the vibration of
/// [`sensor_frame`]: the worst case of a tick's cost.
pub fn lti_at_capacity() -> LtiConfig {
    let (n, m) = (STATES_MAX, INPUTS_MAX);
    let entry = |i: usize, j: usize, scale: f64| (scale * libm::sin(1.0 + 7.0 * i as f64 + 3.0 * j as f64)) as f32;
    let a: [f32; STATES_MAX * STATES_MAX] = core::array::from_fn(|k| entry(k / n, k % n, 0.045));
    // Inputs scaled to their full scales (2.5 mm, 1000 m/s², 1 mm, 500 m/s²).
    let full = [2.5e-3, 1000.0, 1e-3, 500.0];
    let b: [f32; STATES_MAX * INPUTS_MAX] = core::array::from_fn(|k| entry(k / m, k % m, 0.1 / full[k % m]));
    let c: [f32; STATES_MAX] = core::array::from_fn(|i| entry(i, 17, 1.0));
    let d: [f32; INPUTS_MAX] = core::array::from_fn(|j| entry(23, j, 0.01 / full[j]));
    LtiConfig {
        inputs: Entries::from_slice(&[Signal::ProbeY, Signal::AccelY, Signal::ProbeX, Signal::AccelX])
            .unwrap_or_default(),
        gain: 4e5,
        form: LtiForm::StateSpace {
            a: Entries::from_slice(&a).unwrap_or_default(),
            b: Entries::from_slice(&b).unwrap_or_default(),
            c: Entries::from_slice(&c).unwrap_or_default(),
            d: Entries::from_slice(&d).unwrap_or_default(),
        },
    }
}

/// The first `sections` (1 to [`SECTIONS_MAX`]) of a cascade of band-passes
/// on the probe: section i resonates at 0.02 (i + 1) rad a sample (32–255 Hz
/// at 10 kHz), poles at radius 0.98, b = (1 − r)(1, 0, −1) (unit gain at
/// its centre). Stable, one input: the cost of sections, section by section.
pub fn lti_sections_at_capacity(sections: usize) -> LtiConfig {
    let r = 0.98f64;
    let all: [Section; SECTIONS_MAX] = core::array::from_fn(|i| {
        let theta = 0.02 * (i + 1) as f64;
        let g = 1.0 - r;
        [g, 0.0, -g, -2.0 * r * libm::cos(theta), r * r].map(|x| x as f32)
    });
    LtiConfig {
        inputs: Entries::from_slice(&[Signal::ProbeY]).unwrap_or_default(),
        gain: 1e9,
        form: LtiForm::Sections(Entries::from_slice(&all[..sections.clamp(1, SECTIONS_MAX)]).unwrap_or_default()),
    }
}

/// The chatter detector of `host::design::design_detector` at the defaults
/// (ω2 = 1131 rad/s, 10 kHz, 40 Hz band, 5 µm rms on, 2.5 µm off, 0.1 s
/// hold, τ = 20 ms): the benchmarks run the tick with it on, its worst case.
pub fn detector_config() -> crate::DetectorConfig {
    let (w0, q, t, tau) = (1131.0 * 1e-4, 1131.0 / core::f64::consts::TAU / 40.0, 1e-4, 0.02);
    let alpha = libm::sin(w0) / (2.0 * q);
    crate::DetectorConfig {
        enabled: true,
        b0: (alpha / (1.0 + alpha)) as f32,
        a1: (-2.0 * libm::cos(w0) / (1.0 + alpha)) as f32,
        a2: ((1.0 - alpha) / (1.0 + alpha)) as f32,
        energy_weight: (1.0 - libm::exp(-t / tau)) as f32,
        on_m2: 25e-12,
        off_m2: 6.25e-12,
        hold_ticks: 1000,
    }
}

/// A sensor frame as the link carries it (postcard + CRC), for
/// [`crate::board::VirtualBoard::tick`] at tick `frame.tick`.
pub fn link_frame(frame: &SensorFrame) -> Frame {
    let mut buf = [0u8; WIRE_MAX];
    // A sensor frame fits WIRE_MAX: checked when this compiles.
    let n = wire::encode_frame(frame, &mut buf);
    Frame::new(&buf[..n])
}

/// Sensor frame `k` of the vibration, of amplitude `amplitude_m` (its
/// acceleration clipped at the accelerometer's full scale).
pub fn sensor_frame(k: u64, amplitude_m: f64) -> SensorFrame {
    let ph = (k % PERIOD_SAMPLES as u64) as f64 / PERIOD_SAMPLES as f64 * core::f64::consts::TAU;
    let s = libm::sin(ph);
    let y = (amplitude_m * s / 2.5e-3 * 8_388_608.0) as i32;
    let a = (-1.27e6 * amplitude_m * s / 1000.0 * 8_388_608.0).clamp(-8e6, 8e6) as i32;
    let adc = AdcFrame { status: STATUS_WLENGTH_24 | STATUS_DRDY, codes: [y, a, 0, 0] }.encode();
    SensorFrame { seq: k as u32, tick: k, status: SensorStatus::ENABLE, adc }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_link_frame_is_never_empty_and_decodes_to_its_frame() {
        // The bounded encoder: a frame that did not fit would not compile,
        // where `encode(..).unwrap_or(0)` sent an empty frame.
        for k in [0, 1, 17, 1_000_000] {
            let f = sensor_frame(k, 1e-4);
            let bytes = link_frame(&f);
            assert!(!bytes.bytes().is_empty());
            assert_eq!(wire::decode::<SensorFrame>(bytes.bytes()).unwrap(), f);
        }
    }
}
