#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| alc_fuzz::run("rlog", data));
