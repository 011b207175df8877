//! The wrench reconstruction of eq. 30 against the simulator's true friction (the
//! paper's Fig. 7 argument): with the TRUE segmentation of `cube_in_corner` given, the
//! RMS of the force residual `w − Ĝ φ̂` over CF1 (v-f) and CF2 (e-f) is below the RMS of
//! the friction force the simulator applied, on each of 5 seeds — because the NMSKF
//! models Coulomb friction along the measured sliding direction of each contact point.
//! With that model switched off (`friction_window = 0`, friction as noise of unknown
//! direction only) the same residual is above the friction level: the test fails
//! without the model.

use nalgebra::{DVector, Vector3};
use polyfeat::filter::iekf::{project, CfLift, Information, Normalisation, ProjectionConfig};
use polyfeat::filter::nmskf::{
    default_prior_cov, relinearise_due, Nmskf, NmskfConfig, FRICTION_AHEAD,
};
use polyfeat::filter::{Constraints, Equalities, NoiseModel, PriorConfig};
use polyfeat::model::init::vertex_face_from_wrench;
use polyfeat::model::EcKind;
use polyfeat::sim::{scenario, simulate, SegmentKind, Simulation};

/// The true model of CF2: both vertices on one face, `(a, b, c, d)` of block 2 equal
/// to block 1's (CF state `[p1, n1, d1, p2, n2, d2]`).
fn same_face() -> Equalities {
    Equalities((0..4).map(|r| (10 + r, 3 + r)).collect())
}

/// Re-linearise every block at the projection onto the true model.
fn relinearise(f: &mut Nmskf) {
    let post = f.posterior();
    let info = Information::from_posterior(&post).expect("information");
    let lift = CfLift::new(&post.kinds);
    let norm = Normalisation::new(&post.kinds);
    let face = same_face();
    let cons: Vec<&dyn Constraints> = if post.kinds.len() == 2 {
        vec![&face]
    } else {
        vec![]
    };
    if let Ok(p) = project(
        &info,
        &lift,
        &norm,
        &cons,
        &post.lin,
        &ProjectionConfig::default(),
    ) {
        for i in 0..post.kinds.len() {
            f.set_linearisation(i, &p.x.as_slice()[7 * i..7 * i + 7]);
        }
    }
}

/// RMS force residual and RMS true friction force (N) per segment, CF1 and CF2, and
/// the friction coefficient in use at the end; `ahead`: the sliding directions from
/// the poses before and after each sample ([`Nmskf::update_ahead`]), else from those
/// before it.
fn residuals(sim: &Simulation, window: f64, ahead: bool) -> ([(f64, f64); 2], f64) {
    let prior = PriorConfig::default();
    let pc = default_prior_cov(EcKind::VertexFace, &prior);
    let mut cfg = NmskfConfig::new(NoiseModel::paper_sensor().inflated(5.0, 50.0));
    cfg.friction = 0.2;
    cfg.sliding_pose_noise = Some(NoiseModel::paper_sensor().pose);
    cfg.friction_window = window;
    cfg.estimate_friction = window > 0.0;
    let mut f = Nmskf::new(cfg).expect("filter");
    let segs: Vec<_> = sim
        .truth
        .segments
        .iter()
        .filter(|g| g.kind == SegmentKind::Contact)
        .cloned()
        .collect();
    assert_eq!(segs[0].formation, "v-f");
    assert_eq!(segs[1].formation, "e-f");
    let mut out = [(0.0, 0.0); 2];
    for (si, seg) in segs.iter().take(2).enumerate() {
        let first = &sim.samples[seg.start];
        if si == 0 {
            let x0 = vertex_face_from_wrench(&first.wrench, &first.pose, 1.0).expect("force");
            f.add_contact(EcKind::VertexFace, &DVector::from_row_slice(&x0), &pc)
                .expect("add v1");
        } else {
            // V-A prior of the new EC on the known face, tied to it (one face).
            let n1 = f.blocks()[0].lin.clone();
            let x2 = DVector::from_vec(vec![0.0, 0.0, 0.0, n1[3], n1[4], n1[5], n1[6]]);
            f.add_contact(EcKind::VertexFace, &x2, &pc).expect("add v2");
            f.tie_faces(0, 1, 1e-4, 1e-4).expect("tie");
        }
        let (mut r2, mut f2) = (0.0, 0.0);
        for (k, idx) in (seg.start..=seg.end).enumerate() {
            let next = &sim.samples[idx + 1..];
            let u = if ahead {
                f.update_ahead(&sim.samples[idx], &next[..next.len().min(FRICTION_AHEAD)])
            } else {
                f.update(&sim.samples[idx])
            }
            .expect("update");
            r2 += u.residual[0] * u.residual[0];
            let fr: Vector3<f64> = sim.truth.friction_forces[idx]
                .iter()
                .map(|v| Vector3::new(v[0], v[1], v[2]))
                .sum();
            f2 += fr.norm_squared();
            if relinearise_due(k + 1) {
                relinearise(&mut f);
            }
        }
        let n = (seg.end - seg.start + 1) as f64;
        out[si] = ((r2 / n).sqrt(), (f2 / n).sqrt());
    }
    (out, f.friction_coefficient())
}

#[test]
fn reconstruction_leaves_less_than_the_friction_it_models() {
    let s = scenario("cube_in_corner").expect("scenario");
    let mut checked = 0;
    for seed in 0..5 {
        let sim = simulate(&s, seed).expect("simulate");
        let (with, _) = residuals(&sim, 0.5, true);
        let (without, _) = residuals(&sim, 0.0, true);
        for (cf, ((res, fric), (res0, fric0))) in with.iter().zip(&without).enumerate() {
            assert!(*fric > 1.0, "seed {seed} CF{}: the scenario slides", cf + 1);
            assert_eq!(fric, fric0);
            assert!(
                res < fric,
                "seed {seed} CF{}: residual RMS {res:.2} N not below friction {fric:.2} N",
                cf + 1
            );
            assert!(
                res0 > fric0,
                "seed {seed} CF{}: without the friction model the residual ({res0:.2} N) \
                 should exceed the friction ({fric0:.2} N)",
                cf + 1
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 10);
}

/// The friction coefficient estimated online from CF1 and CF2 (configured prior 0.2)
/// against the simulator's Coulomb coefficient `μ`: its friction is `μ φ tanh(v/v₀)`,
/// so the effective coefficient is a little below `μ` (the contacts slide at up to a
/// few cm/s, `v₀` = 2 mm/s). Checked for a low, the built-in and a high `μ`.
#[test]
fn friction_coefficient_is_estimated_online() {
    let mut checked = 0;
    for mu in [0.1, 0.18, 0.4] {
        let mut s = scenario("cube_in_corner").expect("scenario");
        s.friction = mu;
        for seed in 0..3 {
            let sim = simulate(&s, seed).expect("simulate");
            let (_, est) = residuals(&sim, 0.5, true);
            assert!(
                est > 0.8 * mu && est < 1.05 * mu,
                "seed {seed}: estimated {est:.4} for a simulated coefficient {mu}"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 9);
}

/// The sliding direction as a central difference (the poses after a sample as well as
/// before it) against a backward one: the backward difference is the velocity half its
/// lag ago, and where the motion turns the friction it predicts lags the simulator's.
/// Over CF1 and CF2 of 5 `cube_in_corner` seeds the central difference leaves the
/// smaller force residual on every segment, and at least 15 % less in total (mean
/// square).
#[test]
fn central_differences_explain_more_friction_than_backward_ones() {
    let s = scenario("cube_in_corner").expect("scenario");
    let (mut sum_c, mut sum_b, mut checked) = (0.0, 0.0, 0);
    for seed in 0..5 {
        let sim = simulate(&s, seed).expect("simulate");
        let (centred, _) = residuals(&sim, 0.5, true);
        let (backward, _) = residuals(&sim, 0.5, false);
        for (cf, ((rc, _), (rb, _))) in centred.iter().zip(&backward).enumerate() {
            eprintln!(
                "seed {seed} CF{}: centred {rc:.3} N, backward {rb:.3} N",
                cf + 1
            );
            assert!(
                rc < rb,
                "seed {seed} CF{}: central differences leave {rc:.3} N, backward {rb:.3} N",
                cf + 1
            );
            sum_c += rc * rc;
            sum_b += rb * rb;
            checked += 1;
        }
    }
    assert_eq!(checked, 10);
    assert!(
        sum_c < 0.85 * sum_b,
        "mean square residual {:.3} N² centred against {:.3} N² backward",
        sum_c / 10.0,
        sum_b / 10.0
    );
}
