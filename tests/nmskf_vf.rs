//! The NMSKF → IEKF cascade on a vertex-face contact generated here independently of
//! the simulator: a random plane, a random vertex, random strongly excited poses that
//! keep the vertex exactly on the plane, the wrench of a pure normal force, Gaussian
//! sensor noise. Checks: accuracy against the truth, honest covariances (NEES), no
//! collapse to the trivial solution x′ = 0, and that the SNIS stays quiet.

use nalgebra::{DVector, Vector3, Vector6};
use polyfeat::filter::consistency::Snis;
use polyfeat::filter::iekf::{
    project, unlift, CfLift, Information, Normalisation, ProjectionConfig,
};
use polyfeat::filter::nmskf::{default_prior_cov, relinearise_due, Nmskf, NmskfConfig};
use polyfeat::filter::{NoiseModel, PriorConfig};
use polyfeat::geometry::{exp_so3, Pose, Sample};
use polyfeat::model::init::vertex_face_from_wrench;
use polyfeat::model::EcKind;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

struct Truth {
    n: Vector3<f64>,
    d: f64,
    p: Vector3<f64>,
}

fn unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    let nd = Normal::new(0.0, 1.0).unwrap();
    Vector3::new(nd.sample(rng), nd.sample(rng), nd.sample(rng)).normalize()
}

fn generate(seed: u64, samples: usize, noise: &NoiseModel, amp_deg: f64) -> (Truth, Vec<Sample>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = unit(&mut rng);
    let d = rng.random_range(-1.0..1.0);
    let p = Vector3::new(
        rng.random_range(-0.2..0.2),
        rng.random_range(-0.2..0.2),
        rng.random_range(0.2..0.4),
    );
    let r0 = exp_so3(&(unit(&mut rng) * rng.random_range(0.0..3.0)));
    let ph: Vec<f64> = (0..9)
        .map(|_| rng.random_range(0.0..std::f64::consts::TAU))
        .collect();
    let amp = amp_deg.to_radians();
    let sd: Vec<f64> = (0..12).map(|i| noise.pose[(i % 6, i % 6)].sqrt()).collect();
    let sw: Vec<f64> = (0..6).map(|i| noise.wrench[(i, i)].sqrt()).collect();
    let nd = Normal::new(0.0, 1.0).unwrap();
    let mut out = Vec::with_capacity(samples);
    for k in 0..samples {
        let s = k as f64 / samples as f64 * std::f64::consts::TAU;
        let th = Vector3::new(
            amp * (3.0 * s + ph[0]).sin(),
            amp * (5.0 * s + ph[1]).sin(),
            amp * (7.0 * s + ph[2]).sin(),
        );
        let r = r0 * exp_so3(&th);
        let t0 = Vector3::new(
            0.1 * (2.0 * s + ph[3]).sin(),
            0.1 * (4.0 * s + ph[4]).sin(),
            0.1 * (6.0 * s + ph[5]).sin(),
        );
        let t = t0 + n * (d - n.dot(&(r * p + t0)));
        let pose = Pose { r, t };
        let phi = 25.0 + 10.0 * (9.0 * s + ph[6]).sin();
        let u = r.transpose() * n;
        let m = p.cross(&u);
        let mut w = Vector6::new(u[0], u[1], u[2], m[0], m[1], m[2]) * phi;
        for (i, wi) in w.iter_mut().enumerate() {
            *wi += sw[i] * nd.sample(&mut rng);
        }
        let dz = Vector6::from_fn(|i, _| sd[i] * nd.sample(&mut rng));
        out.push(Sample {
            t: k as f64 * 0.1,
            pose: pose.perturbed(&dz),
            wrench: w,
        });
    }
    (Truth { n, d, p }, out)
}

struct Run {
    x: DVector<f64>,
    cov: nalgebra::DMatrix<f64>,
    fired: usize,
    iterations: usize,
}

fn run(samples: &[Sample], noise: NoiseModel) -> Run {
    let prior = PriorConfig::default();
    let mut f = Nmskf::new(NmskfConfig::new(noise)).unwrap();
    let x0 = vertex_face_from_wrench(&samples[0].wrench, &samples[0].pose, 1.0).unwrap();
    let x0 = DVector::from_row_slice(&x0);
    f.add_contact(
        EcKind::VertexFace,
        &x0,
        &default_prior_cov(EcKind::VertexFace, &prior),
    )
    .unwrap();
    let mut snis = Snis::new(6, 0.005);
    let mut fired = 0;
    let lift = CfLift::new(&[EcKind::VertexFace]);
    let norm = Normalisation::new(&[EcKind::VertexFace]);
    let mut last = None;
    for (k, s) in samples.iter().enumerate() {
        let info = f.update(s).unwrap();
        if snis.push(info.nis, info.n_h).fired {
            fired += 1;
        }
        // Re-linearise the noise Jacobians at the minimal estimate now and then.
        if relinearise_due(k + 1) {
            let post = f.posterior();
            let inf = Information::from_posterior(&post).unwrap();
            let xi = unlift(&post.kinds, &post.mu, &post.lin);
            let pr = project(&inf, &lift, &norm, &[], &xi, &ProjectionConfig::default()).unwrap();
            f.set_linearisation(0, pr.x.as_slice());
            last = Some(pr);
        }
    }
    let post = f.posterior();
    let inf = Information::from_posterior(&post).unwrap();
    let xi = last
        .map(|p| p.x)
        .unwrap_or_else(|| unlift(&post.kinds, &post.mu, &post.lin));
    let pr = project(&inf, &lift, &norm, &[], &xi, &ProjectionConfig::default()).unwrap();
    Run {
        x: pr.x,
        cov: pr.cov,
        fired,
        iterations: pr.iterations,
    }
}

fn error(t: &Truth, x: &DVector<f64>) -> DVector<f64> {
    DVector::from_vec(vec![
        x[0] - t.p[0],
        x[1] - t.p[1],
        x[2] - t.p[2],
        x[3] - t.n[0],
        x[4] - t.n[1],
        x[5] - t.n[2],
        x[6] - t.d,
    ])
}

#[test]
fn vf_cascade_is_accurate_and_its_covariance_is_honest() {
    let noise = NoiseModel::paper_sensor();
    let seeds = 40;
    let mut nees_sum = 0.0;
    let mut fired = 0;
    for seed in 0..seeds {
        let (truth, samples) = generate(seed, 700, &noise, 15.0);
        let r = run(&samples, noise);
        let e = error(&truth, &r.x);
        // No collapse: the estimated normal is a unit vector close to the truth.
        let nrm = Vector3::new(r.x[3], r.x[4], r.x[5]);
        assert!((nrm.norm() - 1.0).abs() < 1e-9);
        assert!(
            nrm.dot(&truth.n) > 0.999,
            "seed {seed}: normal {nrm} vs {}",
            truth.n
        );
        assert!(
            e.rows(0, 3).amax() < 2e-3,
            "seed {seed}: vertex error {}",
            e.rows(0, 3)
        );
        assert!(r.iterations < 60);
        let pinv = r.cov.clone().pseudo_inverse(1e-14).unwrap();
        nees_sum += e.dot(&(&pinv * &e));
        fired += r.fired;
    }
    let nees = nees_sum / seeds as f64;
    // Average NEES of a 6-dof estimate over 40 seeds: 95 % band of χ²(240)/40.
    let lo = 199.2 / seeds as f64;
    let hi = 284.8 / seeds as f64;
    assert!(
        nees > lo && nees < hi,
        "average NEES {nees} outside [{lo}, {hi}]"
    );
    // SNIS at 0.5 %: a handful of false alarms over 40 × 700 samples at most.
    assert!(
        fired < 40 * 700 / 100,
        "SNIS fired {fired} times inside one contact"
    );
}
