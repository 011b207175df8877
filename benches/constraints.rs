//! Residual + Jacobian evaluation time of the compiled Table I constraint sets
//! (polyhedral.ron, first instance of each hypothesis in its typical context, with
//! the given hypotheses stacked in as the engine accumulates them).

use criterion::{criterion_group, criterion_main, Criterion};
use polyfeat::compile::{load_library, Instance};
use polyfeat::filter::Constraints;
use polyfeat::library::LoadOptions;
use std::hint::black_box;
use std::path::Path;

fn bench(c: &mut Criterion) {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("library/polyhedral.ron");
    let cl = load_library(&p, &LoadOptions::default()).expect("polyhedral.ron compiles");
    let mut group = c.benchmark_group("table1_residual_jacobian");
    for (t, names) in [
        ("edge_face", &["F1-H1", "F1-H2", "F1-H3"][..]),
        ("face_face", &["F2-H1", "F2-H2"][..]),
        ("face_face_vertex", &["F3-H1", "F3-H2", "F3-H3"][..]),
        ("face_face_edge", &["F4-H1", "F4-H2"][..]),
    ] {
        for name in names {
            let h = cl.find(t, name).unwrap();
            let (ctx, base) = cl.typical_context(h);
            let inst = h.instantiate(&ctx).into_iter().next().unwrap();
            // The accumulated set the IEKF sees: given instances + this one.
            let mut set: Vec<&Instance> = base.iter().collect();
            set.push(&inst);
            let n = ctx.n_state;
            let rows: usize = set.iter().map(|i| i.len()).sum();
            let x: Vec<f64> = (0..n).map(|i| 0.1 + 0.01 * i as f64).collect();
            let mut res = vec![0.0; rows];
            let mut jac = vec![0.0; rows * n];
            group.bench_function(format!("{name} ({rows} rows x {n})"), |b| {
                b.iter(|| {
                    let mut r0 = 0;
                    for i in &set {
                        let m = i.len();
                        i.eval(
                            black_box(&x),
                            &mut res[r0..r0 + m],
                            &mut jac[r0 * n..(r0 + m) * n],
                        );
                        r0 += m;
                    }
                    black_box(&res);
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
