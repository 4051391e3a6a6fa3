//! The chatter-suppression controller as it runs on a board, written against
//! embedded-hal 1.0: an SPI ADC for the sensors ([`drivers::Ads131m04`]), an
//! SPI DAC for the actuator command ([`drivers::Dac8560`]), two digital inputs
//! (the supervisory enable and an interlock), one [`controller::Controller::step`]
//! per control tick. No allocation, no panic on a bad sample.
//!
//! [`board::VirtualBoard`] backs the devices with the frames of the link; the
//! host runs it in-process, the `ipc` crate's `mill-firmware` as its own
//! process. Nothing here needs `std`.
#![no_std]
#![deny(missing_docs)]
#![forbid(unsafe_code)]

pub mod board;
pub mod controller;
pub mod detector;
pub mod drivers;
pub mod fixture;
pub mod stream;

pub use controller::{BoardConfig, Controller, TickReport};
pub use detector::{Detector, DetectorConfig};
