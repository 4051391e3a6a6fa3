//! What one run reports, as the JSON of `mill-host simulate` (and of each
//! run of `mill-host run` and each case of a `simulate` campaign): the
//! digest, the amplitudes, the design and its margins, the faults, the
//! link's timing and the board's instruction counts.

use std::path::Path;

use serde::Serialize;

use shared::channel::{Injected, RxCounters};
use shared::control::{LawParams, LtiForm};
use shared::Words;

use crate::link::{percentile_us, sorted, LinkStats, Samples};
use crate::scenario::Scenario;
use crate::sim::{self, BadSamples};

/// The JSON summary of one run.
#[derive(Serialize)]
pub struct Summary {
    digest: String,
    complete: bool,
    link: &'static str,
    /// Over a link; `null` in-process.
    overruns: Option<u64>,
    p99_us: Option<f64>,
    timing: Option<Timing>,
    /// A board image's instruction counts per tick (`--link qemu`, and a
    /// board on a serial line that counts); `null` otherwise.
    board_instructions: Option<BoardInstructions>,
    model: &'static str,
    samples: u64,
    duration_s: f64,
    out: Option<String>,
    x_amplitude_m: f64,
    y_amplitude_m: f64,
    poincare_y_spread_m: f64,
    poincare_x_spread_m: f64,
    peak_y_m: f64,
    /// Whether the run stayed within the slab kinematics (peak |ẏ| below
    /// the limit, docs/model.md §3.5); `false`: its amplitudes are extrapolated.
    valid: bool,
    validity: KinematicValidity,
    controller: Controller,
    actuator: Actuator,
    peak_force_n: f64,
    peak_command_n: f64,
    limited_ticks: u64,
    /// `None`: no actuator frame arrived to say.
    fault_ticks: Option<u64>,
    status_seen: u16,
    faults: Faults,
    /// Retunes from outside the run (`controller.retune = on`): taken, refused.
    retunes: sim::RetuneCounts,
}

/// What `valid` compares.
#[derive(Serialize)]
struct KinematicValidity {
    /// The vertical roll velocity at which the slab model refuses the state.
    limit_velocity_m_s: f64,
    /// The run's largest |ẏ|.
    peak_velocity_m_s: f64,
}

#[derive(Serialize)]
struct Controller {
    law: &'static str,
    /// c_a of the velocity law; `null` for the others.
    velocity_gain_n_s_m: Option<f32>,
    /// The velocity law's observer gains; `null` for the others.
    observer_gains: Option<[f32; 2]>,
    /// g of the delayed law; `null` for the others.
    delay_gain_n_m: Option<f32>,
    /// τ of the delayed law; `null` for the others.
    delay_s: Option<f64>,
    /// A law as data; `null` for the built-ins.
    lti: Option<LtiLaw>,
    target_damping_ratio: Option<f64>,
    loop_lag_deg: f64,
    force_limit_n: f32,
    bad_sample_tolerance: u16,
    stuck_samples: u16,
    /// `null` when the law is off (or the model could not be built).
    margins: Option<Margins>,
}

/// A law as data, as the board runs it.
#[derive(Serialize)]
struct LtiLaw {
    /// `state-space` or `sections`.
    form: &'static str,
    order: usize,
    inputs: Vec<&'static str>,
    gain: f32,
    /// `controller.law_file`, if the law came from one.
    file: Option<String>,
}

/// Stability margins of the sampled loop; the infinite ones (no crossing)
/// are `null`. The closed loop's poles as continuous rates, least damped
/// first (the delay lines' zero poles left out).
#[derive(Serialize)]
struct Margins {
    gain_margin_db: f64,
    gain_margin_hz: f64,
    phase_margin_deg: f64,
    crossover_hz: f64,
    delay_margin_s: f64,
    /// Every closed-loop pole inside the unit circle.
    closed_loop_stable: Option<bool>,
    closed_loop_poles: Vec<Pole>,
}

#[derive(Serialize)]
struct Pole {
    growth_1_s: f64,
    frequency_hz: f64,
}

#[derive(Serialize)]
struct Actuator {
    kind: &'static str,
    force_limit_n: f64,
    bandwidth_hz: f64,
    delay_samples: u16,
    hold_ticks: u32,
}

/// What was injected and what each receiving side counted.
#[derive(Serialize)]
struct Faults {
    sensor_link: SensorLink,
    actuator_link: ActuatorLink,
    held_ticks: u64,
    zeroed_ticks: u64,
    saturated_ticks: u64,
    failed_ticks: u64,
    dropout_ticks: u64,
    stuck_ticks: u64,
    /// `None`: the board's counts never arrived (its status rides on its
    /// actuator frames).
    bad_sample_ticks: Option<BadSamples>,
}

#[derive(Serialize)]
struct SensorLink {
    injected: Injected,
    /// `None`: the board's counts never arrived (not reported is not zero).
    detected_by_board: Option<RxCounters>,
}

#[derive(Serialize)]
struct ActuatorLink {
    injected: Injected,
    detected_by_host: RxCounters,
}

/// Latency and execution statistics of a run over a link.
#[derive(Serialize)]
struct Timing {
    ticks: u64,
    overruns: u64,
    grace_overruns: u64,
    late_answers: u64,
    late_starts: u64,
    start_lag_us: Distribution,
    grace_s: f64,
    response_budget_us: f64,
    latency_us: Distribution,
    p99_us: f64,
    host_exec_us: Distribution,
    firmware_exec_us: Distribution,
    firmware_pid: u32,
}

/// A board image's instructions per controller tick (`Answer.instructions`)
/// and per whole record (`Answer.handling`), against the board's tick.
#[derive(Serialize)]
struct BoardInstructions {
    p50: u32,
    p99: u32,
    max: u32,
    /// `max` over the cycles of one control period at 168 MHz (16,800 at
    /// 10 kHz), at one instruction per cycle.
    share_of_tick: f64,
    tick_cycles: f64,
    record_p50: u32,
    record_p99: u32,
    record_max: u32,
    count: usize,
}

impl BoardInstructions {
    fn new(sc: &Scenario, link: &LinkStats) -> Option<Self> {
        if link.board_instructions.is_empty() {
            return None;
        }
        let (ins, rec) = (sorted(&link.board_instructions), sorted(&link.board_handling));
        let q = |s: &[u32], p: f64| (1000.0 * percentile_us(s, p)).round() as u32;
        let tick_cycles = crate::link::board::BOARD_CLOCK_HZ / sc.plant.control_rate_hz;
        Some(Self {
            p50: q(&ins, 50.0),
            p99: q(&ins, 99.0),
            max: q(&ins, 100.0),
            share_of_tick: f64::from(q(&ins, 100.0)) / tick_cycles,
            tick_cycles,
            record_p50: q(&rec, 50.0),
            record_p99: q(&rec, 99.0),
            record_max: q(&rec, 100.0),
            count: ins.len(),
        })
    }
}

/// Percentiles of a set of durations.
#[derive(Serialize)]
struct Distribution {
    p50_us: f64,
    p99_us: f64,
    p99_9_us: f64,
    max_us: f64,
    count: usize,
}

impl Distribution {
    fn new(s: &Samples) -> Self {
        Self {
            p50_us: s.percentile_us(50.0),
            p99_us: s.percentile_us(99.0),
            p99_9_us: s.percentile_us(99.9),
            max_us: s.percentile_us(100.0),
            count: s.len(),
        }
    }
}

impl Timing {
    fn new(sc: &Scenario, link: &LinkStats) -> Self {
        Self {
            ticks: link.ticks,
            overruns: link.overruns,
            grace_overruns: link.grace_overruns,
            late_answers: link.late_answers,
            late_starts: link.late_starts,
            start_lag_us: Distribution::new(&link.start_lag_ns),
            grace_s: sc.link.grace_s,
            response_budget_us: 1e6 * sc.link.response_budget / sc.plant.control_rate_hz,
            latency_us: Distribution::new(&link.latency_ns),
            p99_us: link.latency_us(99.0),
            host_exec_us: Distribution::new(&link.host_exec_ns),
            firmware_exec_us: Distribution::new(&link.firmware_exec_ns),
            firmware_pid: link.firmware_pid,
        }
    }
}

impl Faults {
    fn new(f: &sim::FaultStats) -> Self {
        Self {
            sensor_link: SensorLink {
                injected: f.sensor_injected,
                detected_by_board: f.board_reported.then_some(f.board_rx),
            },
            actuator_link: ActuatorLink { injected: f.actuator_injected, detected_by_host: f.host_rx },
            held_ticks: f.held_ticks,
            zeroed_ticks: f.zeroed_ticks,
            saturated_ticks: f.saturated_ticks,
            failed_ticks: f.failed_ticks,
            dropout_ticks: f.dropout_ticks,
            stuck_ticks: f.stuck_ticks,
            bad_sample_ticks: f.board_reported.then_some(f.bad_samples),
        }
    }
}

impl Summary {
    pub fn new(sc: &Scenario, s: &sim::RunSummary, out: Option<&Path>) -> Self {
        let law = &s.design.board.law;
        let margins = match law.law {
            LawParams::Off => None,
            _ => sim::build_model(&sc.plant).ok().map(|m| {
                let sampled = crate::sampled_loop::SampledLoop::new(&s.design, &m);
                let g = sampled.margins();
                let mut poles = sampled.modes(1.0).unwrap_or_default();
                poles.sort_by(|a, b| b.growth_1_s.total_cmp(&a.growth_1_s));
                Margins {
                    gain_margin_db: g.gain_margin_db(),
                    gain_margin_hz: g.gain_margin_hz,
                    phase_margin_deg: g.phase_margin_deg,
                    crossover_hz: g.crossover_hz,
                    delay_margin_s: g.delay_margin_s,
                    closed_loop_stable: sampled.dominant(1.0).map(|d| d.growth_1_s < 0.0),
                    closed_loop_poles: poles
                        .into_iter()
                        .map(|p| Pole { growth_1_s: p.growth_1_s, frequency_hz: p.frequency_hz })
                        .collect(),
                }
            }),
        };
        let (velocity, delayed, lti) = match &law.law {
            LawParams::Velocity(v) => (Some(v), None, None),
            LawParams::DelayedDisplacement(d) => (None, Some(d), None),
            LawParams::Lti(l) => (None, None, Some(l)),
            LawParams::Off => (None, None, None),
        };
        Self {
            digest: s.digest.clone(),
            complete: true,
            link: s.link_name,
            overruns: s.link.as_ref().map(|l| l.overruns),
            p99_us: s.link.as_ref().map(|l| l.latency_us(99.0)),
            timing: s.link.as_ref().map(|l| Timing::new(sc, l)),
            board_instructions: s.link.as_ref().and_then(|l| BoardInstructions::new(sc, l)),
            model: sc.plant.fidelity.as_str(),
            samples: s.samples,
            duration_s: s.duration_s,
            out: out.map(|p| p.display().to_string()),
            x_amplitude_m: s.x.amplitude(),
            y_amplitude_m: s.y.amplitude(),
            poincare_y_spread_m: s.y.strobe_spread(),
            poincare_x_spread_m: s.x.strobe_spread(),
            peak_y_m: s.peak_y_m,
            valid: s.kinematics_valid(),
            validity: KinematicValidity { limit_velocity_m_s: s.limit_ydot_m_s, peak_velocity_m_s: s.peak_ydot_m_s },
            controller: Controller {
                law: law.law.kind().as_str(),
                velocity_gain_n_s_m: velocity.map(|v| v.gain_n_s_m),
                observer_gains: velocity.map(|v| v.observer_gains),
                delay_gain_n_m: delayed.map(|d| d.gain_n_m),
                delay_s: delayed.map(|d| f64::from(d.delay_samples) * f64::from(law.period_s)),
                lti: lti.map(|l| LtiLaw {
                    form: match l.form {
                        LtiForm::StateSpace { .. } => "state-space",
                        LtiForm::Sections(_) => "sections",
                    },
                    order: l.order(),
                    inputs: l.inputs.as_slice().iter().map(|s| s.as_str()).collect(),
                    gain: l.gain,
                    file: sc.controller.lti.file.clone(),
                }),
                target_damping_ratio: s.design.target_damping_ratio,
                loop_lag_deg: s.design.loop_lag_rad.to_degrees(),
                force_limit_n: law.output.force_limit_n,
                bad_sample_tolerance: s.design.board.bad_sample_tolerance,
                stuck_samples: s.design.board.stuck_samples,
                margins,
            },
            actuator: Actuator {
                kind: sc.actuator.kind.as_str(),
                force_limit_n: s.design.actuator.force_limit_n,
                bandwidth_hz: s.design.actuator.bandwidth_hz,
                delay_samples: s.design.actuator.delay_samples,
                hold_ticks: sc.actuator.hold_ticks,
            },
            peak_force_n: s.peak_force_n,
            peak_command_n: s.peak_command_n,
            limited_ticks: s.limited_ticks,
            fault_ticks: s.faults.board_reported.then_some(s.fault_ticks),
            status_seen: s.status_seen,
            faults: Faults::new(&s.faults),
            retunes: s.retunes,
        }
    }
}
