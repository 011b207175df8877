//! Two reductions that define the same manifold are the same model: their IEKF
//! projections (eqs. 19–22) and Laplace evidences (eqs. 25–29) must agree. In f-f the
//! three floor vertices share their height, so "v3 at the height of v1" and "v3 at
//! the height of v2" are one constraint; the library instantiates both (`for j in
//! vertices`), and a projection that scored them differently would pick between
//! identical hypotheses by accident.
//!
//! The lifted posterior is built from noisy three-v-f data whose vertex heights
//! disagree with the constraint by centimetres, so that the multipliers are large, and
//! the two projections start from different points. The engine projects such models
//! once (`same_manifold`), which the test checks against a reduction that differs.

use nalgebra::{DMatrix, DVector};
use polyfeat::filter::iekf::{
    onto_constraints, project, same_manifold, CfLift, Information, Lift, Normalisation,
    ProjectionConfig,
};
use polyfeat::filter::nmskf::{default_prior_cov, LiftedPosterior};
use polyfeat::filter::{Constraints, Equalities, PriorConfig};
use polyfeat::model::EcKind;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn equivalent_reductions_have_equal_evidence() {
    let kinds = [EcKind::VertexFace; 3];
    let lift = CfLift::new(&kinds);
    let norm = Normalisation::new(&kinds);
    let (nx, nl) = (lift.n_x(), lift.n_lift());
    let prior = PriorConfig::default();
    let pc = default_prior_cov(EcKind::VertexFace, &prior);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let cfg = ProjectionConfig::default();
    let mut cases = 0;
    for _ in 0..20 {
        // Three vertices near a floor face z = 0.68 (f1 for all three), heights off by
        // up to 5 mm.
        let mut x = DVector::zeros(nx);
        for b in 0..3 {
            let o = 7 * b;
            x[o] = rng.random_range(-0.15..0.15);
            x[o + 1] = rng.random_range(-0.15..0.15);
            x[o + 2] = 0.315 + rng.random_range(-0.05..0.05);
            x[o + 5] = 1.0;
            x[o + 6] = 0.68;
        }
        let mut g = vec![0.0; nl];
        let mut jac = vec![0.0; nl * nx];
        lift.eval(x.as_slice(), &mut g, &mut jac);
        let sigma = 1e-4;
        let mu = DVector::from_iterator(
            nl,
            g.iter().map(|v| v + sigma * rng.random_range(-1.0..1.0)),
        );
        let mut prior_px = DMatrix::zeros(nx, nx);
        for b in 0..3 {
            prior_px.view_mut((7 * b, 7 * b), (7, 7)).copy_from(&pc);
        }
        let prior_x = DVector::from_fn(nx, |i, _| if i % 7 == 5 { 1.0 } else { 0.0 });
        let mut g0 = vec![0.0; nl];
        let mut j0 = vec![0.0; nl * nx];
        lift.eval(prior_x.as_slice(), &mut g0, &mut j0);
        let j0 = DMatrix::from_row_slice(nl, nx, &j0);
        let prior_p = &j0 * &prior_px * j0.transpose() + DMatrix::identity(nl, nl) * 1.0;
        let post = LiftedPosterior {
            kinds: kinds.to_vec(),
            mu,
            p: DMatrix::identity(nl, nl) * (sigma * sigma),
            prior_mu: DVector::from_vec(g0),
            prior_p,
            prior_x,
            prior_px,
            lin: x.clone(),
            log_evidence: 0.0,
            pose_information: None,
            pose_noise_information: None,
            prior_inverses: Default::default(),
        };
        let info = Information::from_posterior(&post).expect("information");
        // Faces tied (f2 = f1, f3 = f1), v2 at the height of v1, and v3 at the height of
        // v1 (a) or of v2 (b).
        let faces: Vec<(usize, usize)> = (3..7).flat_map(|r| [(7 + r, r), (14 + r, r)]).collect();
        let a = Equalities(faces.iter().copied().chain([(9, 2), (16, 2)]).collect());
        let b = Equalities(faces.iter().copied().chain([(9, 2), (16, 9)]).collect());
        let pa = project(&info, &lift, &norm, &[&a], &x, &cfg).expect("projection a");
        // From another start (the engine warm-starts each model from its own last
        // projection).
        let x2 = DVector::from_fn(nx, |i, _| x[i] + 0.02 * rng.random_range(-1.0..1.0));
        let pb = project(&info, &lift, &norm, &[&b], &x2, &cfg).expect("projection b");
        assert!(pa.converged && pb.converged, "both converge");
        assert_eq!(pa.n_params, pb.n_params);
        let d = (pa.log_evidence - pb.log_evidence).abs();
        assert!(
            d < 0.05,
            "equivalent models: log evidence {} vs {} (differ by {d})",
            pa.log_evidence,
            pb.log_evidence
        );
        let dx = (&pa.x - &pb.x).amax();
        assert!(dx < 1e-6, "equivalent models: estimates differ by {dx}");
        // `same_manifold`, which the engine uses to project such models once, says so
        // from a point of a's manifold; it tells apart a reduction that is not the
        // same (v3 at the height of v1's x coordinate), whose evidence differs.
        let c = Equalities(faces.iter().copied().chain([(9, 2), (16, 0)]).collect());
        let on_a = onto_constraints(&norm, &[&a], &x, cfg.rank_tol);
        assert!(same_manifold(&norm, &[&a], &[&b], &on_a, cfg.rank_tol));
        assert!(same_manifold(
            &norm,
            &[&b],
            &[&a],
            &onto_constraints(&norm, &[&b], &x, cfg.rank_tol),
            cfg.rank_tol
        ));
        assert!(!same_manifold(&norm, &[&a], &[&c], &on_a, cfg.rank_tol));
        let pc_ = project(&info, &lift, &norm, &[&c], &x, &cfg).expect("projection c");
        assert!(
            (pc_.log_evidence - pa.log_evidence).abs() > 1.0,
            "a different model: log evidence {} vs {}",
            pc_.log_evidence,
            pa.log_evidence
        );
        cases += 1;
    }
    assert_eq!(cases, 20);
}

/// `Equalities`: residuals and Jacobian against central differences at random points.
#[test]
fn equalities_jacobian_matches_finite_differences() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let eq = Equalities(vec![(3, 0), (5, 1), (2, 4)]);
    let (n, m) = (6, eq.len());
    let mut points = 0;
    for _ in 0..20 {
        let x: Vec<f64> = (0..n).map(|_| rng.random_range(-1.0..1.0)).collect();
        let (mut res, mut jac) = (vec![0.0; m], vec![0.0; m * n]);
        eq.eval(&x, &mut res, &mut jac);
        for (r, &(a, b)) in eq.0.iter().enumerate() {
            assert!((res[r] - (x[a] - x[b])).abs() < 1e-15);
        }
        for j in 0..n {
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[j] += 1e-6;
            xm[j] -= 1e-6;
            let (mut rp, mut rm, mut scratch) = (vec![0.0; m], vec![0.0; m], vec![0.0; m * n]);
            eq.eval(&xp, &mut rp, &mut scratch);
            eq.eval(&xm, &mut rm, &mut scratch);
            for r in 0..m {
                let fd = (rp[r] - rm[r]) / 2e-6;
                assert!((fd - jac[r * n + j]).abs() < 1e-8, "∂c{r}/∂x{j}");
            }
        }
        points += 1;
    }
    assert!(points >= 20, "checked {points} points");
}
