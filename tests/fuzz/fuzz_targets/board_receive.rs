//! See `tests::fuzz::board_receive`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| tests::fuzz::board_receive(data));
