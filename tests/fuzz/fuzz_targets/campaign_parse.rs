//! See `tests::fuzz::campaign_parse`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| tests::fuzz::campaign_parse(data));
