//! The amplifier and actuator stage: the DAC command of each fresh actuator
//! frame, held when none comes (then forced to zero by the amplifier's
//! watchdog), through the actuator's delay and dynamics, with the
//! plant-side actuator faults (saturation below the rating, a failed
//! amplifier).

use serde::{Deserialize, Serialize};
use shared::devices::{dac_decode, ActuatorConfig, ActuatorModel};
use shared::wire::{ActuatorFrame, BoardStatus};

use crate::design::Design;
use crate::scenario::{InputError, Scenario};

bitflags::bitflags! {
    /// What the host's amplifier did in a tick, beside the board's own
    /// [`BoardStatus`] (bits 0–7) in the trace's `status` column.
    #[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
    pub struct HostStatus: u16 {
        /// No usable actuator frame this tick (a realtime overrun, or a frame
        /// lost, late or corrupt on the link): the amplifier held the
        /// previous command.
        const HELD = 1 << 15;
        /// Held longer than `actuator.hold_ticks`: the amplifier's watchdog
        /// forced zero force.
        const ZEROED = 1 << 14;
    }
}

/// Ticks the amplifier's policies and the actuator faults acted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct AmplifierTicks {
    /// Held the last command (no fresh frame).
    pub held: u64,
    /// Forced zero force (held too long).
    pub zeroed: u64,
    /// Clipped at `fault.actuator_limit_n`.
    pub saturated: u64,
    /// Failed (`fault.actuator_fail_at_s`).
    pub failed: u64,
}

/// What the amplifier holds: the last fresh command, the board status that
/// came with it, and the ticks since.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
struct Held {
    command_n: f64,
    status: BoardStatus,
    ticks: u32,
}

/// The amplifier, the actuator's model and its faults (serializable: the
/// FMU's saved state holds it).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Amplifier {
    model: ActuatorModel,
    dac_full_scale_n: f64,
    held: Held,
    hold_ticks: u32,
    limit_n: Option<f64>,
    fail_at: u64,
    counts: AmplifierTicks,
}

impl Amplifier {
    /// The amplifier of a scenario's design, at the plant's period.
    pub fn new(sc: &Scenario, design: &Design, period_s: f64) -> Result<Self, InputError> {
        Self::driving(sc, design.actuator, period_s)
    }

    /// The amplifier of a scenario driving `actuator` (the design's, or the
    /// scenario's resolved one where there is no design: the FMU).
    pub fn driving(sc: &Scenario, actuator: ActuatorConfig, period_s: f64) -> Result<Self, InputError> {
        let model = ActuatorModel::new(actuator, period_s)
            .ok_or_else(|| InputError("actuator: configuration outside the model".into()))?;
        Ok(Self {
            model,
            dac_full_scale_n: actuator.dac_full_scale_n,
            held: Held::default(),
            hold_ticks: sc.actuator.hold_ticks,
            limit_n: sc.fault.actuator_limit_n,
            fail_at: sc.fault.actuator_fail_at_s.map_or(u64::MAX, |s| super::tick_at(sc, s)),
            counts: AmplifierTicks::default(),
        })
    }

    /// Ticks the policies and faults acted so far.
    pub fn ticks(&self) -> AmplifierTicks {
        self.counts
    }

    /// Whether the amplifier has failed by tick `tick` (its fault contact is open).
    pub fn failed(&self, tick: u64) -> bool {
        tick >= self.fail_at
    }

    /// The force over the coming period: the actuator model's output, zero
    /// when the amplifier failed, clipped at an injected saturation.
    pub fn force(&mut self, failed: bool) -> f64 {
        let mut applied = self.model.advance();
        if failed {
            // A failed amplifier drives nothing, whatever the valve's state.
            applied = 0.0;
            self.counts.failed += 1;
        }
        if let Some(limit) = self.limit_n {
            if applied.abs() > limit {
                applied = applied.clamp(-limit, limit);
                self.counts.saturated += 1;
            }
        }
        applied
    }

    /// Takes this tick's answer: the command it carries, or the held one
    /// (then zero); queues it as the actuator's demand. Returns the command,
    /// the board's status that came with it, and what the amplifier did.
    pub fn command(&mut self, answer: Option<&ActuatorFrame>, failed: bool) -> (f64, BoardStatus, HostStatus) {
        let (command, board, host) = match answer {
            Some(f) => {
                let command = dac_decode(&f.dac, self.dac_full_scale_n).unwrap_or(0.0);
                self.held = Held { command_n: command, status: f.status, ticks: 0 };
                (command, f.status, HostStatus::empty())
            }
            // No fresh command: the amplifier holds its last one, then its
            // watchdog forces zero force.
            None => {
                let h = &mut self.held;
                h.ticks = h.ticks.saturating_add(1);
                self.counts.held += 1;
                if h.ticks > self.hold_ticks {
                    self.counts.zeroed += 1;
                    (0.0, h.status, HostStatus::HELD | HostStatus::ZEROED)
                } else {
                    (h.command_n, h.status, HostStatus::HELD)
                }
            }
        };
        self.demand(command, failed);
        (command, board, host)
    }

    /// Queues `command_n` as the actuator's demand (zero when the
    /// amplifier failed): what [`Self::command`] does with an answer's
    /// command, and the FMU with its commanded force.
    pub fn demand(&mut self, command_n: f64, failed: bool) {
        self.model.push(if failed { 0.0 } else { command_n });
    }
}
