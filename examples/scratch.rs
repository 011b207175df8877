use nalgebra::{DVector, Vector3, Vector6};
use polyfeat::filter::iekf::{
    project, unlift, CfLift, Information, Normalisation, ProjectionConfig,
};
use polyfeat::filter::nmskf::{default_prior_cov, Nmskf, NmskfConfig};
use polyfeat::filter::{NoiseModel, PriorConfig};
use polyfeat::geometry::{exp_so3, Pose, Sample};
use polyfeat::model::EcKind;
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
fn main() {
    for k in [1usize, 2, 4, 8] {
        let noise = NoiseModel::paper_sensor().inflated(5.0, 50.0);
        let mut f = Nmskf::new(NmskfConfig::new(noise)).unwrap();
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
        let kinds = vec![EcKind::VertexFace; k];
        let post = f.posterior();
        let lift = CfLift::new(&kinds);
        let norm = Normalisation::new(&kinds);
        let xi = unlift(&kinds, &post.mu, &post.lin);
        let t0 = std::time::Instant::now();
        let info = Information::from_posterior(&post).unwrap();
        let t1 = t0.elapsed();
        let pr = project(&info, &lift, &norm, &[], &xi, &ProjectionConfig::default()).unwrap();
        println!(
            "k {k} info {:?} total {:?} iters {} conv {}",
            t1,
            t0.elapsed(),
            pr.iterations,
            pr.converged
        );
    }
}
