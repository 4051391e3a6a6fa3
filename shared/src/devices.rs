//! The board's devices: the bytes they exchange over SPI, and the plant-side
//! models that produce and consume those bytes.
//!
//! - **ADC**: a 4-channel, 24-bit simultaneous-sampling delta-sigma ADC of the
//!   ADS131M04 class. One conversion frame is six 24-bit words, MSB first:
//!   `STATUS | CH0 | CH1 | CH2 | CH3 | CRC`. STATUS carries the DRDY bit of
//!   each channel (bits 3..0, set when the sample is new) and the word-length
//!   field (bits 9..8 = 01 for 24 bits); each channel is two's complement,
//!   full scale ±2²³; CRC is CRC-16/CCITT (0x1021, init 0xFFFF) over the 15
//!   bytes before it, in the upper 16 bits of the last word.
//!   Channels: 0 vertical probe (roll displacement), 1 vertical chock
//!   accelerometer, 2 horizontal probe, 3 horizontal accelerometer.
//! - **DAC**: a 16-bit DAC of the DAC8560 class, one 24-bit write: a control
//!   byte (0x00: normal operation) and the code, offset binary
//!   (0x8000 = 0 N, full scale ±`dac_full_scale_n`).
//! - **Sensor model**: sampling at the control rate, Gaussian noise from a
//!   seeded xoshiro256++ (Box–Muller through `libm`, bit-identical
//!   everywhere), quantisation to `bits`, clipping at full scale.
//! - **Actuator model**: transport delay in samples, then the actuator's
//!   dynamics (piezo-assisted: first-order lag; hydraulic gap cylinder:
//!   second-order), then its force limit. The dynamics are discretised
//!   exactly at an eighth of the control period and the plant receives the
//!   period's average force, so that a demand of tick k acts over
//!   [t_(k+d), t_(k+d+1)] as the link contract has it (`docs/link.md`), with no hidden extra lag.

use crc::{Crc, Table, CRC_16_IBM_3740};
use heapless::Deque;
use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

/// Channels of the ADC.
pub const ADC_CHANNELS: usize = 4;
/// Bytes of one ADC conversion frame (6 words × 24 bits).
pub const ADC_FRAME_LEN: usize = 18;
/// Bytes of one DAC write.
pub const DAC_FRAME_LEN: usize = 3;
/// Largest and smallest 24-bit code.
pub const CODE_MAX: i32 = 0x7F_FFFF;
/// See [`CODE_MAX`].
pub const CODE_MIN: i32 = -0x80_0000;
/// STATUS: DRDY bits of the four channels.
pub const STATUS_DRDY: u16 = 0x000F;
/// STATUS: word length 24 bits.
pub const STATUS_WLENGTH_24: u16 = 0x0100;

/// Vertical probe channel.
pub const CH_PROBE_Y: usize = 0;
/// Vertical accelerometer channel.
pub const CH_ACCEL_Y: usize = 1;
/// Horizontal probe channel.
pub const CH_PROBE_X: usize = 2;
/// Horizontal accelerometer channel.
pub const CH_ACCEL_X: usize = 3;

/// CRC-16/CCITT of an ADC frame's first 15 bytes (status and channel
/// words), as the ADC computes it.
///
/// The bytes go through the table sliced by 16 in one step, behind one
/// leading zero byte, from the register value that this zero byte takes to
/// the algorithm's initial 0xFFFF: the same CRC, without the byte-by-byte
/// chain of dependent table lookups (half the ADC codec's time).
fn adc_crc(frame: &[u8; ADC_FRAME_LEN]) -> u16 {
    const SLICED: Crc<u16, Table<16>> = Crc::<u16, Table<16>>::new(&CRC_16_IBM_3740);
    let mut block = [0u8; 16];
    block[1..].copy_from_slice(&frame[..15]);
    let mut digest = SLICED.digest_with_initial(BEFORE_INIT);
    digest.update(&block);
    digest.finalize()
}

/// The register value R with R·x⁸ + T[R >> 8] = 0xFFFF: one zero byte from R
/// leaves the CRC register at CRC-16/IBM-3740's initial value.
const BEFORE_INIT: u16 = {
    let poly = CRC_16_IBM_3740.poly;
    let mut hi = 0u16;
    loop {
        // T[hi]: the byte hi shifted through the register (non-reflected).
        let mut t = hi << 8;
        let mut bit = 0;
        while bit < 8 {
            t = if t & 0x8000 != 0 { (t << 1) ^ poly } else { t << 1 };
            bit += 1;
        }
        if t & 0xFF == 0xFF {
            break (hi << 8) | ((t >> 8) ^ 0xFF);
        }
        hi += 1;
    }
};

/// One decoded ADC conversion.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "snapshot", derive(Serialize, Deserialize))]
pub struct AdcFrame {
    /// STATUS word.
    pub status: u16,
    /// Channel codes, sign-extended.
    pub codes: [i32; ADC_CHANNELS],
}

/// Why ADC bytes were refused.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AdcError {
    /// The CRC word does not match the frame.
    Crc {
        /// CRC in the frame.
        received: u16,
        /// CRC of the bytes.
        computed: u16,
    },
}

impl AdcFrame {
    /// The bytes the ADC shifts out.
    pub fn encode(&self) -> [u8; ADC_FRAME_LEN] {
        let mut b = [0u8; ADC_FRAME_LEN];
        b[0..2].copy_from_slice(&self.status.to_be_bytes());
        for (i, code) in self.codes.iter().enumerate() {
            let w = (*code as u32) & 0x00FF_FFFF;
            let at = 3 + 3 * i;
            b[at] = (w >> 16) as u8;
            b[at + 1] = (w >> 8) as u8;
            b[at + 2] = w as u8;
        }
        let crc = adc_crc(&b);
        b[15..17].copy_from_slice(&crc.to_be_bytes());
        b
    }

    /// Checks the CRC and unpacks.
    pub fn decode(b: &[u8; ADC_FRAME_LEN]) -> Result<Self, AdcError> {
        let received = u16::from_be_bytes([b[15], b[16]]);
        let computed = adc_crc(b);
        if received != computed {
            return Err(AdcError::Crc { received, computed });
        }
        let mut codes = [0i32; ADC_CHANNELS];
        for (i, c) in codes.iter_mut().enumerate() {
            let at = 3 + 3 * i;
            let w = (u32::from(b[at]) << 16) | (u32::from(b[at + 1]) << 8) | u32::from(b[at + 2]);
            *c = ((w << 8) as i32) >> 8; // sign-extend 24 bits
        }
        Ok(Self { status: u16::from_be_bytes([b[0], b[1]]), codes })
    }
}

/// Code → SI value for a channel of full scale `fs`.
#[inline]
pub fn code_to_si(code: i32, fs: f32) -> f32 {
    code as f32 * (fs / 8_388_608.0)
}

/// The DAC write for a force command.
pub fn dac_encode(force_n: f32, full_scale_n: f32) -> [u8; DAC_FRAME_LEN] {
    let x = (force_n / full_scale_n).clamp(-1.0, 1.0);
    let code = (32768.0 + x * 32768.0 + 0.5) as i32;
    let code = code.clamp(0, 0xFFFF) as u16;
    let [hi, lo] = code.to_be_bytes();
    [0x00, hi, lo]
}

/// The force a DAC write commands; `None` if the control byte is not
/// "normal operation".
pub fn dac_decode(b: &[u8; DAC_FRAME_LEN], full_scale_n: f64) -> Option<f64> {
    if b[0] != 0x00 {
        return None;
    }
    let code = u16::from_be_bytes([b[1], b[2]]);
    Some((f64::from(code) - 32768.0) / 32768.0 * full_scale_n)
}

/// Sensor chain of the plant side.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SensorConfig {
    /// Full scale of each channel in SI (m, m/s², m, m/s²).
    pub full_scale: [f64; ADC_CHANNELS],
    /// Noise of each channel, rms, SI.
    pub noise_rms: [f64; ADC_CHANNELS],
    /// Effective resolution, 8..=24 bits.
    pub bits: u8,
    /// Seed of the noise.
    pub seed: u64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self { full_scale: [2.5e-3, 1000.0, 1.0e-3, 500.0], noise_rms: [0.0; ADC_CHANNELS], bits: 24, seed: 1 }
    }
}

/// Samples the plant into ADC frames.
///
/// With the feature `snapshot` it is serde data, noise generator included (an
/// FMU's serialized state); off by default, since the generator's serde
/// needs `std`.
#[derive(Clone, Debug)]
#[cfg_attr(feature = "snapshot", derive(Serialize, Deserialize))]
pub struct SensorModel {
    config: SensorConfig,
    rng: Xoshiro256PlusPlus,
    spare: Option<f64>,
}

impl SensorModel {
    /// A sensor chain with its noise generator seeded.
    pub fn new(config: SensorConfig) -> Self {
        Self { config, rng: Xoshiro256PlusPlus::seed_from_u64(config.seed), spare: None }
    }

    /// The configuration.
    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    fn uniform(&mut self) -> f64 {
        // (0, 1]: 53 random bits, never 0 (the logarithm below).
        ((self.rng.next_u64() >> 11) + 1) as f64 * (1.0 / 9_007_199_254_740_992.0)
    }

    /// A standard normal draw: Box–Muller through `libm`, so bit-identical
    /// on every platform, and loop-free, so of fixed cost in the tick.
    fn gauss(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let r = libm::sqrt(-2.0 * libm::log(self.uniform()));
        let (s, c) = libm::sincos(core::f64::consts::TAU * self.uniform());
        self.spare = Some(r * s);
        r * c
    }

    /// One conversion of the true signals (y, ÿ, x, ẍ), every channel new.
    pub fn sample(&mut self, truth: [f64; ADC_CHANNELS]) -> AdcFrame {
        let step = (1i64 << (24 - u32::from(self.config.bits.clamp(8, 24)))) as f64;
        let mut codes = [0i32; ADC_CHANNELS];
        for (ch, code) in codes.iter_mut().enumerate() {
            let noise = if self.config.noise_rms[ch] > 0.0 { self.config.noise_rms[ch] * self.gauss() } else { 0.0 };
            let counts = (truth[ch] + noise) / self.config.full_scale[ch] * 8_388_608.0;
            // step is a power of two: the product is the exact quotient.
            let q = libm::round(counts * (1.0 / step)) * step;
            *code = if q.is_nan() { 0 } else { q.clamp(f64::from(CODE_MIN), f64::from(CODE_MAX)) as i32 };
        }
        AdcFrame { status: STATUS_WLENGTH_24 | STATUS_DRDY, codes }
    }
}

/// Actuator technology.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum ActuatorKind {
    /// Piezo-assisted damper: first-order lag at `bandwidth_hz`.
    Piezo,
    /// Hydraulic gap cylinder: second order at `bandwidth_hz`, `damping_ratio`.
    Hydraulic,
}

crate::words!(ActuatorKind { Piezo => "piezo", Hydraulic => "hydraulic" });

/// Actuator of the plant side.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ActuatorConfig {
    /// Technology.
    pub kind: ActuatorKind,
    /// Force limit (stall force).
    pub force_limit_n: f64,
    /// Corner (piezo) or natural frequency (hydraulic).
    pub bandwidth_hz: f64,
    /// Damping ratio of the hydraulic resonance (0 < ζ < 1).
    pub damping_ratio: f64,
    /// Transport delay, control periods.
    pub delay_samples: u16,
    /// DAC full scale: the force of code 0xFFFF.
    pub dac_full_scale_n: f64,
}

impl ActuatorConfig {
    /// Piezo-assisted chatter damper (docs/paper-notes.md §4: usable to about 1 kHz).
    pub fn piezo() -> Self {
        Self {
            kind: ActuatorKind::Piezo,
            force_limit_n: 1.5e6,
            bandwidth_hz: 1000.0,
            damping_ratio: 0.7,
            delay_samples: 1,
            dac_full_scale_n: 1.5e6,
        }
    }

    /// Hydraulic gap cylinder (docs/paper-notes.md §4: 4.8 MN stall, hydraulics
    /// resonating at 220–300 Hz).
    pub fn hydraulic() -> Self {
        Self {
            kind: ActuatorKind::Hydraulic,
            force_limit_n: 4.8e6,
            bandwidth_hz: 250.0,
            damping_ratio: 0.5,
            delay_samples: 2,
            dac_full_scale_n: 4.8e6,
        }
    }
}

/// Longest transport delay, in control periods.
pub const MAX_ACTUATOR_DELAY: usize = 64;

/// Sub-steps of the actuator per control period (for the period average).
pub const ACTUATOR_SUBSTEPS: usize = 8;

/// The actuator: delay line, exact-discretised dynamics, force limit.
///
/// With the feature `snapshot` it is serde data, delay line and dynamics
/// included (an FMU's serialized state).
#[derive(Clone, Debug)]
#[cfg_attr(feature = "snapshot", derive(Serialize, Deserialize))]
pub struct ActuatorModel {
    config: ActuatorConfig,
    queue: Deque<f64, { MAX_ACTUATOR_DELAY + 1 }>,
    state: [f64; 2],
    phi: [[f64; 2]; 2],
    gamma: [f64; 2],
}

impl ActuatorModel {
    /// Discretises the dynamics at `period_s`/8; `None` if the configuration is
    /// outside the model (ζ ∉ (0, 1) for the hydraulic one, delay too long).
    pub fn new(config: ActuatorConfig, period_s: f64) -> Option<Self> {
        let period_s = period_s / ACTUATOR_SUBSTEPS as f64;
        if config.delay_samples as usize > MAX_ACTUATOR_DELAY
            || !(config.bandwidth_hz > 0.0 && config.force_limit_n > 0.0 && config.dac_full_scale_n > 0.0)
        {
            return None;
        }
        let w = core::f64::consts::TAU * config.bandwidth_hz;
        let (phi, gamma) = match config.kind {
            ActuatorKind::Piezo => {
                let p = libm::exp(-w * period_s);
                ([[p, 0.0], [0.0, 0.0]], [1.0 - p, 0.0])
            }
            ActuatorKind::Hydraulic => {
                let z = config.damping_ratio;
                if !(z > 0.0 && z < 1.0) {
                    return None;
                }
                // x'' + 2ζω x' + ω² x = ω² u, exact zero-order hold.
                let s = z * w;
                let wd = w * libm::sqrt(1.0 - z * z);
                let e = libm::exp(-s * period_s);
                let (sn, cs) = libm::sincos(wd * period_s);
                (
                    [[e * (cs + s / wd * sn), e * sn / wd], [-e * w * w * sn / wd, e * (cs - s / wd * sn)]],
                    [1.0 - e * (cs + s / wd * sn), e * w * w * sn / wd],
                )
            }
        };
        let mut queue = Deque::new();
        for _ in 0..config.delay_samples {
            let _ = queue.push_back(0.0);
        }
        Some(Self { config, queue, state: [0.0; 2], phi, gamma })
    }

    /// The configuration.
    pub fn config(&self) -> &ActuatorConfig {
        &self.config
    }

    /// Takes the demand of this tick; returns the average force over the
    /// coming period (the demand of `delay_samples` ticks ago drives it).
    pub fn step(&mut self, demand_n: f64) -> f64 {
        self.push(demand_n);
        self.advance()
    }

    /// Queues this tick's demand (after [`Self::advance`] when the delay is
    /// one sample or more, before it when there is none).
    pub fn push(&mut self, demand_n: f64) {
        let _ = self.queue.push_back(demand_n);
    }

    /// The average force over the coming period, driven by the demand of
    /// `delay_samples` ticks ago (already queued).
    pub fn advance(&mut self) -> f64 {
        let u = self.queue.pop_front().unwrap_or(0.0);
        // Trapezoidal average of the exact sub-step outputs.
        let limit = self.config.force_limit_n;
        let mut sum = 0.5 * self.state[0].clamp(-limit, limit);
        for i in 0..ACTUATOR_SUBSTEPS {
            let [x, v] = self.state;
            self.state = [
                self.phi[0][0] * x + self.phi[0][1] * v + self.gamma[0] * u,
                self.phi[1][0] * x + self.phi[1][1] * v + self.gamma[1] * u,
            ];
            let w = if i + 1 == ACTUATOR_SUBSTEPS { 0.5 } else { 1.0 };
            sum += w * self.state[0].clamp(-limit, limit);
        }
        sum / ACTUATOR_SUBSTEPS as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sliced_adc_crc_is_crc16_ibm_3740() {
        const BYTEWISE: Crc<u16> = Crc::<u16>::new(&CRC_16_IBM_3740);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        for _ in 0..10_000 {
            let mut b = [0u8; ADC_FRAME_LEN];
            b.iter_mut().for_each(|x| *x = rng.next_u64() as u8);
            assert_eq!(adc_crc(&b), BYTEWISE.checksum(&b[..15]));
        }
    }

    #[test]
    fn adc_frame_round_trips_and_the_crc_catches_a_flipped_bit() {
        let f = AdcFrame { status: STATUS_WLENGTH_24 | STATUS_DRDY, codes: [CODE_MAX, CODE_MIN, -1, 12345] };
        let mut b = f.encode();
        assert_eq!(AdcFrame::decode(&b), Ok(f));
        b[7] ^= 0x10;
        assert!(matches!(AdcFrame::decode(&b), Err(AdcError::Crc { .. })));
    }

    #[test]
    fn dac_codes_span_the_full_scale() {
        assert_eq!(dac_encode(0.0, 1e6), [0, 0x80, 0x00]);
        assert_eq!(dac_encode(2e6, 1e6), [0, 0xFF, 0xFF]);
        assert_eq!(dac_encode(-2e6, 1e6), [0, 0x00, 0x00]);
        let f = dac_decode(&dac_encode(3.3e5, 1e6), 1e6).unwrap();
        assert!((f - 3.3e5).abs() <= 1e6 / 32768.0);
        assert_eq!(dac_decode(&[0x30, 0, 0], 1e6), None);
    }

    #[test]
    fn sensor_quantises_clips_and_is_reproducible() {
        let cfg = SensorConfig { bits: 12, ..SensorConfig::default() };
        let mut s = SensorModel::new(cfg);
        let f = s.sample([1e-4, 5000.0, 0.0, -600.0]);
        assert_eq!(f.codes[0] % (1 << 12), 0, "12 effective bits");
        assert_eq!(f.codes[1], CODE_MAX, "clipped");
        assert_eq!(f.codes[3], CODE_MIN);
        let noisy = SensorConfig { noise_rms: [1e-6, 0.1, 0.0, 0.0], ..SensorConfig::default() };
        let (mut a, mut b) = (SensorModel::new(noisy), SensorModel::new(noisy));
        let mut sum2 = 0.0;
        for _ in 0..20_000 {
            let (fa, fb) = (a.sample([0.0; 4]), b.sample([0.0; 4]));
            assert_eq!(fa, fb);
            let v = f64::from(code_to_si(fa.codes[0], 2.5e-3));
            sum2 += v * v;
        }
        let rms = (sum2 / 20_000.0).sqrt();
        assert!((rms / 1e-6 - 1.0).abs() < 0.03, "rms {rms}");
    }

    #[test]
    fn actuators_have_unit_gain_their_lag_and_their_delay() {
        let t = 1e-4;
        for cfg in [ActuatorConfig::piezo(), ActuatorConfig::hydraulic()] {
            let mut a = ActuatorModel::new(cfg, t).unwrap();
            let mut out = [0.0; 3000];
            for o in out.iter_mut() {
                *o = a.step(1e5);
            }
            // Nothing before the transport delay, then the response begins.
            let d = cfg.delay_samples as usize;
            assert!(out[..d].iter().all(|&o| o == 0.0) && out[d] > 0.0, "{:?}", cfg.kind);
            assert!((out[2999] / 1e5 - 1.0).abs() < 1e-9, "{:?}", cfg.kind);
        }
        // Piezo, no delay: the first period's average of 1 − exp(−t/τc),
        // τc = 1/(2π·1 kHz), is 1 − τc(1 − e^(−T/τc))/T.
        let mut a = ActuatorModel::new(ActuatorConfig { delay_samples: 0, ..ActuatorConfig::piezo() }, t).unwrap();
        let tc = 1.0 / (core::f64::consts::TAU * 1000.0);
        let want = 1.0 - tc * (1.0 - libm::exp(-t / tc)) / t;
        assert!((a.step(1.0) - want).abs() < 2e-3, "trapezoid of 8 exact samples");
        // The force limit holds.
        let mut a = ActuatorModel::new(ActuatorConfig::piezo(), t).unwrap();
        for _ in 0..100 {
            assert!(a.step(1e9).abs() <= 1.5e6);
        }
    }
}
