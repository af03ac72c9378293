//! Fuzzes the whole pipeline: decode, front end (16 MiB budget), lowering for every `use`,
//! cranelift compilation and a few value-iteration sweeps. See `fuzz/src/pipeline_case.rs`
//! for the properties checked and `docs/fuzzing.md` for how to run it.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = hybridc_fuzz::pipeline_case::run(data);
});
