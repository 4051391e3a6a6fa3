//! The same link over a Unix domain socket: the transport a user would pick
//! without shared memory, behind the same [`Endpoint`] interface as iceoryx2, so
//! that the two are measured on the same closed loop (`mill-host bench`,
//! `simulate --link uds`).
//!
//! One `SOCK_STREAM` connection, the host listening at a path, the firmware
//! connecting. Each envelope is a fixed [`ENVELOPE_LEN`]-byte record: tick
//! (u64, little-endian), kind (u8), frame count (u8), the frames' lengths (4 ×
//! u8), then four [`WIRE_MAX`]-byte frame slots. Waits: `poll` reads a
//! non-blocking socket in a spin, `event` blocks in `read` (with the
//! deadline as its timeout), `hybrid` spins [`HYBRID_SPIN`] then blocks.

use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::UnixStream;
use std::time::Instant;

use shared::channel::{Frame, BUNDLE_MAX};
use shared::wire::WIRE_MAX;

use crate::{Delivery, Endpoint, EnvelopeKind, WaitMode, HYBRID_SPIN};

/// Bytes of one envelope on the socket.
pub const ENVELOPE_LEN: usize = 8 + 1 + 1 + BUNDLE_MAX + BUNDLE_MAX * WIRE_MAX;

/// One end of the socket link.
pub struct UdsEndpoint {
    stream: UnixStream,
    wait: WaitMode,
    /// Bytes of a partly received envelope.
    pending: [u8; ENVELOPE_LEN],
    filled: usize,
    /// Whether the socket is in non-blocking mode now.
    nonblocking: bool,
}

fn io(what: &str) -> impl Fn(std::io::Error) -> String + '_ {
    move |e| format!("socket: {what}: {e}")
}

impl UdsEndpoint {
    /// Wraps a connected stream.
    pub fn new(stream: UnixStream, wait: WaitMode) -> Result<Self, String> {
        let nonblocking = wait == WaitMode::Poll;
        stream.set_nonblocking(nonblocking).map_err(io("non-blocking"))?;
        Ok(Self { stream, wait, pending: [0; ENVELOPE_LEN], filled: 0, nonblocking })
    }

    fn set_nonblocking(&mut self, on: bool) -> Result<(), String> {
        if self.nonblocking != on {
            self.stream.set_nonblocking(on).map_err(io("non-blocking"))?;
            self.nonblocking = on;
        }
        Ok(())
    }

    /// Reads what is there (non-blocking) or waits up to `deadline`
    /// (blocking); `true` when a whole envelope is in `pending`.
    fn fill(&mut self, blocking_until: Option<Instant>) -> Result<bool, String> {
        match blocking_until {
            None => self.set_nonblocking(true)?,
            Some(deadline) => {
                self.set_nonblocking(false)?;
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    return Ok(false);
                }
                self.stream.set_read_timeout(Some(left)).map_err(io("timeout"))?;
            }
        }
        loop {
            match self.stream.read(&mut self.pending[self.filled..]) {
                Ok(0) => return Err("socket: the peer closed the connection".to_string()),
                Ok(n) => {
                    self.filled += n;
                    if self.filled == ENVELOPE_LEN {
                        return Ok(true);
                    }
                    if blocking_until.is_none() {
                        continue;
                    }
                }
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => return Ok(false),
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(e) => return Err(io("read")(e)),
            }
        }
    }

    fn decode(&mut self, out: &mut Delivery) -> bool {
        let b = &self.pending;
        self.filled = 0;
        let Some(kind) = EnvelopeKind::from_number(u32::from(b[8])) else { return false };
        out.tick = u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
        out.kind = kind;
        out.frames.clear();
        for i in 0..usize::from(b[9]).min(BUNDLE_MAX) {
            let len = usize::from(b[10 + i]).min(WIRE_MAX);
            let at = 10 + BUNDLE_MAX + i * WIRE_MAX;
            let _ = out.frames.push(Frame::new(&b[at..at + len]));
        }
        true
    }
}

impl Endpoint for UdsEndpoint {
    fn send(&mut self, tick: u64, kind: EnvelopeKind, frames: &[Frame]) -> Result<(), String> {
        let mut b = [0u8; ENVELOPE_LEN];
        b[..8].copy_from_slice(&tick.to_le_bytes());
        b[8] = kind as u8;
        b[9] = frames.len().min(BUNDLE_MAX) as u8;
        for (i, f) in frames.iter().take(BUNDLE_MAX).enumerate() {
            let bytes = f.bytes();
            b[10 + i] = bytes.len() as u8;
            let at = 10 + BUNDLE_MAX + i * WIRE_MAX;
            b[at..at + bytes.len()].copy_from_slice(bytes);
        }
        // A record is far below the socket buffer: a blocking write of it
        // completes at once, also on a non-blocking socket in practice; a
        // WouldBlock is retried.
        let mut sent = 0;
        while sent < ENVELOPE_LEN {
            match self.stream.write(&b[sent..]) {
                Ok(0) => return Err("socket: the peer closed the connection".to_string()),
                Ok(n) => sent += n,
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::Interrupted) => core::hint::spin_loop(),
                Err(e) => return Err(io("write")(e)),
            }
        }
        Ok(())
    }

    fn recv_until(&mut self, out: &mut Delivery, deadline: Instant) -> Result<bool, String> {
        let spin_until = match self.wait {
            WaitMode::Poll => deadline,
            WaitMode::Event => Instant::now(),
            WaitMode::Hybrid => deadline.min(Instant::now() + HYBRID_SPIN),
        };
        loop {
            let spinning = self.wait == WaitMode::Poll || Instant::now() < spin_until;
            let whole = if spinning { self.fill(None)? } else { self.fill(Some(deadline))? };
            if whole {
                if self.decode(out) {
                    return Ok(true);
                }
                continue;
            }
            if Instant::now() >= deadline {
                return Ok(false);
            }
            if spinning {
                core::hint::spin_loop();
            }
        }
    }
}
