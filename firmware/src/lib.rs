//! The chatter-suppression controller, written against embedded-hal 1.0 traits.
#![no_std]
