//! Telemetry for outside taps: `mill/<run>/telemetry`, publish-subscribe
//! (taps want a queue; one loan per sample), every `link.telemetry_every`
//! ticks. The payload is `#[repr(C)]` under the type name `MillTelemetry`,
//! so that the Python tap (`examples/telemetry_tap.py`) reads it as is.

use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;

use crate::iceoryx::Iceoryx2Endpoint;

/// What an outside tap sees each (decimated) tick.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("MillTelemetry")]
pub struct Telemetry {
    /// Plant tick.
    pub tick: u64,
    /// Simulated time.
    pub t_s: f64,
    /// Horizontal roll displacement.
    pub x_m: f64,
    /// Vertical roll displacement.
    pub y_m: f64,
    /// Entry film thickness.
    pub z_m: f64,
    /// Horizontal velocity.
    pub xdot_m_s: f64,
    /// Vertical velocity.
    pub ydot_m_s: f64,
    /// Applied actuator force.
    pub u_y_n: f64,
    /// Commanded actuator force.
    pub u_cmd_n: f64,
    /// Actuator frame status bits.
    pub status: u32,
    /// Reserved (keeps the layout 8-byte aligned).
    pub _reserved: u32,
}

/// The telemetry publisher of a run.
pub struct TelemetryPublisher(Publisher<ipc::Service, Telemetry, ()>);

impl TelemetryPublisher {
    /// Opens `mill/<run_id>/telemetry` on the endpoint's node.
    pub fn open(ep: &Iceoryx2Endpoint, run_id: &str) -> Result<Self, String> {
        let name = format!("mill/{run_id}/telemetry");
        let service = ep
            .node()
            .service_builder(&ServiceName::new(&name).map_err(|e| format!("{name}: {e:?}"))?)
            .publish_subscribe::<Telemetry>()
            .open_or_create()
            .map_err(|e| format!("iceoryx2: telemetry service: {e:?}"))?;
        let publisher =
            service.publisher_builder().create().map_err(|e| format!("iceoryx2: telemetry publisher: {e:?}"))?;
        Ok(Self(publisher))
    }

    /// Publishes one sample; a full queue or a failed loan drops it (a tap
    /// must never slow the loop).
    pub fn publish(&self, sample: &Telemetry) {
        if let Ok(s) = self.0.loan_uninit() {
            let _ = s.write_payload(*sample).send();
        }
    }
}
