//! The sensor chain stage: the ADC's conversion of the plant's state (noise,
//! quantisation, ranges), the plant-side sensor faults (a dropped-out
//! probe, a frozen chain), and the digital lines the board reads (the
//! supervisory enable, the interlock, the amplifier's fault contact), as
//! one sensor frame per tick.

use serde::{Deserialize, Serialize};
use shared::devices::{AdcFrame, SensorModel, CH_PROBE_Y, CODE_MAX};
use shared::plant::State;
use shared::wire::{SensorFrame, SensorStatus};

use crate::scenario::{FaultWindow, Scenario};

/// Ticks the plant-side sensor faults were active.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SensorFaultTicks {
    /// Ticks the probe was dropped out.
    pub dropout: u64,
    /// Ticks the sensor chain was frozen.
    pub stuck: u64,
}

/// The sensors, the ADC and the board's input lines (serializable: the
/// FMU's saved state holds it).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SensorChain {
    model: SensorModel,
    dropout: Option<FaultWindow>,
    stuck: Option<FaultWindow>,
    /// The last live conversion (what a frozen chain repeats).
    last_adc: AdcFrame,
    /// Ticks from which the enable is high, and from which it is low again.
    enable: (u64, u64),
    /// Tick from which the external interlock is open.
    interlock: u64,
    seq: u32,
    counts: SensorFaultTicks,
}

impl SensorChain {
    /// The chain of a scenario.
    pub fn new(sc: &Scenario) -> Self {
        let tick_at = |s: f64| super::tick_at(sc, s);
        let c = &sc.controller;
        Self {
            model: SensorModel::new(sc.sensor),
            dropout: sc.fault.sensor_dropout,
            stuck: sc.fault.sensor_stuck,
            last_adc: AdcFrame::default(),
            enable: (tick_at(c.enable_at_s), c.disable_at_s.map_or(u64::MAX, tick_at)),
            interlock: c.interlock_at_s.map_or(u64::MAX, tick_at),
            seq: 0,
            counts: SensorFaultTicks::default(),
        }
    }

    /// Full scale of each ADC channel, SI.
    pub fn full_scale(&self) -> [f64; 4] {
        self.model.config().full_scale
    }

    /// Ticks the plant-side faults were active so far.
    pub fn fault_ticks(&self) -> SensorFaultTicks {
        self.counts
    }

    /// The ADC's conversion at `t_s` of the state (with the chock
    /// accelerations `[ẍ, ÿ]`), with the plant-side sensor faults: what
    /// [`Self::sample`] puts in the frame, and what the FMU's sensor
    /// outputs read.
    pub fn convert(&mut self, t_s: f64, state: &State, accel: [f64; 2]) -> AdcFrame {
        let [xdd, ydd] = accel;
        let mut adc = self.model.sample([state.y_m, ydd, state.x_m, xdd]);
        // A frozen chain repeats its last live conversion, DRDY and all.
        if self.stuck.is_some_and(|w| w.contains(t_s)) {
            adc = self.last_adc;
            self.counts.stuck += 1;
        } else {
            self.last_adc = adc;
        }
        // An open eddy-current probe reads full scale.
        if self.dropout.is_some_and(|w| w.contains(t_s)) {
            adc.codes[CH_PROBE_Y] = CODE_MAX;
            self.counts.dropout += 1;
        }
        adc
    }

    /// Tick `tick` at `t_s`: the conversion of the state (with the chock
    /// accelerations `[ẍ, ÿ]`) and the sensor frame that carries it;
    /// `failed` is the amplifier's fault contact.
    pub fn sample(
        &mut self,
        tick: u64,
        t_s: f64,
        state: &State,
        accel: [f64; 2],
        failed: bool,
    ) -> (AdcFrame, SensorFrame) {
        let adc = self.convert(t_s, state, accel);
        let mut status = SensorStatus::empty();
        if tick >= self.enable.0 && tick < self.enable.1 {
            status |= SensorStatus::ENABLE;
        }
        if tick >= self.interlock {
            status |= SensorStatus::EXT_FAULT;
        }
        if failed {
            status |= SensorStatus::ACT_FAULT;
        }
        let frame = SensorFrame { seq: self.seq, tick, status, adc: adc.encode() };
        self.seq = self.seq.wrapping_add(1);
        (adc, frame)
    }
}
