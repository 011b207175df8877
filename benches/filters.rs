//! Per-sample NMSKF update and IEKF projection cost for 1, 2, 4 and 8 v-f ECs.
//! Target (issue 2): ≤ 5 µs per EC per sample for the NMSKF update. The update is
//! measured without friction and with the pipeline's friction model (`μ = 0.2`, the
//! sliding directions from the pose history; in the engine's configuration, central
//! differences over the poses before and after each sample, `Nmskf::update_ahead`,
//! and the pose rows averaged over the engine's window, `EngineConfig::pose_row_window`).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::{DVector, Vector3, Vector6};
use polyfeat::filter::iekf::{
    project, unlift, CfLift, Information, Normalisation, ProjectionConfig,
};
use polyfeat::filter::nmskf::{default_prior_cov, Nmskf, NmskfConfig, FRICTION_AHEAD};
use polyfeat::filter::{NoiseModel, PriorConfig};
use polyfeat::geometry::{exp_so3, Pose, Sample};
use polyfeat::model::EcKind;
use std::hint::black_box;

/// `k` coplanar object vertices kept on one environment face (the floor) while the
/// object slides and turns on it: a consistent k-EC demonstration.
fn sample(k: usize, i: usize) -> Sample {
    let s = i as f64 * 0.05;
    let n = Vector3::new(0.0, 0.0, 1.0);
    let r0 = exp_so3(&Vector3::new(std::f64::consts::PI, 0.0, 0.0));
    let r = exp_so3(&(n * (0.5 * s.sin()))) * r0;
    let pose = Pose {
        r,
        t: Vector3::new(0.1 * s.cos(), 0.05 * (1.3 * s).sin(), 0.3),
    };
    let mut w = Vector6::zeros();
    for j in 0..k {
        let a = j as f64 * 2.4;
        let p = Vector3::new(0.15 * a.cos(), 0.15 * a.sin(), 0.3);
        let u = r.transpose() * n;
        let m = p.cross(&u);
        w += Vector6::new(u[0], u[1], u[2], m[0], m[1], m[2]) * (20.0 + 5.0 * (s + a).sin());
    }
    Sample {
        t: s,
        pose,
        wrench: w,
    }
}

fn filter(k: usize, friction: f64, pose_information: bool, window: usize) -> Nmskf {
    let noise = NoiseModel::paper_sensor().inflated(5.0, 50.0);
    let mut cfg = NmskfConfig::new(noise);
    cfg.friction = friction;
    cfg.track_pose_information = pose_information;
    cfg.pose_row_window = window;
    let mut f = Nmskf::new(cfg).unwrap();
    let prior = PriorConfig::default();
    for j in 0..k {
        let a = j as f64 * 2.4;
        let x0 = DVector::from_vec(vec![
            0.15 * a.cos() + 0.02,
            0.15 * a.sin() - 0.01,
            0.25,
            0.05,
            -0.03,
            1.0,
            0.05,
        ]);
        f.add_contact(
            EcKind::VertexFace,
            &x0,
            &default_prior_cov(EcKind::VertexFace, &prior),
        )
        .unwrap();
    }
    for i in 0..200 {
        f.update(&sample(k, i)).unwrap();
    }
    f
}

fn bench(c: &mut Criterion) {
    // The engine's configuration: friction with the samples ahead, the pose
    // information it keeps for `EngineConfig::wrench_information`, and its pose rows'
    // window.
    let window = polyfeat::engine::EngineConfig::default().pose_row_window;
    for (group, friction, pose_information, ahead, window) in [
        ("nmskf_update", 0.0, false, 0, 0),
        ("nmskf_update_friction", 0.2, false, 0, 0),
        ("nmskf_update_engine", 0.2, true, FRICTION_AHEAD, window),
    ] {
        let mut g = c.benchmark_group(group);
        for k in [1usize, 2, 4, 8] {
            let f0 = filter(k, friction, pose_information, window);
            let samples: Vec<Sample> = (200..1200 + ahead).map(|i| sample(k, i)).collect();
            g.bench_with_input(BenchmarkId::from_parameter(k), &k, |b, _| {
                let mut f = f0.clone();
                let mut i = 0;
                b.iter(|| {
                    let j = i % 1000;
                    i += 1;
                    let next = &samples[j + 1..j + 1 + ahead];
                    black_box(f.update_ahead(black_box(&samples[j]), next).unwrap());
                })
            });
        }
        g.finish();
    }
    let mut g = c.benchmark_group("iekf_projection");
    for k in [1usize, 2, 4, 8] {
        let f = filter(k, 0.0, false, 0);
        let kinds = vec![EcKind::VertexFace; k];
        let post = f.posterior();
        let lift = CfLift::new(&kinds);
        let norm = Normalisation::new(&kinds);
        let xi = unlift(&kinds, &post.mu, &post.lin);
        g.bench_with_input(BenchmarkId::from_parameter(k), &k, |b, _| {
            b.iter(|| {
                let info = Information::from_posterior(black_box(&post)).unwrap();
                black_box(
                    project(&info, &lift, &norm, &[], &xi, &ProjectionConfig::default()).unwrap(),
                );
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
