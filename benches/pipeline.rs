//! The whole pipeline (`engine::run`, every hypothesis test included) on the simulated
//! `cube_in_corner` demonstration (≈ 4300 samples at 10 Hz).
//! Target (issue 4): under 0.43 s, i.e. at least 1000× faster than real time. Also the
//! same run with the IEKF projection's geodesic acceleration, with the pose rows on the
//! contact manifold (alone and with the acceleration), and the simulator alone.

use criterion::{criterion_group, criterion_main, Criterion};
use polyfeat::compile::load_library_source;
use polyfeat::diag::SourceFile;
use polyfeat::engine::{run, EngineConfig};
use polyfeat::library::LoadOptions;
use polyfeat::sim::{scenario, simulate};
use std::hint::black_box;
use std::time::Duration;

fn pipeline(c: &mut Criterion) {
    let lib = load_library_source(
        SourceFile::new(
            "library/polyhedral.ron",
            include_str!("../library/polyhedral.ron"),
        ),
        &LoadOptions::default(),
    )
    .expect("the shipped library compiles");
    let cfg = EngineConfig::from_library(&lib);
    let sim = simulate(&scenario("cube_in_corner").expect("built-in scenario"), 1)
        .expect("the simulator runs");
    let n = sim.samples.len();
    let mut g = c.benchmark_group("pipeline");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    g.bench_function(format!("cube_in_corner_{n}_samples"), |b| {
        b.iter(|| {
            let out = run(&lib, &cfg, black_box(&sim.samples), &mut |_| {}).expect("runs");
            black_box(out.model.segments.len())
        })
    });
    // The same run with the projection's geodesic acceleration (off by default, see
    // `ProjectionConfig::geodesic_acceleration`: faster, but it decides worse).
    let mut accelerated = cfg;
    accelerated.projection.geodesic_acceleration = Some(0);
    g.bench_function(format!("cube_in_corner_{n}_samples_accelerated"), |b| {
        b.iter(|| {
            let out = run(&lib, &accelerated, black_box(&sim.samples), &mut |_| {}).expect("runs");
            black_box(out.model.segments.len())
        })
    });
    // The pose rows on the contact manifold (`EngineConfig::project_pose`, off by
    // default), alone and with the acceleration (README, *The pose rows on the contact
    // manifold*).
    let projected = EngineConfig {
        project_pose: true,
        ..cfg
    };
    let projected_accelerated = EngineConfig {
        project_pose: true,
        ..accelerated
    };
    for (name, c) in [
        ("projected", &projected),
        ("projected_accelerated", &projected_accelerated),
    ] {
        g.bench_function(format!("cube_in_corner_{n}_samples_{name}"), |b| {
            b.iter(|| {
                let out = run(&lib, c, black_box(&sim.samples), &mut |_| {}).expect("runs");
                black_box(out.model.segments.len())
            })
        });
    }
    g.finish();
}

/// The simulator on the same scenario and seed (it was a timed test, "well under
/// 100 ms"; a speed figure belongs to a benchmark).
fn simulator(c: &mut Criterion) {
    let s = scenario("cube_in_corner").expect("built-in scenario");
    c.bench_function("simulate/cube_in_corner", |b| {
        b.iter(|| black_box(simulate(black_box(&s), 1).expect("the simulator runs")))
    });
}

criterion_group!(benches, pipeline, simulator);
criterion_main!(benches);
