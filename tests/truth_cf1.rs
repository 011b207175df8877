//! The NMSKF → IEKF cascade on the simulator's `cube_in_corner` with the TRUE
//! segmentation given (the simulator's ground truth), checked against the simulator's
//! geometry and the paper's Fig. 5 figures:
//!
//! * CF1 accuracy and 2σ against Fig. 5 with the paper's noise model (V-A);
//! * honest 2σ: average NEES over 50 seeds with the simulator's true noise;
//! * the cascade against a plain IEKF from the paper's large initial uncertainty (III).
//!
//! Conventions (crate docs): a face is `n·x = d` with unit `n` into free space, in
//! `{w}`; a vertex is in `{g}`; the v-f parameter block is `[px, py, pz, a, b, c, d]`.

use nalgebra::{DMatrix, DVector, Vector3};
use polyfeat::filter::iekf::{
    project, unlift, CfLift, Information, Normalisation, ProjectionConfig,
};
use polyfeat::filter::nmskf::{default_prior_cov, relinearise_due, Nmskf, NmskfConfig};
use polyfeat::filter::plain::PlainIekf;
use polyfeat::filter::{NoiseModel, PriorConfig};
use polyfeat::geometry::Sample;
use polyfeat::model::init::vertex_face_from_wrench;
use polyfeat::model::EcKind;
use polyfeat::sim::{scenario, simulate, Noise, Scenario, SegmentKind, Simulation};
use statrs::distribution::{ChiSquared, ContinuousCDF};

/// The true v-f parameters of CF1 (v1 on f1) and its samples.
struct Cf1 {
    sim: Simulation,
    start: usize,
    end: usize,
    truth: DVector<f64>,
}

impl Cf1 {
    fn samples(&self) -> &[Sample] {
        &self.sim.samples[self.start..=self.end]
    }
}

fn cf1(s: &Scenario, seed: u64) -> Cf1 {
    let sim = simulate(s, seed).expect("simulate");
    let seg = sim
        .truth
        .segments
        .iter()
        .find(|g| g.kind == SegmentKind::Contact)
        .expect("a contact segment")
        .clone();
    assert_eq!(seg.formation, "v-f");
    assert_eq!(seg.contacts.len(), 1);
    let c = &seg.contacts[0];
    let f = sim.truth.face(&c.face).expect("face").clone();
    let v = sim.truth.vertex(&c.vertex).expect("vertex").clone();
    let truth = DVector::from_vec(vec![
        v.position[0],
        v.position[1],
        v.position[2],
        f.normal[0],
        f.normal[1],
        f.normal[2],
        f.offset,
    ]);
    Cf1 {
        sim,
        start: seg.start,
        end: seg.end,
        truth,
    }
}

/// Samples after which the noise Jacobians are re-linearised at the IEKF projection:
/// the library's schedule ([`relinearise_due`]), often while the estimate still moves
/// (the prior mean from the first wrench is the closest point of the line of action,
/// ~0.2 m from the vertex), then every 50 samples.
fn relinearise_now(k: usize) -> bool {
    relinearise_due(k + 1)
}

struct Estimate {
    x: DVector<f64>,
    cov: DMatrix<f64>,
    converged: bool,
}

/// The cascade over one v-f segment: NMSKF with periodic re-linearisation at the IEKF
/// projection (eqs. 15–22), then the final projection.
fn cascade(samples: &[Sample], cfg: NmskfConfig, x0: &DVector<f64>) -> Estimate {
    let prior = PriorConfig::default();
    let mut f = Nmskf::new(cfg).expect("filter");
    f.add_contact(
        EcKind::VertexFace,
        x0,
        &default_prior_cov(EcKind::VertexFace, &prior),
    )
    .expect("add contact");
    let kinds = [EcKind::VertexFace];
    let lift = CfLift::new(&kinds);
    let norm = Normalisation::new(&kinds);
    let pc = ProjectionConfig::default();
    let mut last: Option<DVector<f64>> = None;
    for (k, s) in samples.iter().enumerate() {
        f.update(s).expect("update");
        if relinearise_now(k) {
            let post = f.posterior();
            let info = Information::from_posterior(&post).expect("information");
            let xi = last
                .clone()
                .unwrap_or_else(|| unlift(&post.kinds, &post.mu, &post.lin));
            if let Ok(p) = project(&info, &lift, &norm, &[], &xi, &pc) {
                f.set_linearisation(0, p.x.as_slice());
                last = Some(p.x);
            }
        }
    }
    let post = f.posterior();
    let info = Information::from_posterior(&post).expect("information");
    let xi = last.unwrap_or_else(|| unlift(&post.kinds, &post.mu, &post.lin));
    let p = project(&info, &lift, &norm, &[], &xi, &pc).expect("projection");
    Estimate {
        x: p.x,
        cov: p.cov,
        converged: p.converged,
    }
}

/// Prior mean from the first contact sample's wrench (model::init).
fn wrench_prior(s: &Sample) -> DVector<f64> {
    DVector::from_row_slice(&vertex_face_from_wrench(&s.wrench, &s.pose, 1.0).expect("force"))
}

/// Errors in the paper's units: `(|Δv| per axis (mm), |Δd| (mm), normal angle (deg))`.
/// The face is rescaled to a unit normal first (the plain IEKF keeps |n| = 1 only softly).
fn errors(x: &DVector<f64>, t: &DVector<f64>) -> ([f64; 3], f64, f64) {
    let n = Vector3::new(x[3], x[4], x[5]);
    let nt = Vector3::new(t[3], t[4], t[5]);
    let dv = [
        (x[0] - t[0]).abs() * 1e3,
        (x[1] - t[1]).abs() * 1e3,
        (x[2] - t[2]).abs() * 1e3,
    ];
    let dd = (x[6] / n.norm() - t[6]).abs() * 1e3;
    (dv, dd, n.angle(&nt).to_degrees())
}

/// Fig. 5 (CF1): errors |Δd1| < 4.2 mm, each axis of Δv1 < 5.1 mm, normal within 0.3°.
fn within_paper(e: &([f64; 3], f64, f64)) -> bool {
    e.0.iter().all(|v| *v < 5.1) && e.1 < 4.2 && e.2 < 0.3
}

fn paper_noise(friction: f64) -> NmskfConfig {
    let mut cfg = NmskfConfig::new(NoiseModel::paper_sensor().inflated(5.0, 50.0));
    cfg.friction = friction;
    cfg.sliding_pose_noise = Some(NoiseModel::paper_sensor().pose);
    cfg
}

/// Fig. 5 (CF1) with the paper's noise model: sensor std × 5 (pose) and × 50 (wrench),
/// Coulomb friction modelled as structured wrench noise (μ = 0.2; the simulator's μ is
/// 0.18), the V-A prior covariance, the prior mean from the first contact wrench.
#[test]
fn cf1_accuracy_and_two_sigma_beat_fig5() {
    let s = scenario("cube_in_corner").expect("scenario");
    let paper_2s_v = [1.4, 1.2, 6.4];
    let paper_2s_d = 6.5;
    let seeds = 6;
    for seed in 0..seeds {
        let c = cf1(&s, seed);
        let est = cascade(
            c.samples(),
            paper_noise(0.2),
            &wrench_prior(&c.samples()[0]),
        );
        assert!(est.converged, "seed {seed}: projection did not converge");
        let e = errors(&est.x, &c.truth);
        let two_sigma: Vec<f64> = [0, 1, 2, 6]
            .iter()
            .map(|&i| 2.0 * est.cov[(i, i)].sqrt() * 1e3)
            .collect();
        println!(
            "seed {seed}: |Δv1| {:.2} {:.2} {:.2} mm, |Δd1| {:.2} mm, normal {:.3}°; \
             2σ v1 {:.2} {:.2} {:.2} mm, d1 {:.2} mm",
            e.0[0],
            e.0[1],
            e.0[2],
            e.1,
            e.2,
            two_sigma[0],
            two_sigma[1],
            two_sigma[2],
            two_sigma[3]
        );
        assert!(within_paper(&e), "seed {seed}: errors {e:?} exceed Fig. 5");
        for k in 0..3 {
            assert!(
                two_sigma[k] <= paper_2s_v[k],
                "seed {seed}: 2σ of v1[{k}] {:.2} mm is wider than the paper's {}",
                two_sigma[k],
                paper_2s_v[k]
            );
        }
        assert!(
            two_sigma[3] <= paper_2s_d,
            "seed {seed}: 2σ of d1 {:.2} mm is wider than the paper's {paper_2s_d}",
            two_sigma[3]
        );
        // The unit-normal gauge of eq. (22) holds and the normal points into free space.
        let n = Vector3::new(est.x[3], est.x[4], est.x[5]);
        assert!((n.norm() - 1.0).abs() < 1e-9);
        assert!(n.dot(&Vector3::new(c.truth[3], c.truth[4], c.truth[5])) > 0.99);
    }
}

/// Honest 2σ: with the simulator's friction OFF and the filter's measurement
/// covariances equal to the simulator's TRUE noise (no inflation, no friction model),
/// the average NEES of the final CF1 estimates over 50 seeds lies inside the two-sided
/// 95 % band of χ²(6·50)/50. Friction is off because Coulomb friction is model error
/// (a deterministic, velocity-dependent force the v-f model does not contain), not
/// sensor noise: with it on, a filter told only the sensor noise is overconfident by
/// construction, and the paper absorbs it with the × 50 inflation instead.
///
/// The NEES is computed with the pseudo-inverse of the rank-6 covariance (7 parameters
/// minus the unit-normal constraint): the error of two unit-normal points is, to first
/// order, in the tangent space.
#[test]
fn cf1_nees_is_honest_with_true_noise() {
    let s = scenario("cube_in_corner")
        .expect("scenario")
        .with_friction(0.0);
    let sn = s.noise;
    assert_eq!(sn, Noise::default());
    let noise = NoiseModel::from_std(sn.position, sn.orientation, sn.force, sn.torque);
    let seeds = 50u64;
    let mut sum = 0.0;
    for seed in 0..seeds {
        let c = cf1(&s, seed);
        let est = cascade(
            c.samples(),
            NmskfConfig::new(noise),
            &wrench_prior(&c.samples()[0]),
        );
        assert!(est.converged, "seed {seed}: projection did not converge");
        let rank = est
            .cov
            .clone()
            .svd(false, false)
            .rank(1e-12 * est.cov.amax());
        assert_eq!(rank, 6, "seed {seed}: covariance rank {rank}");
        let e = &est.x - &c.truth;
        let pinv = est.cov.clone().pseudo_inverse(1e-14).expect("pinv");
        sum += e.dot(&(&pinv * &e));
    }
    let dof = 6.0 * seeds as f64;
    let chi = ChiSquared::new(dof).expect("chi2");
    let (lo, hi) = (
        chi.inverse_cdf(0.025) / seeds as f64,
        chi.inverse_cdf(0.975) / seeds as f64,
    );
    let nees = sum / seeds as f64;
    println!("average NEES {nees:.3} over {seeds} seeds, 95 % band [{lo:.3}, {hi:.3}]");
    assert!(
        nees > lo && nees < hi,
        "average NEES {nees:.3} outside [{lo:.3}, {hi:.3}]"
    );
}

/// The paper's argument in III: from the large initial uncertainty of V-A
/// (p = 0 ± l, abc ± 2 around the first wrench's normal, d = 0 ± √5 l) the NMSKF→IEKF
/// cascade converges to within Fig. 5 on every seed, while a plain IEKF on the minimal
/// state started from the same prior converges worse: it misses Fig. 5 on at least a
/// third of the seeds, its mean face-offset error is more than 10 times the cascade's,
/// and on at least half of the seeds its covariance is overconfident (NEES above the
/// χ²(6) 99.9 % quantile), because the bilinear
/// equations are linearised far from the truth while the covariance is still large.
/// Both see the same samples and the same noise model (paper × 5, × 50). The
/// simulator's friction is off here, so that neither filter carries model error and
/// the comparison isolates the paper's point (linearisation from a poor start); the
/// plain IEKF has no friction model, and the NMSKF's is switched off too.
#[test]
fn cascade_converges_where_the_plain_iekf_does_not() {
    let s = scenario("cube_in_corner")
        .expect("scenario")
        .with_friction(0.0);
    let seeds = 12u64;
    let p0 = default_prior_cov(EcKind::VertexFace, &PriorConfig::default());
    let noise = NoiseModel::paper_sensor().inflated(5.0, 50.0);
    let chi999 = ChiSquared::new(6.0).expect("chi2").inverse_cdf(0.999);
    let (mut dd_cascade, mut dd_plain) = (0.0, 0.0);
    let (mut plain_fails, mut plain_overconfident) = (0, 0);
    for seed in 0..seeds {
        let c = cf1(&s, seed);
        let w = wrench_prior(&c.samples()[0]);
        let x0 = DVector::from_vec(vec![0.0, 0.0, 0.0, w[3], w[4], w[5], 0.0]);
        let est = cascade(c.samples(), paper_noise(0.0), &x0);
        let ec = errors(&est.x, &c.truth);
        let mut plain = PlainIekf::new(&[EcKind::VertexFace], noise, x0.clone(), p0.clone());
        for smp in c.samples() {
            plain.update(smp).expect("plain IEKF update");
        }
        let ep = errors(&plain.x, &c.truth);
        let e = &plain.x - &c.truth;
        let nees_plain = e.dot(&(plain.p.clone().pseudo_inverse(1e-14).expect("pinv") * &e));
        println!(
            "seed {seed}: cascade |Δv|max {:.2} mm |Δd| {:.2} mm {:.3}°; \
             plain |Δv|max {:.2} mm |Δd| {:.2} mm {:.3}° NEES {nees_plain:.0}",
            ec.0.iter().cloned().fold(0.0, f64::max),
            ec.1,
            ec.2,
            ep.0.iter().cloned().fold(0.0, f64::max),
            ep.1,
            ep.2
        );
        assert!(
            within_paper(&ec),
            "seed {seed}: cascade errors {ec:?} exceed Fig. 5"
        );
        dd_cascade += ec.1;
        dd_plain += ep.1;
        if !within_paper(&ep) {
            plain_fails += 1;
        }
        if nees_plain > chi999 {
            plain_overconfident += 1;
        }
    }
    let ratio = dd_plain / dd_cascade;
    println!(
        "plain IEKF misses Fig. 5 on {plain_fails}/{seeds} seeds, overconfident on \
         {plain_overconfident}/{seeds}; mean |Δd| ratio plain/cascade {ratio:.1}"
    );
    assert!(
        plain_fails * 3 >= seeds as usize,
        "the plain IEKF met Fig. 5 on {} of {seeds} seeds",
        seeds as usize - plain_fails
    );
    assert!(
        plain_overconfident * 2 >= seeds as usize,
        "the plain IEKF was overconfident on only {plain_overconfident}/{seeds} seeds"
    );
    assert!(ratio > 10.0, "mean |Δd| plain/cascade only {ratio:.1}");
}

/// Control for the comparison above: the plain IEKF is not broken. From a prior
/// centred on the truth with a small covariance (1 mm, 1e-3, 1 mm) it stays within
/// Fig. 5.
#[test]
fn plain_iekf_converges_from_a_good_prior() {
    let s = scenario("cube_in_corner").expect("scenario");
    let noise = NoiseModel::paper_sensor().inflated(5.0, 50.0);
    for seed in 0..2 {
        let c = cf1(&s, seed);
        let p0 = DMatrix::from_diagonal(&DVector::from_vec(vec![
            1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6,
        ]));
        let mut plain = PlainIekf::new(&[EcKind::VertexFace], noise, c.truth.clone(), p0);
        for smp in c.samples() {
            plain.update(smp).expect("plain IEKF update");
        }
        let e = errors(&plain.x, &c.truth);
        println!("seed {seed}: plain IEKF from the truth: {e:?}");
        assert!(within_paper(&e), "seed {seed}: {e:?}");
    }
}
