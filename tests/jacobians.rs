//! Elementary contact models (II-B … II-E): every Jacobian against central finite
//! differences, lift exactness (III-B), physical checks against independent
//! constructions, and the unilateral constraint (eqs. 5–7) on hand-computed cases.

use nalgebra::{Matrix3, UnitQuaternion, Vector3, Vector6};
use polyfeat::geometry::{exp_so3, Pose};
use polyfeat::model::{unilateral_residual, unilateral_sign, EcKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const N_POINTS: usize = 25;
const FD_STEP: f64 = 1e-6;
const FD_TOL: f64 = 1e-6;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn unit(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    loop {
        let v = Vector3::new(
            rng.sample::<f64, _>(StandardNormal),
            rng.sample::<f64, _>(StandardNormal),
            rng.sample::<f64, _>(StandardNormal),
        );
        if v.norm() > 1e-3 {
            return v.normalize();
        }
    }
}

fn cube(rng: &mut ChaCha8Rng, half: f64) -> Vector3<f64> {
    Vector3::new(
        rng.random_range(-half..half),
        rng.random_range(-half..half),
        rng.random_range(-half..half),
    )
}

/// A uniformly random rotation (normalised 4-D Gaussian quaternion: large rotations).
fn rotation(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
    let q = nalgebra::Quaternion::new(
        rng.sample::<f64, _>(StandardNormal),
        rng.sample::<f64, _>(StandardNormal),
        rng.sample::<f64, _>(StandardNormal),
        rng.sample::<f64, _>(StandardNormal),
    );
    *UnitQuaternion::from_quaternion(q)
        .to_rotation_matrix()
        .matrix()
}

fn pose(rng: &mut ChaCha8Rng) -> Pose {
    Pose {
        r: rotation(rng),
        t: cube(rng, 1.0),
    }
}

/// A random parameter block for `kind` at `pose`. Normals and directions are unit
/// vectors times a random scale in [0.8, 1.25] (the models must not assume unit
/// length); e-e edges are kept at least ~17° from parallel.
fn params(kind: EcKind, pose: &Pose, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let scaled = |rng: &mut ChaCha8Rng| unit(rng) * rng.random_range(0.8..1.25);
    match kind {
        EcKind::VertexFace | EcKind::FaceVertex => {
            let p = cube(rng, 0.5);
            let n = scaled(rng);
            let d = rng.random_range(-1.0..1.0);
            vec![p[0], p[1], p[2], n[0], n[1], n[2], d]
        }
        EcKind::EdgeEdge => loop {
            let p = cube(rng, 0.5);
            let u = scaled(rng);
            let q = cube(rng, 1.0);
            let ue = scaled(rng);
            let sin = u
                .normalize()
                .cross(&(pose.r.transpose() * ue.normalize()))
                .norm();
            if sin > 0.3 {
                break vec![
                    p[0], p[1], p[2], u[0], u[1], u[2], q[0], q[1], q[2], ue[0], ue[1], ue[2],
                ];
            }
        },
    }
}

fn close(a: f64, b: f64, tol: f64, scale: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + scale)
}

fn assert_close_slice(what: &str, kind: EcKind, a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len());
    let scale = a.iter().chain(b).fold(0.0f64, |m, v| m.max(v.abs()));
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            close(*x, *y, tol, scale),
            "{} {what}: entry {i}: analytic {x} vs reference {y} (scale {scale})",
            kind.name()
        );
    }
}

/// Central finite differences of a vector function of `x` (row-major m × n).
fn fd_x(f: &dyn Fn(&[f64]) -> Vec<f64>, x: &[f64]) -> Vec<f64> {
    let n = x.len();
    let m = f(x).len();
    let mut out = vec![0.0; m * n];
    for j in 0..n {
        let mut xp = x.to_vec();
        let mut xm = x.to_vec();
        xp[j] += FD_STEP;
        xm[j] -= FD_STEP;
        let (fp, fm) = (f(&xp), f(&xm));
        for i in 0..m {
            out[i * n + j] = (fp[i] - fm[i]) / (2.0 * FD_STEP);
        }
    }
    out
}

/// Central finite differences in the pose perturbation `z = [δt; δθ]`, applied through
/// `Pose::perturbed` (row-major m × 6).
fn fd_z(f: &dyn Fn(&Pose) -> Vec<f64>, pose: &Pose) -> Vec<f64> {
    let m = f(pose).len();
    let mut out = vec![0.0; m * 6];
    for j in 0..6 {
        let mut dz = Vector6::zeros();
        dz[j] = FD_STEP;
        let (fp, fm) = (f(&pose.perturbed(&dz)), f(&pose.perturbed(&-dz)));
        for i in 0..m {
            out[i * 6 + j] = (fp[i] - fm[i]) / (2.0 * FD_STEP);
        }
    }
    out
}

fn row_major6(m: &nalgebra::Matrix6<f64>) -> Vec<f64> {
    (0..36).map(|k| m[(k / 6, k % 6)]).collect()
}

fn check_jacobians(kind: EcKind, seed: u64) -> usize {
    let model = kind.model();
    let n = model.n_params();
    let nl = model.n_lift();
    assert_eq!(model.param_names().len(), n);
    let mut rng = rng(seed);
    let mut checked = 0;
    for _ in 0..N_POINTS {
        let pose = pose(&mut rng);
        let x = params(kind, &pose, &mut rng);

        // ∂h/∂x
        let mut jx = vec![0.0; n];
        model.pose_jac_x(&x, &pose, &mut jx);
        let fd = fd_x(&|x| vec![model.pose_residual(x, &pose)], &x);
        assert_close_slice("pose_jac_x", kind, &jx, &fd, FD_TOL);

        // ∂h/∂z
        let jz = model.pose_jac_z(&x, &pose);
        let fd = fd_z(&|p| vec![model.pose_residual(&x, p)], &pose);
        assert_close_slice("pose_jac_z", kind, jz.as_slice(), &fd, FD_TOL);

        // ∂G/∂x
        let mut gx = vec![0.0; 6 * n];
        model.wrench_base_jac_x(&x, &pose, &mut gx);
        let fd = fd_x(&|x| model.wrench_base(x, &pose).as_slice().to_vec(), &x);
        assert_close_slice("wrench_base_jac_x", kind, &gx, &fd, FD_TOL);

        // ∂G/∂z
        let gz = row_major6(&model.wrench_base_jac_z(&x, &pose));
        let fd = fd_z(&|p| model.wrench_base(&x, p).as_slice().to_vec(), &pose);
        assert_close_slice("wrench_base_jac_z", kind, &gz, &fd, FD_TOL);

        // ∂g/∂x
        let mut lj = vec![0.0; nl * n];
        model.lift_jac(&x, &mut lj);
        let fd = fd_x(
            &|x| {
                let mut l = vec![0.0; nl];
                model.lift(x, &mut l);
                l
            },
            &x,
        );
        assert_close_slice("lift_jac", kind, &lj, &fd, FD_TOL);

        // ∂G/∂x′ at x′ = g(x)
        let mut xl = vec![0.0; nl];
        model.lift(&x, &mut xl);
        let mut glj = vec![0.0; 6 * nl];
        model.wrench_base_from_lift_jac(&xl, &pose, &mut glj);
        let fd = fd_x(
            &|xl| model.wrench_base_from_lift(xl, &pose).as_slice().to_vec(),
            &xl,
        );
        assert_close_slice("wrench_base_from_lift_jac", kind, &glj, &fd, FD_TOL);

        // Chain rule through the lift: ∂h/∂x = H · ∂g/∂x.
        let mut row = vec![0.0; nl];
        model.pose_row(&pose, &mut row);
        let chain: Vec<f64> = (0..n)
            .map(|j| (0..nl).map(|i| row[i] * lj[i * n + j]).sum())
            .collect();
        assert_close_slice("H·∂g/∂x vs pose_jac_x", kind, &chain, &jx, 1e-12);
        checked += 1;
    }
    checked
}

#[test]
fn jacobians_vertex_face() {
    assert_eq!(check_jacobians(EcKind::VertexFace, 11), N_POINTS);
}

#[test]
fn jacobians_face_vertex() {
    assert_eq!(check_jacobians(EcKind::FaceVertex, 12), N_POINTS);
}

#[test]
fn jacobians_edge_edge() {
    assert_eq!(check_jacobians(EcKind::EdgeEdge, 13), N_POINTS);
}

/// `h(x, z) = H(z) g(x) + c(z)` to 1e-12 relative, and `G(g(x)) = G(x)`.
#[test]
fn lift_is_exact_for_every_kind() {
    let mut rng = rng(21);
    let mut checked = 0;
    for kind in EcKind::ALL {
        let model = kind.model();
        let nl = model.n_lift();
        for _ in 0..N_POINTS {
            let pose = pose(&mut rng);
            let x = params(kind, &pose, &mut rng);
            let mut xl = vec![0.0; nl];
            model.lift(&x, &mut xl);
            let mut row = vec![0.0; nl];
            let c = model.pose_row(&pose, &mut row);
            let terms: Vec<f64> = row.iter().zip(&xl).map(|(a, b)| a * b).collect();
            let lin: f64 = terms.iter().sum::<f64>() + c;
            let scale: f64 = terms.iter().map(|v| v.abs()).sum::<f64>() + c.abs();
            let h = model.pose_residual(&x, &pose);
            assert!(
                (h - lin).abs() <= 1e-12 * scale,
                "{}: h = {h}, H·g + c = {lin}, scale {scale}",
                kind.name()
            );
            let g = model.wrench_base(&x, &pose);
            let gl = model.wrench_base_from_lift(&xl, &pose);
            assert!(
                (g - gl).norm() <= 1e-12 * (1.0 + g.norm()),
                "{}: G = {g}, G(lift) = {gl}",
                kind.name()
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 3 * N_POINTS);
}

/// The lift row depends on the pose only: the same row serves every `x`.
#[test]
fn pose_row_is_independent_of_the_state() {
    let mut rng = rng(22);
    for kind in EcKind::ALL {
        let model = kind.model();
        let nl = model.n_lift();
        let pose = pose(&mut rng);
        let mut row = vec![0.0; nl];
        let c = model.pose_row(&pose, &mut row);
        // h is then affine in g(x): h(x1) − h(x2) = H (g(x1) − g(x2)).
        for _ in 0..5 {
            let x1 = params(kind, &pose, &mut rng);
            let x2 = params(kind, &pose, &mut rng);
            let (mut l1, mut l2) = (vec![0.0; nl], vec![0.0; nl]);
            model.lift(&x1, &mut l1);
            model.lift(&x2, &mut l2);
            let dl: f64 = (0..nl).map(|i| row[i] * (l1[i] - l2[i])).sum();
            let dh = model.pose_residual(&x1, &pose) - model.pose_residual(&x2, &pose);
            assert!(
                (dl - dh).abs() < 1e-12 * (1.0 + dh.abs()),
                "{}",
                kind.name()
            );
            let h1 = model.pose_residual(&x1, &pose);
            let lin1: f64 = (0..nl).map(|i| row[i] * l1[i]).sum::<f64>() + c;
            assert!((h1 - lin1).abs() < 1e-11);
        }
    }
}

/// The wrench in `{g}` about the gripper origin of a force `f_w` (in `{w}`) applied at
/// the world point `x_w`, computed in the world frame (independent of the models).
fn wrench_of_world_force(pose: &Pose, f_w: &Vector3<f64>, x_w: &Vector3<f64>) -> Vector6<f64> {
    let m_w = (x_w - pose.t).cross(f_w);
    let f = pose.r.transpose() * f_w;
    let m = pose.r.transpose() * m_w;
    Vector6::new(f[0], f[1], f[2], m[0], m[1], m[2])
}

/// v-f: a vertex placed exactly on a plane; the wrench base is a unit force along the
/// face normal through the vertex, pointing into free space.
#[test]
fn vertex_face_physics() {
    let model = EcKind::VertexFace.model();
    let mut rng = rng(31);
    let mut checked = 0;
    for _ in 0..N_POINTS {
        let n = unit(&mut rng);
        let d = rng.random_range(-1.0..1.0);
        let p = cube(&mut rng, 0.5);
        let r = rotation(&mut rng);
        // Pick t so that R p + t lies on the plane: start anywhere, project.
        let t0 = cube(&mut rng, 1.0);
        let t = t0 + (d - n.dot(&(r * p + t0))) * n;
        let pose = Pose { r, t };
        let x = [p[0], p[1], p[2], n[0], n[1], n[2], d];
        assert!(model.pose_residual(&x, &pose).abs() < 1e-12);
        // Moving the object by δ along n changes h by δ; tangentially not at all.
        let tang = n.cross(&unit(&mut rng)).normalize();
        let shift = |dt: Vector3<f64>| Pose { r, t: t + dt };
        assert!((model.pose_residual(&x, &shift(0.01 * n)) - 0.01).abs() < 1e-12);
        assert!(model.pose_residual(&x, &shift(0.3 * tang)).abs() < 1e-12);

        let g = model.wrench_base(&x, &pose);
        let expected = wrench_of_world_force(&pose, &n, &(r * p + t));
        assert!(
            (g - expected).norm() < 1e-12,
            "G = {g}, expected {expected}"
        );
        let f = g.fixed_rows::<3>(0).into_owned();
        let m = g.fixed_rows::<3>(3).into_owned();
        assert!((f.norm() - 1.0).abs() < 1e-12);
        assert!(f.dot(&m).abs() < 1e-12, "a pure force: moment ⟂ force");
        // Line of action through the vertex: the moment about p vanishes.
        assert!((m - p.cross(&f)).norm() < 1e-12);
        // The force on the object points into free space (out of the environment face).
        let probe = r * p + t + 1e-3 * (r * f);
        assert!(n.dot(&probe) - d > 0.0);
        assert!((model.contact_point_world(&x, &pose) - (r * p + t)).norm() < 1e-12);
        checked += 1;
    }
    assert_eq!(checked, N_POINTS);
}

/// f-v: an environment vertex placed exactly on an object face.
#[test]
fn face_vertex_physics() {
    let model = EcKind::FaceVertex.model();
    let mut rng = rng(32);
    let mut checked = 0;
    for _ in 0..N_POINTS {
        // Object face in {g}, a point c on it.
        let n = unit(&mut rng);
        let d = rng.random_range(-0.5..0.5);
        let tang = n.cross(&unit(&mut rng)).normalize();
        let c = d * n + rng.random_range(-0.3..0.3) * tang;
        assert!((n.dot(&c) - d).abs() < 1e-14);
        // Environment vertex anywhere in {w}; the pose puts c on it.
        let q = cube(&mut rng, 1.0);
        let r = rotation(&mut rng);
        let t = q - r * c;
        let pose = Pose { r, t };
        let x = [q[0], q[1], q[2], n[0], n[1], n[2], d];
        assert!(model.pose_residual(&x, &pose).abs() < 1e-12);
        // Moving the object by δ along its face normal (in {w}) pushes the vertex δ
        // *into* the object: h = −δ.
        let shift = |dt: Vector3<f64>| Pose { r, t: t + dt };
        assert!((model.pose_residual(&x, &shift(0.01 * (r * n))) + 0.01).abs() < 1e-12);
        assert!(model.pose_residual(&x, &shift(0.2 * (r * tang))).abs() < 1e-12);

        // The vertex pushes the object along −n (world −R n), at q.
        let g = model.wrench_base(&x, &pose);
        let expected = wrench_of_world_force(&pose, &(-(r * n)), &q);
        assert!(
            (g - expected).norm() < 1e-12,
            "G = {g}, expected {expected}"
        );
        let f = g.fixed_rows::<3>(0).into_owned();
        let m = g.fixed_rows::<3>(3).into_owned();
        assert!(f.dot(&m).abs() < 1e-12);
        assert!((m - c.cross(&f)).norm() < 1e-12, "line of action through c");
        assert!((model.contact_point_world(&x, &pose) - q).norm() < 1e-12);
        checked += 1;
    }
    assert_eq!(checked, N_POINTS);
}

/// e-e: two lines constructed to intersect at a known point, then two skew lines with a
/// known common perpendicular.
#[test]
fn edge_edge_physics() {
    let model = EcKind::EdgeEdge.model();
    let mut rng = rng(33);
    let mut checked = 0;
    for _ in 0..N_POINTS {
        let p = cube(&mut rng, 0.5);
        let u = unit(&mut rng);
        let s0 = rng.random_range(-0.3..0.3);
        let xg = p + s0 * u; // the intersection, on the object edge
        let r = rotation(&mut rng);
        let t = cube(&mut rng, 1.0);
        let pose = Pose { r, t };
        let xw = r * xg + t;
        let ue = loop {
            let ue = unit(&mut rng);
            if (r * u).cross(&ue).norm() > 0.3 {
                break ue;
            }
        };
        let q = xw - rng.random_range(-0.5..0.5) * ue;
        let x = [
            p[0], p[1], p[2], u[0], u[1], u[2], q[0], q[1], q[2], ue[0], ue[1], ue[2],
        ];
        assert!(model.pose_residual(&x, &pose).abs() < 1e-12);

        // Common normal in {w}, independent of the model: perpendicular to both edges.
        let nw = (r * u).cross(&ue).normalize();
        let g = model.wrench_base(&x, &pose);
        let f = g.fixed_rows::<3>(0).into_owned();
        let m = g.fixed_rows::<3>(3).into_owned();
        assert!((f.norm() - 1.0).abs() < 1e-12);
        assert!(f.dot(&u).abs() < 1e-12 && (r * f).dot(&ue).abs() < 1e-12);
        assert!(((r * f).dot(&nw).abs() - 1.0).abs() < 1e-12);
        let expected = wrench_of_world_force(&pose, &(r * f), &xw);
        assert!(
            (g - expected).norm() < 1e-12,
            "G = {g}, expected {expected}"
        );
        assert!(f.dot(&m).abs() < 1e-12);
        assert!(
            (m - xg.cross(&f)).norm() < 1e-12,
            "line of action through X"
        );
        assert!((model.contact_point_world(&x, &pose) - xw).norm() < 1e-12);

        // Skew lines: move the environment edge by δ along the common normal. The
        // closest point on the object edge stays X and h = −δ |u × Rᵀu_e|. The base
        // keeps its direction +n̂; the object lies on the −n̂ side, and approaching the
        // edge (moving along +n̂) makes the unilateral sign −1: the physical force
        // φ G_f pushes the object back along −n̂.
        let delta = rng.random_range(0.01..0.2);
        let q2 = q + delta * nw;
        let x2 = [
            p[0], p[1], p[2], u[0], u[1], u[2], q2[0], q2[1], q2[2], ue[0], ue[1], ue[2],
        ];
        let sin = (r * u).cross(&ue).norm();
        assert!((model.pose_residual(&x2, &pose) + delta * sin).abs() < 1e-12);
        assert!((model.contact_point_world(&x2, &pose) - xw).norm() < 1e-12);
        let g2 = model.wrench_base(&x2, &pose);
        let f2 = pose.r * g2.fixed_rows::<3>(0).into_owned();
        assert!((f2 - nw).norm() < 1e-12);
        assert_eq!(unilateral_sign(&model.normal_world(&x2, &pose), &nw), -1.0);
        let expected2 = wrench_of_world_force(&pose, &f2, &xw);
        assert!((g2 - expected2).norm() < 1e-12);
        checked += 1;
    }
    assert_eq!(checked, N_POINTS);
}

/// Parallel edges: every output is finite, and the wrench base is zero (documented).
#[test]
fn edge_edge_parallel_is_finite() {
    let model = EcKind::EdgeEdge.model();
    let mut rng = rng(34);
    for k in 0..N_POINTS {
        let pose = pose(&mut rng);
        let p = cube(&mut rng, 0.5);
        let u = unit(&mut rng);
        // u_e parallel to R u (also the exactly-zero direction case once).
        let ue = if k == 0 {
            Vector3::zeros()
        } else {
            (pose.r * u) * rng.random_range(-2.0..2.0)
        };
        let q = cube(&mut rng, 1.0);
        let x = [
            p[0], p[1], p[2], u[0], u[1], u[2], q[0], q[1], q[2], ue[0], ue[1], ue[2],
        ];
        let mut buf = vec![0.0; 75 * 12];
        assert!(model.pose_residual(&x, &pose).is_finite());
        model.pose_jac_x(&x, &pose, &mut buf[..12]);
        assert!(buf[..12].iter().all(|v| v.is_finite()));
        assert!(model.pose_jac_z(&x, &pose).iter().all(|v| v.is_finite()));
        let g = model.wrench_base(&x, &pose);
        assert_eq!(g, Vector6::zeros());
        model.wrench_base_jac_x(&x, &pose, &mut buf[..72]);
        assert!(buf[..72].iter().all(|v| *v == 0.0));
        assert!(model.wrench_base_jac_z(&x, &pose).iter().all(|v| *v == 0.0));
        model.lift_jac(&x, &mut buf);
        assert!(buf.iter().all(|v| v.is_finite()));
        let mut xl = vec![0.0; 75];
        model.lift(&x, &mut xl);
        assert!(model
            .wrench_base_from_lift(&xl, &pose)
            .iter()
            .all(|v| v.is_finite()));
        let cp = model.contact_point_world(&x, &pose);
        assert!(cp.iter().all(|v| v.is_finite()));
        // The contact point is the foot of q on the object edge.
        let pw = pose.transform(&p);
        let uw = pose.r * u;
        let foot = pw + (q - pw).dot(&uw) * uw;
        assert!((cp - foot).norm() < 1e-12);
    }
}

/// A positive φ pushes the object towards increasing h (for v-f and f-v: out of
/// contact into free space), for every kind: `R G_f · ∂h/∂δt > 0`.
#[test]
fn positive_phi_opens_the_contact() {
    let mut rng = rng(35);
    for kind in EcKind::ALL {
        let model = kind.model();
        for _ in 0..N_POINTS {
            let pose = pose(&mut rng);
            let x = params(kind, &pose, &mut rng);
            let g = model.wrench_base(&x, &pose);
            let fw = pose.r * g.fixed_rows::<3>(0).into_owned();
            let dh = model.pose_jac_z(&x, &pose).fixed_rows::<3>(0).into_owned();
            assert!(fw.dot(&dh) > 0.0, "{}", kind.name());
            assert!((model.normal_world(&x, &pose) - fw).norm() < 1e-12);
        }
    }
}

/// The velocity of the contact point along the contact normal is the rate of the pose
/// residual (exactly for v-f and f-v; divided by |n_c| for e-e, at contact), so the
/// unilateral sign (eqs. 5–6) says φ > 0 exactly when the contact is being closed.
#[test]
fn approach_velocity_gives_the_unilateral_sign() {
    let mut rng = rng(36);
    let mut checked = 0;
    for kind in EcKind::ALL {
        let model = kind.model();
        for _ in 0..N_POINTS {
            let mut pose = pose(&mut rng);
            let x = params(kind, &pose, &mut rng);
            // Bring the contact to h = 0 by a translation along ∂h/∂δt (h is affine in t).
            let gt = model.pose_jac_z(&x, &pose).fixed_rows::<3>(0).into_owned();
            pose.t -= model.pose_residual(&x, &pose) / gt.norm_squared() * gt;
            assert!(model.pose_residual(&x, &pose).abs() < 1e-12);
            let v = cube(&mut rng, 1.0);
            let w = cube(&mut rng, 1.0);
            let at = |s: f64| Pose {
                r: pose.r * exp_so3(&(s * w)),
                t: pose.t + s * v,
            };
            let e = 1e-6;
            let vel = (model.contact_point_world(&x, &at(e))
                - model.contact_point_world(&x, &at(-e)))
                / (2.0 * e);
            let hdot =
                (model.pose_residual(&x, &at(e)) - model.pose_residual(&x, &at(-e))) / (2.0 * e);
            let n = model.normal_world(&x, &pose);
            let expected = match kind {
                EcKind::EdgeEdge => {
                    let u = Vector3::new(x[3], x[4], x[5]);
                    let ue = Vector3::new(x[9], x[10], x[11]);
                    hdot / u.cross(&(pose.r.transpose() * ue)).norm()
                }
                _ => hdot,
            };
            assert!(
                (n.dot(&vel) - expected).abs() < 1e-6 * (1.0 + expected.abs()),
                "{}: n·v = {}, expected {expected}",
                kind.name(),
                n.dot(&vel)
            );
            if expected.abs() > 1e-3 {
                let s = unilateral_sign(&n, &vel);
                assert_eq!(s, if hdot < 0.0 { 1.0 } else { -1.0 }, "{}", kind.name());
            }
            checked += 1;
        }
    }
    assert_eq!(checked, 3 * N_POINTS);
}

/// Eqs. 5–7 on hand-computed cases.
#[test]
fn unilateral_sign_and_residual_by_hand() {
    let n = Vector3::new(0.0, 0.0, 1.0);
    // Approaching a floor from above (moving down): φ > 0 expected.
    assert_eq!(unilateral_sign(&n, &Vector3::new(0.3, 0.0, -0.1)), 1.0);
    // Moving away: φ < 0 expected (eq. 6).
    assert_eq!(unilateral_sign(&n, &Vector3::new(0.3, 0.0, 0.1)), -1.0);
    // A tilted normal: n·v = (1, 1, 0)/√2 · (−1, 0.5, 0) < 0.
    let nt = Vector3::new(1.0, 1.0, 0.0) / 2f64.sqrt();
    assert_eq!(unilateral_sign(&nt, &Vector3::new(-1.0, 0.5, 0.0)), 1.0);

    // Eq. 7: Σ (|φ_i| − s_i φ_i).
    assert_eq!(unilateral_residual(&[2.0, 3.0], &[1.0, 1.0]), 0.0);
    assert_eq!(unilateral_residual(&[2.0, -3.0], &[1.0, -1.0]), 0.0);
    // One violating contact: |−3| − (1)(−3) = 6.
    assert_eq!(unilateral_residual(&[2.0, -3.0], &[1.0, 1.0]), 6.0);
    // Both violating: (|−2| + 2) + (|4| − (−1)(4)) = 4 + 8 = 12.
    assert_eq!(unilateral_residual(&[-2.0, 4.0], &[1.0, -1.0]), 12.0);
    assert_eq!(unilateral_residual(&[0.0], &[1.0]), 0.0);
    assert_eq!(unilateral_residual(&[], &[]), 0.0);

    // The paper's form of eq. 7, Σ sign(φ_i) φ_i + sign(n_i·v_i) φ_i, agrees.
    let cases = [
        (
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(0.0, 0.0, -1.0),
            2.5,
        ),
        (
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 2.0, 0.0),
            1.5,
        ),
        (
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(-1.0, 0.0, 0.0),
            -0.7,
        ),
    ];
    let phi: Vec<f64> = cases.iter().map(|c| c.2).collect();
    let s: Vec<f64> = cases.iter().map(|c| unilateral_sign(&c.0, &c.1)).collect();
    let paper: f64 = cases
        .iter()
        .map(|(n, v, p)| p.signum() * p + n.dot(v).signum() * p)
        .sum();
    assert_eq!(unilateral_residual(&phi, &s), paper);
    // Case 2 (1.5 while moving away) and case 3 (−0.7 while approaching) violate.
    assert_eq!(paper, 2.0 * 1.5 + 2.0 * 0.7);
}

#[test]
fn kinds_and_names() {
    for kind in EcKind::ALL {
        assert_eq!(EcKind::from_name(kind.name()), Some(kind));
        let m = kind.model();
        assert_eq!(m.param_names().len(), m.n_params());
    }
    assert_eq!(EcKind::FaceVertex.model().n_lift(), 13);
    assert_eq!(EcKind::EdgeEdge.model().n_lift(), 12 + 9 + 27 + 27);
    assert_eq!(EcKind::from_name("x-y"), None);
}

/// `ContactModel::pose_row_dz` (exact for v-f, the models' own differences otherwise)
/// against central differences of `pose_row` through `Pose::perturbed`, along random
/// perturbation directions.
#[test]
fn pose_row_derivative_matches_finite_differences() {
    let mut rng = rng(23);
    let mut checked = 0;
    for kind in EcKind::ALL {
        let model = kind.model();
        let nl = model.n_lift();
        for _ in 0..N_POINTS {
            let pose = pose(&mut rng);
            let dz = Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0));
            let mut d = vec![0.0; nl];
            model.pose_row_dz(&pose, &dz, &mut d);
            let (mut up, mut dn) = (vec![0.0; nl], vec![0.0; nl]);
            model.pose_row(&pose.perturbed(&(dz * FD_STEP)), &mut up);
            model.pose_row(&pose.perturbed(&(dz * -FD_STEP)), &mut dn);
            let fd: Vec<f64> = (0..nl).map(|i| (up[i] - dn[i]) / (2.0 * FD_STEP)).collect();
            assert_close_slice("pose_row_dz", kind, &d, &fd, 1e-6);
            checked += 1;
        }
    }
    assert_eq!(checked, 3 * N_POINTS);
}
