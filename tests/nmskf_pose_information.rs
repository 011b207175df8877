//! The NMSKF's pose information (`LiftedPosterior::pose_information`): the
//! information of the pose equations alone, `Σ Hᵀ R⁻¹ H` and `Σ Hᵀ R⁻¹ y`, which the
//! engine keeps at full weight when it discounts the wrench's
//! (`Information::discount_wrench`). Independent check: the same sums recomputed from
//! the contact model's own pose rows (`ContactModel::pose_row`, eq. 2 as a linear
//! function of the lift) and pose-noise Jacobians on CF2 (e-f) of `cube_in_corner`,
//! with the friction model and sign constraints active in the filter. And the
//! reported covariance of a direction no motion excites: the tilt of the cube's wall
//! in CF4, against the geometry (the pose equations cannot see it).

use nalgebra::{DMatrix, DVector};
use polyfeat::filter::iekf::{
    corrected_information, laplace_covariance, project, CfLift, Information, Normalisation,
    ProjectionConfig,
};
use polyfeat::filter::nmskf::{default_prior_cov, Nmskf, NmskfConfig};
use polyfeat::filter::{Equalities, NoiseModel, PriorConfig};
use polyfeat::model::EcKind;
use polyfeat::sim::{scenario, simulate, SegmentKind, Simulation, TruthSegment};

/// The V-A noise (pose × 5, wrench × 50).
fn va_noise() -> NoiseModel {
    NoiseModel::paper_sensor().inflated(5.0, 50.0)
}

/// The simulation of `cube_in_corner` for `seed`, its first e-f segment and an NMSKF
/// with two v-f ECs near the truth (friction and pose information on).
fn ef_filter(seed: u64) -> (Simulation, TruthSegment, Nmskf) {
    let s = scenario("cube_in_corner").expect("scenario");
    let pc = default_prior_cov(EcKind::VertexFace, &PriorConfig::default());
    let sim = simulate(&s, seed).expect("simulate");
    let ef = sim
        .truth
        .segments
        .iter()
        .find(|g| g.kind == SegmentKind::Contact && g.contacts.len() == 2)
        .cloned()
        .expect("an e-f segment");
    let mut cfg = NmskfConfig::new(va_noise());
    cfg.friction = 0.2;
    cfg.track_pose_information = true;
    let mut f = Nmskf::new(cfg).expect("filter");
    // Priors near the truth (the information does not depend on them).
    for c in &ef.contacts {
        let v = sim
            .truth
            .vertices
            .iter()
            .find(|v| v.id == c.vertex)
            .unwrap();
        let fc = sim.truth.faces.iter().find(|x| x.id == c.face).unwrap();
        let p = v.position;
        let n = fc.normal;
        let x = DVector::from_row_slice(&[
            p[0] + 0.01,
            p[1] - 0.01,
            p[2],
            n[0],
            n[1],
            n[2],
            fc.offset + 0.005,
        ]);
        f.add_contact(EcKind::VertexFace, &x, &pc).expect("contact");
    }
    (sim, ef, f)
}

#[test]
fn pose_information_is_the_information_of_the_pose_equations() {
    let pc = default_prior_cov(EcKind::VertexFace, &PriorConfig::default());
    let noise = va_noise();
    let model = EcKind::VertexFace.model();
    let mut checked = 0;
    for seed in 0..3 {
        let (sim, ef, mut f) = ef_filter(seed);
        let nl = model.n_lift();
        let n = 2 * nl;
        let (mut lam, mut eta) = (DMatrix::<f64>::zeros(n, n), DVector::<f64>::zeros(n));
        let mut lam_noise = DMatrix::<f64>::zeros(n, n);
        for smp in sim.segment_samples(&ef).iter().take(200) {
            // The rows with the linearisation point in force for this sample.
            let lins: Vec<Vec<f64>> = f.blocks().iter().map(|b| b.lin.clone()).collect();
            f.update(smp).expect("update");
            let mut h = DMatrix::zeros(2, n);
            let mut y = DVector::zeros(2);
            let mut a = DMatrix::zeros(2, 6);
            for (i, lin) in lins.iter().enumerate() {
                let mut row = vec![0.0; nl];
                let c = model.pose_row(&smp.pose, &mut row);
                for j in 0..nl {
                    h[(i, i * nl + j)] = row[j];
                }
                y[i] = -c;
                let dz = model.pose_jac_z(lin, &smp.pose);
                for q in 0..6 {
                    a[(i, q)] = dz[q];
                }
            }
            let r = &a * noise.pose * a.transpose();
            let ri = r.try_inverse().expect("pose-row noise");
            lam += h.transpose() * &ri * &h;
            eta += h.transpose() * &ri * &y;
            // The pose noise's share: the v-f row [vec(R); t; −1] moves by e_q in its t
            // part under δt_q and by vec(R [e_q]×) in its R part under δθ_q.
            for q in 0..6 {
                let mut dh = DMatrix::zeros(2, n);
                for i in 0..2 {
                    if q < 3 {
                        dh[(i, i * nl + 9 + q)] = 1.0;
                    } else {
                        let mut e = nalgebra::Vector3::zeros();
                        e[q - 3] = 1.0;
                        let dr = smp.pose.r * polyfeat::geometry::skew(&e);
                        for a in 0..3 {
                            for b in 0..3 {
                                dh[(i, i * nl + 3 * a + b)] = dr[(a, b)];
                            }
                        }
                    }
                }
                lam_noise += dh.transpose() * &ri * &dh * noise.pose[(q, q)];
            }
        }
        // (The V-A pose noise is diagonal, as the sum above assumes.)
        assert_eq!(
            noise.pose,
            nalgebra::Matrix6::from_diagonal(&noise.pose.diagonal())
        );
        let post = f.posterior();
        let (lp, ep) = post.pose_information.clone().expect("tracked");
        let rel = |x: &DMatrix<f64>, y: &DMatrix<f64>| (x - y).amax() / y.amax();
        assert!(
            rel(&lp, &lam) < 1e-3,
            "seed {seed}: Λ_pose off by {}",
            rel(&lp, &lam)
        );
        let ln = post.pose_noise_information.clone().expect("tracked");
        assert!(
            rel(&ln, &lam_noise) < 1e-3,
            "seed {seed}: Λ_noise off by {}",
            rel(&ln, &lam_noise)
        );
        // Errors in the variables: on the e-f segment the edge lies on the floor, so
        // the motion never moves v2 along it (n · R e_x = 0), and the pose rows'
        // information in that direction, `u = n ⊗ e_x` in v2's block, comes from the
        // scatter of the measured orientation alone; corrected, it vanishes, while
        // the direction the motion excites (v1 along the normal, `n ⊗ e_z`) keeps
        // most of it.
        let floor = sim
            .truth
            .faces
            .iter()
            .find(|x| x.id == ef.contacts[0].face)
            .unwrap();
        let dir = |block: usize, axis: usize| {
            let mut u = DVector::<f64>::zeros(n);
            for i in 0..3 {
                u[block * nl + 3 * i + axis] = floor.normal[i];
            }
            u
        };
        let corrected = corrected_information(&lp, &ln);
        let quad = |m: &DMatrix<f64>, u: &DVector<f64>| u.dot(&(m * u));
        let (edge, height) = (dir(1, 0), dir(0, 2));
        assert!(
            quad(&lp, &edge) > 0.0,
            "seed {seed}: no information along the edge"
        );
        assert!(
            quad(&corrected, &edge) < 0.05 * quad(&lp, &edge),
            "seed {seed}: corrected information along the edge {} of {}",
            quad(&corrected, &edge),
            quad(&lp, &edge)
        );
        assert!(
            quad(&corrected, &height) > 0.5 * quad(&lp, &height),
            "seed {seed}: corrected information along the normal {} of {}",
            quad(&corrected, &height),
            quad(&lp, &height)
        );
        // (The v-f pose equation is homogeneous in the lift, `c = 0`: both are zero.)
        let ediff = (&ep - &eta).amax();
        assert!(
            ediff <= 1e-9 * (1.0 + lam.amax()),
            "seed {seed}: η_pose off by {ediff}"
        );
        // The discounted information interpolates between the pose part (ρ = 0) and
        // the whole data information (ρ = 1).
        let full = Information::from_posterior(&post).expect("information");
        let d1 = full.clone().discount_wrench(&post, 1.0).expect("ρ = 1");
        assert_eq!(d1.lambda, full.lambda);
        let d0 = full.clone().discount_wrench(&post, 0.0).expect("ρ = 0");
        assert!(rel(&d0.lambda, &lp) < 1e-12);
        let dh = full.clone().discount_wrench(&post, 0.5).expect("ρ = 0.5");
        assert!(rel(&dh.lambda, &((&full.lambda + &lp) * 0.5)) < 1e-12);
        for bad in [-0.1, 1.5, f64::NAN] {
            assert!(full.clone().discount_wrench(&post, bad).is_err());
        }
        checked += 1;
    }
    assert_eq!(checked, 3);
    // Off by default: the posterior then carries none, and the discount changes nothing.
    let mut f = Nmskf::new(NmskfConfig::new(noise)).expect("filter");
    let x = DVector::from_row_slice(&[0.1, 0.1, 0.3, 0.0, 0.0, 1.0, 0.68]);
    f.add_contact(EcKind::VertexFace, &x, &pc).expect("contact");
    let post = f.posterior();
    assert!(post.pose_information.is_none());
    let info = Information::from_posterior(&post).expect("information");
    let same = info.clone().discount_wrench(&post, 0.3).expect("ρ = 0.3");
    assert_eq!(same.lambda, info.lambda);
}

/// The reported covariance (`laplace_covariance` under `Information::reported`): at a
/// projection's own estimate and information, `laplace_covariance` is the covariance
/// the projection reports (computed there from the Hessian of its iteration); without
/// the pose-noise correction, `Information::reported` at the estimate's weight is the
/// estimate's information; less information gives a larger covariance in the Loewner
/// order (ρ = 0 against 0.3 against 1, corrected against not).
#[test]
fn reported_covariance_follows_its_own_information() {
    let mut checked = 0;
    for seed in 0..3 {
        let (sim, ef, mut f) = ef_filter(seed);
        for smp in sim.segment_samples(&ef).iter().take(300) {
            f.update(smp).expect("update");
        }
        let post = f.posterior();
        let kinds = [EcKind::VertexFace, EcKind::VertexFace];
        let (lift, norm) = (CfLift::new(&kinds), Normalisation::new(&kinds));
        let cfg = ProjectionConfig::default();
        let est = Information::from_posterior(&post)
            .expect("information")
            .discount_wrench(&post, 0.3)
            .expect("ρ = 0.3");
        let plain = project(&est, &lift, &norm, &[], &post.lin, &cfg).expect("projection");
        assert!(plain.converged, "seed {seed}");
        let cov = |info: &Information| {
            laplace_covariance(info, &lift, &norm, &[], &plain.x, &cfg).expect("covariance")
        };
        let rel = |a: &DMatrix<f64>, b: &DMatrix<f64>| (a - b).amax() / b.amax();
        let own = cov(&est);
        assert!(
            rel(&own, &plain.cov) < 1e-8,
            "seed {seed}: {:e}",
            rel(&own, &plain.cov)
        );
        let mut uncorrected = post.clone();
        uncorrected.pose_noise_information = None;
        let same = cov(&Information::reported(&uncorrected, 0.3).expect("ρ = 0.3"));
        assert!(
            rel(&same, &plain.cov) < 1e-8,
            "seed {seed}: {:e}",
            rel(&same, &plain.cov)
        );
        // Loewner order: the smallest eigenvalue of the difference is not negative
        // (beyond round-off), and the largest is positive.
        let order = |big: &DMatrix<f64>, small: &DMatrix<f64>| {
            let d = big - small;
            let e = nalgebra::SymmetricEigen::new((&d + d.transpose()) * 0.5).eigenvalues;
            (e.min() / big.amax(), e.max() / big.amax())
        };
        let with = |rho: f64| cov(&Information::reported(&post, rho).expect("valid weight"));
        let (pose_only, mid, full) = (with(0.0), with(0.3), with(1.0));
        for (big, small, what) in [
            (&pose_only, &mid, "ρ = 0 vs 0.3"),
            (&mid, &full, "ρ = 0.3 vs 1"),
            (&mid, &same, "corrected vs not"),
        ] {
            let (lo, hi) = order(big, small);
            assert!(
                lo > -1e-9 && hi > 1e-6,
                "seed {seed}: {what}: {lo:e}, {hi:e}"
            );
        }
        for bad in [-0.1, 1.5, f64::NAN] {
            assert!(Information::reported(&post, bad).is_err());
        }
        checked += 1;
    }
    assert_eq!(checked, 3);
}

/// The wall's tilt in CF4 of `cube_in_corner` (the cube flat on the floor, one vertex
/// on the wall): every point of the cube moves horizontally, so the plane of the wall
/// is known only up to a rotation about the horizontal line its contact slides on,
/// and the pose equations say nothing about that rotation; neither does the wrench
/// without friction (the vertical share of the wall's force is carried as well by the
/// floor's three contacts). With the true contacts (three on the floor, faces tied,
/// one on the wall) and the wall started 20° off about that line, the reported
/// covariance (`Information::reported`, the pose equations' information corrected for
/// the scatter of the measured poses) keeps the tilt unknown, and covers the error of
/// the engine's estimate (the projection at ρ = 0.3); the plain pose information,
/// which counts that scatter as excitation, would claim the tilt to ≈ 8° and not
/// cover it.
/// Where the NMSKF builds its pose rows in [`wall_tilt`].
#[derive(Clone, Copy)]
enum Rows {
    /// At each sample's measured pose.
    Measured,
    /// At its projection onto the contact manifold (`NmskfConfig::project_pose`).
    Projected,
    /// The mean of the measured poses' rows over a window of this half-width
    /// (`NmskfConfig::pose_row_window`, the samples ahead taken within the segment).
    Window(usize),
}

/// The wall's tilt in CF4 of `seed` (see the tests below), with the pose rows built as
/// `rows` says: (the estimate's error, the reported standard deviation, the plain pose
/// information's), in rad.
fn wall_tilt(seed: u64, rows: Rows) -> (f64, f64, f64) {
    let pc = default_prior_cov(EcKind::VertexFace, &PriorConfig::default());
    let sim = simulate(&scenario("cube_in_corner").expect("scenario"), seed).expect("simulate");
    let seg = sim
        .truth
        .segments
        .iter()
        .find(|g| g.kind == SegmentKind::Contact && g.contacts.len() == 4)
        .cloned()
        .expect("the f-f + v-f segment");
    let mut cfg = NmskfConfig::new(va_noise());
    cfg.friction = 0.18;
    cfg.sliding_pose_noise = Some(NoiseModel::paper_sensor().pose);
    cfg.track_pose_information = true;
    cfg.project_pose = matches!(rows, Rows::Projected);
    if let Rows::Window(h) = rows {
        cfg.pose_row_window = h;
    }
    let mut f = Nmskf::new(cfg).expect("filter");
    let face = |id: &str| sim.truth.face(id).expect("true face");
    let vertex =
        |id: &str| nalgebra::Vector3::from(sim.truth.vertex(id).expect("true vertex").position);
    let floor = face(&seg.contacts[0].face);
    let wall = face(&seg.contacts[3].face);
    for c in &seg.contacts[..3] {
        assert_eq!(c.face, floor.id);
        let p = vertex(&c.vertex);
        let x = DVector::from_row_slice(&[
            p[0],
            p[1],
            p[2],
            floor.normal[0],
            floor.normal[1],
            floor.normal[2],
            floor.offset,
        ]);
        f.add_contact(EcKind::VertexFace, &x, &pc).expect("contact");
    }
    f.tie_faces(0, 1, 1e-4, 1e-4).expect("tie");
    f.tie_faces(0, 2, 1e-4, 1e-4).expect("tie");
    let up = nalgebra::Vector3::from(floor.normal);
    let nw = nalgebra::Vector3::from(wall.normal);
    let axis = nalgebra::Unit::new_normalize(up.cross(&nw));
    let n0 = nalgebra::Rotation3::from_axis_angle(&axis, 20f64.to_radians()) * nw;
    let first = &sim.samples[seg.start];
    let p4 = vertex(&seg.contacts[3].vertex);
    let d0 = n0.dot(&first.pose.transform(&p4));
    let x = DVector::from_row_slice(&[p4[0], p4[1], p4[2], n0[0], n0[1], n0[2], d0]);
    f.add_contact(EcKind::VertexFace, &x, &pc).expect("contact");
    for k in seg.start..=seg.end {
        f.update_ahead(&sim.samples[k], &sim.samples[k + 1..=seg.end])
            .expect("update");
    }
    let post = f.posterior();
    let kinds = [EcKind::VertexFace; 4];
    let (lift, norm) = (CfLift::new(&kinds), Normalisation::new(&kinds));
    // The floor ECs' faces are the first one's.
    let ties = Equalities(
        [1usize, 2]
            .iter()
            .flat_map(|&j| (3..7).map(move |r| (7 * j + r, r)))
            .collect(),
    );
    let pcfg = ProjectionConfig::default();
    let est = Information::from_posterior(&post)
        .expect("information")
        .discount_wrench(&post, 0.3)
        .expect("ρ = 0.3");
    let proj = project(&est, &lift, &norm, &[&ties], &post.lin, &pcfg).expect("projection");
    let n = nalgebra::Vector3::new(proj.x[24], proj.x[25], proj.x[26]).normalize();
    let err = n.dot(&nw).clamp(-1.0, 1.0).acos();
    // The standard deviation of the wall's normal along the rotation about the line.
    let u = axis.cross(&n).normalize();
    let sd = |info: &Information| {
        let c =
            laplace_covariance(info, &lift, &norm, &[&ties], &proj.x, &pcfg).expect("covariance");
        let mut v = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                v += u[i] * c[(24 + i, 24 + j)] * u[j];
            }
        }
        v.sqrt()
    };
    let reported = sd(&Information::reported(&post, 0.0).expect("reported"));
    let plain = sd(&Information::from_posterior(&post)
        .expect("information")
        .discount_wrench(&post, 0.0)
        .expect("ρ = 0"));
    (err, reported, plain)
}

#[test]
fn the_walls_tilt_about_its_contact_line_is_reported_unknown() {
    let mut checked = 0;
    for seed in 0..3 {
        let (err, reported, plain) = wall_tilt(seed, Rows::Measured);
        assert!(
            err > 0.2,
            "seed {seed}: the data returned the tilt to {err:.3} rad of the truth"
        );
        assert!(
            reported > 0.5 && err < 2.0 * reported,
            "seed {seed}: reported σ {reported:.3} rad for an error of {err:.3} rad"
        );
        assert!(
            plain < 0.2 && err > 2.0 * plain,
            "seed {seed}: plain pose information σ {plain:.3} rad, error {err:.3} rad"
        );
        checked += 1;
    }
    assert_eq!(checked, 3);
}

/// The same wall with the pose rows built at the measured pose projected onto the
/// contact manifold (`NmskfConfig::project_pose`, `EngineConfig::project_pose`): on the
/// manifold of the three floor contacts every point keeps its height, so the rows
/// themselves no longer carry the scatter. The plain pose information, which claimed
/// the tilt to ≈ 8° at the measured poses, now keeps it unknown as the geometry says
/// (σ > 0.5 rad, against < 0.2 rad; measured 0.76–0.94 against 0.14), and the
/// estimate, which the scatter carried from its start 20° off to 26–29° off, ends no
/// further off than it started (measured 13.2°, 20.0° and 14.3°: the friction model's
/// wrench moves it back towards the truth).
#[test]
fn on_the_contact_manifold_the_pose_noise_is_no_excitation() {
    let mut checked = 0;
    for seed in 0..3 {
        let (err, reported, plain) = wall_tilt(seed, Rows::Projected);
        let (err0, _, plain0) = wall_tilt(seed, Rows::Measured);
        assert!(
            plain > 0.5 && plain0 < 0.2,
            "seed {seed}: plain pose information σ {plain:.3} rad projected, {plain0:.3} rad at the measured poses"
        );
        assert!(
            reported > 0.5 && err < 2.0 * reported,
            "seed {seed}: reported σ {reported:.3} rad for an error of {err:.3} rad"
        );
        assert!(
            err < 20.5f64.to_radians() && err < err0,
            "seed {seed}: the estimate ends {err:.3} rad off, {err0:.3} rad at the measured poses"
        );
        checked += 1;
    }
    assert_eq!(checked, 3);
}

/// The same wall with the pose rows averaged over a window of 2 samples either side
/// (`NmskfConfig::pose_row_window`, `EngineConfig::pose_row_window`'s default): the
/// mean of five rows carries a fifth of the measured poses' scatter (the simulator's
/// pose noise is white), and the true rows, all on the contact, average to a row on
/// it. So the plain pose information's claim on the tilt, which is that scatter, falls
/// to about a fifth: its σ grows by about √5 ≈ 2.24 (at least 1.8 here; measured
/// 2.0–2.1 on seeds 0–2, the motion's own share of it unchanged), the reported σ still
/// keeps the tilt unknown and covers the error, and the estimate, carried by the
/// scatter from its start 20° off to 20–28° off at the measured poses, ends nearer the
/// truth than there (measured 14–22°).
#[test]
fn averaged_over_a_window_the_pose_noise_is_less_excitation() {
    let mut checked = 0;
    for seed in 0..3 {
        let (err, reported, plain) = wall_tilt(seed, Rows::Window(2));
        let (err0, _, plain0) = wall_tilt(seed, Rows::Measured);
        assert!(
            plain > 1.8 * plain0,
            "seed {seed}: plain pose information σ {plain:.3} rad averaged, {plain0:.3} rad at the measured poses"
        );
        assert!(
            reported > 0.5 && err < 2.0 * reported,
            "seed {seed}: reported σ {reported:.3} rad for an error of {err:.3} rad"
        );
        assert!(
            err < err0,
            "seed {seed}: the estimate ends {err:.3} rad off, {err0:.3} rad at the measured poses"
        );
        checked += 1;
    }
    assert_eq!(checked, 3);
}
