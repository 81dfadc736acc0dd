#![no_main]
//! Body: `sysid_fuzz_targets::equations_file` (shared with the stable corpus replay).

libfuzzer_sys::fuzz_target!(|data: &[u8]| sysid_fuzz_targets::equations_file(data));
