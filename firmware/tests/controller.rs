//! The controller driven through embedded-hal-mock: the exact SPI and pin
//! transactions of a tick, and every fault path.

use embedded_hal::spi::{ErrorKind, ErrorType, Operation, SpiDevice};
use embedded_hal_mock::eh1::digital::{Mock as Pin, State, Transaction as PinTx};
use embedded_hal_mock::eh1::spi::{Mock as Spi, Transaction as SpiTx};
use embedded_hal_mock::eh1::MockError;

use firmware::drivers::ADC_READ_COMMAND;
use firmware::{BoardConfig, Controller};
use shared::control::{DelayConfig, LawConfig, LawKind, LawParams, OutputConfig, VelocityConfig};
use shared::devices::{dac_encode, AdcFrame, CODE_MAX, STATUS_DRDY, STATUS_WLENGTH_24};
use shared::wire::BoardStatus;

const FS: [f32; 4] = [2.5e-3, 1000.0, 1e-3, 500.0];

fn config(kind: LawKind, tolerance: u16) -> BoardConfig {
    BoardConfig {
        law: LawConfig {
            law: match kind {
                LawKind::Velocity => {
                    LawParams::Velocity(VelocityConfig { gain_n_s_m: 1e7, ..VelocityConfig::default() })
                }
                LawKind::DelayedDisplacement => {
                    LawParams::DelayedDisplacement(DelayConfig { gain_n_m: 1e9, delay_samples: 0, washout_hz: 0.0 })
                }
                LawKind::Off => LawParams::Off,
                LawKind::Lti => LawParams::Lti(firmware::fixture::lti_at_capacity()),
            },
            output: OutputConfig { dc_reject_hz: 0.0, ramp_s: 0.0, fault_ramp_s: 0.0, ..OutputConfig::default() },
            ..LawConfig::default()
        },
        adc_full_scale: FS,
        dac_full_scale_n: 1.5e6,
        bad_sample_tolerance: tolerance,
        stuck_samples: 0,
        detector: firmware::DetectorConfig::default(),
        enable: shared::control::EnableMode::Always,
    }
}

fn adc_bytes(y_m: f64, status: u16) -> Vec<u8> {
    let code = (y_m / f64::from(FS[0]) * 8_388_608.0).round() as i32;
    AdcFrame { status, codes: [code, 0, 0, 0] }.encode().to_vec()
}

fn good(y_m: f64) -> Vec<u8> {
    adc_bytes(y_m, STATUS_WLENGTH_24 | STATUS_DRDY)
}

/// The ADC transaction of one tick, answering `response`.
fn adc_tx(response: Vec<u8>) -> Vec<SpiTx<u8>> {
    vec![SpiTx::transaction_start(), SpiTx::transfer(ADC_READ_COMMAND.to_vec(), response), SpiTx::transaction_end()]
}

fn dac_tx(force_n: f32) -> Vec<SpiTx<u8>> {
    vec![SpiTx::transaction_start(), SpiTx::write_vec(dac_encode(force_n, 1.5e6).to_vec()), SpiTx::transaction_end()]
}

fn pins(ticks: &[(bool, bool)]) -> (Pin, Pin) {
    let level = |b: bool| if b { State::High } else { State::Low };
    let en: Vec<_> = ticks.iter().map(|t| PinTx::get(level(t.0))).collect();
    let il: Vec<_> = ticks.iter().map(|t| PinTx::get(level(t.1))).collect();
    (Pin::new(&en), Pin::new(&il))
}

/// Every expectation was met, no more, no less.
fn finish(c: Controller<Spi<u8>, Spi<u8>, Pin, Pin>) {
    let (mut adc, mut dac, mut en, mut il) = c.release();
    adc.done();
    dac.done();
    en.done();
    il.done();
}

#[test]
fn one_tick_is_one_adc_transfer_two_pin_reads_and_one_dac_write() {
    // Delayed law with no delay: u = g·y, so the DAC code follows the probe.
    let y = 1e-4;
    let mut adc_ex = adc_tx(good(0.0));
    adc_ex.extend(adc_tx(good(y)));
    let mut dac_ex = dac_tx(0.0);
    // First tick primes the washout (0); the second applies g·(y − y0).
    let code_y = (y / f64::from(FS[0]) * 8_388_608.0).round() as f32 * (FS[0] / 8_388_608.0);
    dac_ex.extend(dac_tx(1e9 * code_y));
    let (en, il) = pins(&[(true, false), (true, false)]);
    let mut c =
        Controller::new(Spi::new(&adc_ex), Spi::new(&dac_ex), en, il, config(LawKind::DelayedDisplacement, 0)).unwrap();
    let r0 = c.step();
    let r1 = c.step();
    assert_eq!(r0.law.force_n, 0.0);
    assert!((r1.law.force_n - 1e5).abs() < 10.0, "{}", r1.law.force_n);
    assert!(!r1.status.intersects(BoardStatus::FAULT));
    assert!(r1.status.intersects(BoardStatus::ACTIVE));
    finish(c);
}

#[test]
fn crc_error_latches_the_fault_and_commands_zero() {
    let mut bad = good(1e-4);
    bad[4] ^= 0x01;
    let mut adc_ex = adc_tx(good(0.0));
    adc_ex.extend(adc_tx(bad));
    let mut dac_ex = dac_tx(0.0);
    dac_ex.extend(dac_tx(0.0));
    let (en, il) = pins(&[(true, false), (true, false)]);
    let mut c =
        Controller::new(Spi::new(&adc_ex), Spi::new(&dac_ex), en, il, config(LawKind::DelayedDisplacement, 0)).unwrap();
    c.step();
    let r = c.step();
    assert_eq!(r.status & (BoardStatus::ADC_CRC | BoardStatus::FAULT), BoardStatus::ADC_CRC | BoardStatus::FAULT);
    assert_eq!(r.law.force_n, 0.0);
    assert!(c.fault_latched());
    finish(c);
}

#[test]
fn stale_and_out_of_range_samples_are_faults() {
    for (bytes, flag) in [
        (adc_bytes(1e-4, STATUS_WLENGTH_24), BoardStatus::ADC_STALE),
        (
            AdcFrame { status: STATUS_WLENGTH_24 | STATUS_DRDY, codes: [CODE_MAX, 0, 0, 0] }.encode().to_vec(),
            BoardStatus::ADC_RANGE,
        ),
    ] {
        let adc_ex = adc_tx(bytes);
        let dac_ex = dac_tx(0.0);
        let (en, il) = pins(&[(true, false)]);
        let mut c =
            Controller::new(Spi::new(&adc_ex), Spi::new(&dac_ex), en, il, config(LawKind::DelayedDisplacement, 0))
                .unwrap();
        let r = c.step();
        assert_eq!(r.status & (flag | BoardStatus::FAULT), flag | BoardStatus::FAULT, "{flag:#x}");
        finish(c);
    }
}

#[test]
fn tolerated_bad_samples_hold_the_last_good_measurement() {
    let mut bad = good(3e-4);
    bad[16] ^= 0xFF;
    let mut adc_ex = adc_tx(good(1e-4));
    adc_ex.extend(adc_tx(bad.clone()));
    adc_ex.extend(adc_tx(bad.clone()));
    adc_ex.extend(adc_tx(bad));
    let mut dac_ex = Vec::new();
    for _ in 0..4 {
        dac_ex.extend(dac_tx(0.0));
    }
    let (en, il) = pins(&[(true, false); 4]);
    let mut c = Controller::new(Spi::new(&adc_ex), Spi::new(&dac_ex), en, il, config(LawKind::Off, 2)).unwrap();
    let first = c.step().measurement;
    for tick in 1..4 {
        let r = c.step();
        assert_eq!(r.measurement, first, "held");
        assert_eq!(r.status.intersects(BoardStatus::FAULT), tick == 3, "latched only past the tolerance (tick {tick})");
    }
    finish(c);
}

#[test]
fn a_frozen_sensor_is_stuck_after_stuck_samples_repeats() {
    // Fresh conversions (DRDY set) with the same codes: the 4th repeat of the
    // first (3 = stuck_samples) is a bad sample, and with no tolerance it latches.
    let mut adc_ex = Vec::new();
    for _ in 0..5 {
        adc_ex.extend(adc_tx(good(1e-4)));
    }
    let mut dac_ex = Vec::new();
    for _ in 0..5 {
        dac_ex.extend(dac_tx(0.0));
    }
    let (en, il) = pins(&[(true, false); 5]);
    let cfg = BoardConfig { stuck_samples: 3, ..config(LawKind::Off, 0) };
    let mut c = Controller::new(Spi::new(&adc_ex), Spi::new(&dac_ex), en, il, cfg).unwrap();
    for tick in 0..5 {
        let r = c.step();
        assert_eq!(r.status.intersects(BoardStatus::ADC_STUCK), tick >= 3, "stuck flag at tick {tick}");
        assert_eq!(r.status.intersects(BoardStatus::FAULT), tick >= 3, "latched at tick {tick}");
    }
    finish(c);
}

/// A bus that always fails.
struct DeadBus;
impl ErrorType for DeadBus {
    type Error = ErrorKind;
}
impl SpiDevice for DeadBus {
    fn transaction(&mut self, _: &mut [Operation<'_, u8>]) -> Result<(), ErrorKind> {
        Err(ErrorKind::Other)
    }
}

#[test]
fn a_dead_bus_is_a_fault_not_a_panic() {
    let (en, il) = pins(&[(true, false)]);
    let mut c = Controller::new(DeadBus, DeadBus, en, il, config(LawKind::Velocity, 0)).unwrap();
    let r = c.step();
    assert!(r.status.intersects(BoardStatus::ADC_CRC));
    assert!(c.fault_latched());
    let (_, _, mut en, mut il) = c.release();
    en.done();
    il.done();
}

#[test]
fn interlock_and_unreadable_pins_go_safe_and_disarming_clears_the_latch() {
    let mut adc_ex = Vec::new();
    let mut dac_ex = Vec::new();
    for _ in 0..4 {
        adc_ex.extend(adc_tx(good(0.0)));
        dac_ex.extend(dac_tx(0.0));
    }
    let level = |b: bool| if b { State::High } else { State::Low };
    let en = Pin::new(&[
        PinTx::get(level(true)),
        PinTx::get(level(true)),
        PinTx::get(level(false)),
        PinTx::get(level(true)),
    ]);
    let il = Pin::new(&[
        PinTx::get(level(true)),                                                             // interlock
        PinTx::get(State::High).with_error(MockError::Io(std::io::ErrorKind::NotConnected)), // unreadable
        PinTx::get(level(false)),
        PinTx::get(level(false)),
    ]);
    let mut c = Controller::new(Spi::new(&adc_ex), Spi::new(&dac_ex), en, il, config(LawKind::Off, 0)).unwrap();
    let r = c.step();
    assert_eq!(r.status & (BoardStatus::EXT_FAULT | BoardStatus::FAULT), BoardStatus::EXT_FAULT | BoardStatus::FAULT);
    let r = c.step();
    assert!(r.status.intersects(BoardStatus::FAULT), "an unreadable interlock is an interlock");
    let r = c.step();
    assert!(!r.status.intersects(BoardStatus::FAULT), "disarmed: the latch clears");
    let r = c.step();
    assert!(!r.status.intersects(BoardStatus::FAULT), "re-armed cleanly");
    finish(c);
}

/// An ADC answering a script of frames, one a transaction.
struct ScriptedAdc(std::vec::IntoIter<Vec<u8>>);
impl ErrorType for ScriptedAdc {
    type Error = ErrorKind;
}
impl SpiDevice for ScriptedAdc {
    fn transaction(&mut self, ops: &mut [Operation<'_, u8>]) -> Result<(), ErrorKind> {
        let frame = self.0.next().ok_or(ErrorKind::Other)?;
        for op in ops {
            if let Operation::Transfer(read, _) = op {
                read.copy_from_slice(&frame[..read.len()]);
            }
        }
        Ok(())
    }
}

/// A DAC that takes every write.
struct Sink;
impl ErrorType for Sink {
    type Error = ErrorKind;
}
impl SpiDevice for Sink {
    fn transaction(&mut self, _: &mut [Operation<'_, u8>]) -> Result<(), ErrorKind> {
        Ok(())
    }
}

/// A pin held at one level.
struct Level(bool);
impl embedded_hal::digital::ErrorType for Level {
    type Error = core::convert::Infallible;
}
impl embedded_hal::digital::InputPin for Level {
    fn is_high(&mut self) -> Result<bool, Self::Error> {
        Ok(self.0)
    }
    fn is_low(&mut self) -> Result<bool, Self::Error> {
        Ok(!self.0)
    }
}

#[test]
fn the_detector_raises_chatter_with_hysteresis_and_arms_the_law_on_detect() {
    use firmware::DetectorConfig;
    use shared::control::EnableMode;
    // 180 Hz at 10 kHz, band 40 Hz, on at 5 µm rms, off at 2.5 µm, hold 0.1 s, τ = 20 ms.
    let (w, t, q) = (1131.0f64, 1e-4f64, 4.5f64);
    let alpha = (w * t).sin() / (2.0 * q);
    let detector = DetectorConfig {
        enabled: true,
        b0: (alpha / (1.0 + alpha)) as f32,
        a1: (-2.0 * (w * t).cos() / (1.0 + alpha)) as f32,
        a2: ((1.0 - alpha) / (1.0 + alpha)) as f32,
        energy_weight: (1.0 - (-t / 0.02f64).exp()) as f32,
        on_m2: 25e-12,
        off_m2: 6.25e-12,
        hold_ticks: 1000,
    };
    let mut cfg = config(LawKind::Velocity, 0);
    cfg.law.output.ramp_s = 0.01;
    cfg.detector = detector;
    cfg.enable = EnableMode::OnDetect;
    // 0.3 s at 1 µm (0.7 µm rms: below), 0.3 s at 20 µm (14 µm rms: above), 0.6 s of nothing.
    let amplitude = |k: usize| {
        if k < 3000 {
            1e-6
        } else if k < 6000 {
            2e-5
        } else {
            0.0
        }
    };
    let n = 12_000;
    let frames: Vec<Vec<u8>> = (0..n).map(|k| good(amplitude(k) * (w * t * k as f64).sin())).collect();
    let mut c = Controller::new(ScriptedAdc(frames.into_iter()), Sink, Level(true), Level(false), cfg).unwrap();
    let reports: Vec<_> = (0..n).map(|_| c.step()).collect();
    let chatter = |k: usize| reports[k].status.intersects(BoardStatus::CHATTER);
    // Below the threshold: no alarm, and the law stays ramped off.
    assert!((0..3000).all(|k| !chatter(k) && reports[k].law.ramp == 0.0 && reports[k].law.force_n == 0.0));
    // Above: it fires within a few time constants of the step, then the law ramps in.
    let on = (3000..n).find(|&k| chatter(k)).unwrap();
    assert!(on - 3000 < 200, "fired {} ticks after the step", on - 3000);
    assert!(reports[on].law.ramp == 0.0 || reports[on].law.ramp <= 0.01 + 1e-6);
    assert!(reports[on + 100].law.ramp == 1.0, "ramped in over ramp_s");
    assert!((on..6000).all(chatter), "stays on while the band energy is above");
    // Silence: off once the energy falls below the release, never before the hold.
    let off = (6000..n).find(|&k| !chatter(k)).unwrap();
    assert!(off - on >= 1000);
    assert!(off - 6000 < 1000, "released {} ticks after the silence", off - 6000);
    assert!((off..n).all(|k| !chatter(k)));
    // Once fired the law stays armed.
    assert!(reports[n - 1].law.ramp == 1.0);
    assert!(c.detector().fired() && !c.detector().on());
}

#[test]
fn a_disabled_detector_never_raises_chatter() {
    let frames: Vec<Vec<u8>> = (0..2000).map(|k| good(1e-4 * (0.1131 * k as f64).sin())).collect();
    let mut c =
        Controller::new(ScriptedAdc(frames.into_iter()), Sink, Level(true), Level(false), config(LawKind::Velocity, 0))
            .unwrap();
    for _ in 0..2000 {
        let r = c.step();
        assert!(!r.status.intersects(BoardStatus::CHATTER));
        assert!(r.status.intersects(BoardStatus::ACTIVE), "enable = always: the law runs as before");
    }
}
