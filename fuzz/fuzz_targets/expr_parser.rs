//! Fuzz the expression language: parse, then check and compile against the
//! polyhedral scope and evaluate. Must never panic or hang.
#![no_main]

use libfuzzer_sys::fuzz_target;
use polyfeat::expr::{self, MapScope};

fuzz_target!(|data: &[u8]| {
    let Ok(src) = std::str::from_utf8(data) else {
        return;
    };
    let _ = expr::parse(src);
    let mut scope = MapScope::with_builtins();
    for k in expr::polyhedral_kinds() {
        scope.add_kind(k);
    }
    scope.bind_feature("v1", "vertex", 0);
    scope.bind_feature("v2", "vertex", 1);
    scope.bind_feature("f1", "face", 2);
    if let Ok(cc) = expr::compile(src, &scope) {
        let x = [0.5; 16];
        let offsets = [0, 3, 6];
        let mut ws = cc.workspace();
        let mut res = vec![0.0; cc.n_residuals()];
        let mut jac = vec![0.0; cc.n_residuals() * x.len()];
        let _ = cc.eval(&x, &offsets, &mut ws, &mut res, &mut jac);
    }
});
