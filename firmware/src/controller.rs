//! The controller as it runs on the board: one [`Controller::step`] per
//! control tick reads the ADC, runs the damping law, writes the DAC.
//!
//! A bad sample (bus error, CRC, stale, out of range, stuck) never panics: it is
//! counted, the last good measurement is held, and beyond
//! `bad_sample_tolerance` consecutive bad samples the fault latches and the
//! law ramps its force to zero (the safe state). The latch clears when the
//! enable input goes low (the operator disarms), so that re-enabling is a
//! deliberate, bumpless act.

use embedded_hal::digital::InputPin;
use embedded_hal::spi::SpiDevice;
use serde::{Deserialize, Serialize};

use shared::control::{ConfigError, EnableMode, Law, LawConfig, LawOutput, LawParams, Measurement};
use shared::devices::{
    code_to_si, ADC_CHANNELS, CH_ACCEL_X, CH_ACCEL_Y, CH_PROBE_X, CH_PROBE_Y, CODE_MAX, CODE_MIN, STATUS_DRDY,
};
use shared::wire::BoardStatus;

use crate::detector::{Detector, DetectorConfig};
use crate::drivers::{AdcReadError, Ads131m04, Dac8560};

/// The board's configuration, designed on the host.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BoardConfig {
    /// The damping law.
    pub law: LawConfig,
    /// Full scale of each ADC channel, SI (must match the plant's sensor chain).
    pub adc_full_scale: [f32; ADC_CHANNELS],
    /// Force of DAC code 0xFFFF.
    pub dac_full_scale_n: f32,
    /// Consecutive bad samples held before the fault latches (0: the first).
    pub bad_sample_tolerance: u16,
    /// Fresh samples with both used channels' codes unchanged that make the
    /// sensor chain "stuck" (0: no check). A live sensor's noise moves its
    /// code every sample; only a frozen chain repeats it.
    pub stuck_samples: u16,
    /// The chatter detector (`crate::detector`).
    pub detector: DetectorConfig,
    /// When the law may ramp in: always (with the enable) or once the
    /// detector has first fired.
    pub enable: EnableMode,
}

impl BoardConfig {
    /// The ADC channels whose samples the board checks (range, stuck): the
    /// probe and accelerometer of the vertical axis for a built-in law (the
    /// detector reads the probe too), a law as data's inputs and the probe.
    pub fn used_channels(&self) -> [bool; ADC_CHANNELS] {
        let mut used = [false; ADC_CHANNELS];
        used[CH_PROBE_Y] = true;
        match &self.law.law {
            LawParams::Lti(l) => l.inputs.as_slice().iter().for_each(|s| used[s.channel()] = true),
            _ => used[CH_ACCEL_Y] = true,
        }
        used
    }
}

/// What one tick did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TickReport {
    /// The law's output.
    pub law: LawOutput,
    /// What the board reports in the actuator frame.
    pub status: BoardStatus,
    /// The measurement the law was given (held on a bad sample).
    pub measurement: Measurement,
}

/// The controller: drivers, inputs, law, fault state.
pub struct Controller<ADC, DAC, EN, IL> {
    adc: Ads131m04<ADC>,
    dac: Dac8560<DAC>,
    enable: EN,
    interlock: IL,
    law: Law,
    detector: Detector,
    config: BoardConfig,
    last_good: Measurement,
    bad_run: u16,
    used: [bool; ADC_CHANNELS],
    last_codes: [i32; ADC_CHANNELS],
    same_run: u16,
    latched: bool,
}

impl<ADC, DAC, EN, IL> Controller<ADC, DAC, EN, IL>
where
    ADC: SpiDevice,
    DAC: SpiDevice,
    EN: InputPin,
    IL: InputPin,
{
    /// Builds the controller; refuses a configuration the law cannot run.
    pub fn new(adc: ADC, dac: DAC, enable: EN, interlock: IL, config: BoardConfig) -> Result<Self, ConfigError> {
        Ok(Self {
            adc: Ads131m04::new(adc),
            dac: Dac8560::new(dac, config.dac_full_scale_n),
            enable,
            interlock,
            law: Law::new(config.law)?,
            detector: Detector::new(config.detector),
            config,
            last_good: Measurement::default(),
            bad_run: 0,
            used: config.used_channels(),
            last_codes: [i32::MIN; ADC_CHANNELS],
            same_run: 0,
            latched: false,
        })
    }

    /// One control tick.
    pub fn step(&mut self) -> TickReport {
        let mut status = BoardStatus::empty();
        let fs = self.config.adc_full_scale;
        let sample = match self.adc.read() {
            Ok(frame) => {
                let used = self.used;
                if frame.status & STATUS_DRDY != STATUS_DRDY {
                    status |= BoardStatus::ADC_STALE;
                }
                let clipped = |c: usize| used[c] && (frame.codes[c] >= CODE_MAX || frame.codes[c] <= CODE_MIN);
                if (0..ADC_CHANNELS).any(clipped) {
                    status |= BoardStatus::ADC_RANGE;
                }
                if !status.intersects(BoardStatus::ADC_STALE) {
                    // Unused channels count as always the same (zero).
                    let codes: [i32; ADC_CHANNELS] = core::array::from_fn(|c| if used[c] { frame.codes[c] } else { 0 });
                    self.same_run = if codes == self.last_codes { self.same_run.saturating_add(1) } else { 0 };
                    self.last_codes = codes;
                    let limit = self.config.stuck_samples;
                    if limit > 0 && self.same_run >= limit {
                        status |= BoardStatus::ADC_STUCK;
                    }
                }
                Some(Measurement {
                    y_m: code_to_si(frame.codes[CH_PROBE_Y], fs[CH_PROBE_Y]),
                    ydd_m_s2: code_to_si(frame.codes[CH_ACCEL_Y], fs[CH_ACCEL_Y]),
                    x_m: code_to_si(frame.codes[CH_PROBE_X], fs[CH_PROBE_X]),
                    xdd_m_s2: code_to_si(frame.codes[CH_ACCEL_X], fs[CH_ACCEL_X]),
                })
            }
            Err(AdcReadError::Crc) | Err(AdcReadError::Bus(_)) => {
                status |= BoardStatus::ADC_CRC;
                None
            }
        };
        let bad = status.intersects(
            BoardStatus::ADC_CRC | BoardStatus::ADC_STALE | BoardStatus::ADC_RANGE | BoardStatus::ADC_STUCK,
        );
        let measurement = match sample {
            Some(m) if !bad => {
                self.bad_run = 0;
                self.last_good = m;
                m
            }
            _ => {
                self.bad_run = self.bad_run.saturating_add(1);
                if self.bad_run > self.config.bad_sample_tolerance {
                    self.latched = true;
                }
                self.last_good
            }
        };
        // A pin that cannot be read is the safe reading: disabled, interlocked.
        let enabled = self.enable.is_high().unwrap_or(false);
        let interlock = self.interlock.is_high().unwrap_or(true);
        if interlock {
            status |= BoardStatus::EXT_FAULT;
            self.latched = true;
        }
        if !enabled && !interlock && !bad {
            self.latched = false;
        }
        // The detector sees the measurement the law sees (held on a bad sample).
        if self.detector.step(measurement.y_m) {
            status |= BoardStatus::CHATTER;
        }
        let armed = match self.config.enable {
            EnableMode::Always => true,
            EnableMode::OnDetect => self.detector.fired(),
        };
        let out = self.law.step(&measurement, enabled && armed, self.latched);
        // A law whose output diverged is a fault like any other: latched
        // until the operator disarms, the force ramped to zero.
        if out.diverged {
            status |= BoardStatus::LAW_DIVERGED;
            self.latched = true;
        }
        if self.dac.write_force(out.force_n).is_err() {
            self.latched = true;
        }
        if self.latched {
            status |= BoardStatus::FAULT;
        }
        if out.limited {
            status |= BoardStatus::LIMITED;
        }
        if out.ramp > 0.0 {
            status |= BoardStatus::ACTIVE;
        }
        TickReport { law: out, status, measurement }
    }

    /// Replaces the running law before the next tick ([`Law::retune`]):
    /// checked, bumpless, refused without effect. The channels the board
    /// checks follow the new law's inputs.
    pub fn retune(&mut self, law: LawParams) -> Result<(), ConfigError> {
        self.law.retune(law)?;
        self.config.law.law = law;
        self.used = self.config.used_channels();
        Ok(())
    }

    /// The chatter detector.
    pub fn detector(&self) -> &Detector {
        &self.detector
    }

    /// Whether the fault is latched.
    pub fn fault_latched(&self) -> bool {
        self.latched
    }

    /// The configuration.
    pub fn config(&self) -> &BoardConfig {
        &self.config
    }

    /// Access to the devices, as the board support code owns them.
    pub fn devices_mut<R>(&mut self, f: impl FnOnce(&mut ADC, &mut DAC, &mut EN, &mut IL) -> R) -> R {
        f(self.adc.spi_mut(), self.dac.spi_mut(), &mut self.enable, &mut self.interlock)
    }

    /// Gives the devices back (tests inspect the mocks).
    pub fn release(self) -> (ADC, DAC, EN, IL) {
        (self.adc.release(), self.dac.release(), self.enable, self.interlock)
    }
}
