//! Fuzz the whole library pipeline: bytes -> UTF-8 -> RON -> resolve -> compile ->
//! analysis -> rendered diagnostics. Must never panic or hang.
#![no_main]

use libfuzzer_sys::fuzz_target;
use polyfeat::compile::check_source;
use polyfeat::library::{source_from_bytes, LoadOptions};

fuzz_target!(|data: &[u8]| {
    let opts = LoadOptions {
        max_bytes: 64 * 1024,
        ..LoadOptions::default()
    };
    if let Ok(src) = source_from_bytes("fuzz.ron", data.to_vec(), &opts) {
        let rep = check_source(src, &opts);
        for d in &rep.diagnostics {
            let _ = d.render(Some(&rep.source));
            let _ = d.to_json(Some(&rep.source));
        }
    }
});
