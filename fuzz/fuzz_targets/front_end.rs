//! Fuzzes the parser and checker: no input may panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = hybridc_compiler::decode(data) {
        let _ = hybridc_compiler::front_end(text, &[], hybridc_compiler::estimate::DEFAULT_BUDGET);
    }
});
