//! See `tests::fuzz::scenario_parse`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| tests::fuzz::scenario_parse(data));
