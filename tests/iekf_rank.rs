//! The rank of a reduction's constraints, and the tangent space the Laplace covariance
//! (eqs. 25–29) lives on, must be those of the singular values of its Jacobian, also
//! where the rows are nearly parallel.
//!
//! The case that failed: a second face set equal to a nearly axis-aligned wall
//! (`f5 = f4` in CF5), both faces with their normalisation `1 − |n|² = 0`. The four
//! equalities and the two normalisations have one exact dependency, but the
//! normalisation's gradient `−2n` is all but parallel to the `a` equality, and the
//! faces are equal only to the projection's tolerance. Gram–Schmidt in row order then
//! left a residual of round-off over the small angle, counted the dependent row as a
//! constraint, and removed the wall's tilt from the tangent space: the reported σ of
//! the tilt was 1e-11 where the data leave it unknown.

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use polyfeat::filter::iekf::{
    constraint_rank, laplace_covariance, CfLift, Information, Lift, Normalisation, ProjectionConfig,
};
use polyfeat::filter::nmskf::{default_prior_cov, LiftedPosterior};
use polyfeat::filter::{Constraints, Equalities, PriorConfig};
use polyfeat::model::EcKind;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The stacked Jacobian of constraint sets at `x` (row-major evaluation, as the
/// `Constraints` trait defines it).
fn jacobian(sets: &[&dyn Constraints], x: &DVector<f64>) -> DMatrix<f64> {
    let n = x.len();
    let m: usize = sets.iter().map(|s| s.len()).sum();
    let mut out = DMatrix::zeros(m, n);
    let mut r0 = 0;
    for s in sets {
        let k = s.len();
        let mut res = vec![0.0; k];
        let mut jac = vec![0.0; k * n];
        s.eval(x.as_slice(), &mut res, &mut jac);
        for r in 0..k {
            for c in 0..n {
                out[(r0 + r, c)] = jac[r * n + c];
            }
        }
        r0 += k;
    }
    out
}

/// Orthonormal basis of the null space of `c`: the complement of the left singular
/// vectors of `cᵀ` whose singular value exceeds `tol` of the largest (the eigenvectors
/// of the projector onto that complement). The reference, independent of the
/// library's Gram–Schmidt.
fn svd_null_basis(c: &DMatrix<f64>, tol: f64) -> DMatrix<f64> {
    let svd = c.transpose().svd(true, false);
    let u = svd.u.expect("left singular vectors");
    let smax = svd.singular_values.amax();
    let n = c.ncols();
    let mut proj = DMatrix::identity(n, n);
    for (k, s) in svd.singular_values.iter().enumerate() {
        if *s > tol * smax {
            proj -= u.column(k) * u.column(k).transpose();
        }
    }
    let eig = SymmetricEigen::new(proj);
    let cols: Vec<usize> = (0..n).filter(|&i| eig.eigenvalues[i] > 0.5).collect();
    DMatrix::from_fn(n, cols.len(), |r, k| eig.eigenvectors[(r, cols[k])])
}

/// Two v-f ECs on one wall nearly perpendicular to `ex` (tilted by 1e-5 to 1e-3 rad),
/// the second face equal to the first to 1e-11 (a converged projection's `f5 = f4`).
fn two_contacts_on_a_wall(rng: &mut ChaCha8Rng) -> DVector<f64> {
    let mut x = DVector::zeros(14);
    let (b, c) = (rng.random_range(-1e-3..1e-3), rng.random_range(-1e-3..1e-3));
    let n = nalgebra::Vector3::new(-1.0, b, c).normalize();
    let d = -1.0 + rng.random_range(-0.01..0.01);
    for blk in 0..2 {
        let o = 7 * blk;
        for q in 0..3 {
            x[o + q] = rng.random_range(-0.15..0.15);
            x[o + 3 + q] = n[q];
        }
        x[o + 6] = d;
    }
    for q in 10..14 {
        x[q] += rng.random_range(-1e-11..1e-11);
    }
    x
}

#[test]
fn a_face_set_equal_to_a_nearly_axis_aligned_wall_keeps_its_tilt() {
    let kinds = [EcKind::VertexFace; 2];
    let lift = CfLift::new(&kinds);
    let norm = Normalisation::new(&kinds);
    let (nx, nl) = (lift.n_x(), lift.n_lift());
    let cfg = ProjectionConfig::default();
    let eq = Equalities((3..7).map(|r| (7 + r, r)).collect());
    let pc = default_prior_cov(EcKind::VertexFace, &PriorConfig::default());
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut cases = 0;
    for _ in 0..40 {
        let x = two_contacts_on_a_wall(&mut rng);
        let c = jacobian(&[&norm, &eq], &x);
        // Two normalisations and four equalities, one of them implied: rank 5, as
        // the singular values say.
        let sv = c.clone().svd(false, false).singular_values;
        let svd_rank = sv.iter().filter(|&&s| s > cfg.rank_tol * sv.amax()).count();
        assert_eq!(svd_rank, 5, "the reference itself: singular values {sv:?}");
        assert_eq!(constraint_rank(&[&norm, &eq], &x, cfg.rank_tol), svd_rank);

        // The Laplace covariance on the manifold equals the one on the null space of
        // the singular value decomposition, T (Tᵀ H T)⁻¹ Tᵀ with
        // H = Jᵀ Λ J + P₀⁻¹: in particular the tilt keeps its variance.
        let mut g = vec![0.0; nl];
        let mut jac = vec![0.0; nl * nx];
        lift.eval(x.as_slice(), &mut g, &mut jac);
        let sigma = 1e-3;
        let mut prior_px = DMatrix::zeros(nx, nx);
        for b in 0..2 {
            prior_px.view_mut((7 * b, 7 * b), (7, 7)).copy_from(&pc);
        }
        let prior_x = DVector::from_fn(nx, |i, _| if i % 7 == 3 { -1.0 } else { 0.0 });
        let mut g0 = vec![0.0; nl];
        let mut j0 = vec![0.0; nl * nx];
        lift.eval(prior_x.as_slice(), &mut g0, &mut j0);
        let j0 = DMatrix::from_row_slice(nl, nx, &j0);
        let prior_p = &j0 * &prior_px * j0.transpose() + DMatrix::identity(nl, nl);
        let post = LiftedPosterior {
            kinds: kinds.to_vec(),
            mu: DVector::from_vec(g),
            p: DMatrix::identity(nl, nl) * (sigma * sigma),
            prior_mu: DVector::from_vec(g0),
            prior_p,
            prior_x,
            prior_px: prior_px.clone(),
            lin: x.clone(),
            log_evidence: 0.0,
            pose_information: None,
            pose_noise_information: None,
            prior_inverses: Default::default(),
        };
        let info = Information::from_posterior(&post).expect("information");
        let cov = laplace_covariance(&info, &lift, &norm, &[&eq], &x, &cfg).expect("covariance");
        let jm = DMatrix::from_row_slice(nl, nx, &jac);
        let p0i = prior_px.clone().try_inverse().expect("prior inverse");
        let h = jm.transpose() * &info.lambda * &jm + p0i;
        let t = svd_null_basis(&c, cfg.rank_tol);
        assert_eq!(t.ncols(), nx - 5);
        let a = (t.transpose() * &h * &t)
            .try_inverse()
            .expect("tangent information");
        let reference = &t * a * t.transpose();
        // The tilt about ey (the normal's c component) of the first face.
        let (got, want) = (cov[(5, 5)], reference[(5, 5)]);
        assert!(
            want > 1e-9 && (got - want).abs() <= 1e-4 * want,
            "tilt variance {got:e}, the SVD's tangent space gives {want:e}"
        );
        let rel = (&cov - &reference).amax() / reference.amax();
        assert!(
            rel < 1e-4,
            "covariance differs from the reference by {rel:e}"
        );
        cases += 1;
    }
    assert_eq!(cases, 40);
}
