//! Initial estimate of a newly gained vertex-face contact (the mean of its V-A prior
//! and its first linearisation point).
//!
//! After a gain the measured wrench is `w_s = Σ_i φ_{s,i} G_i(s) + φ_{s,new} G_new(s)`
//! with `G_new = [Rᵀn; p × Rᵀn]`. The part of `w` that the old base does not span is
//! *not* the new contact's wrench (its component along the old span is lost), so the
//! new contact is fitted jointly over the first samples after the detection by
//! alternating least squares: per-sample wrench coordinates `φ` given `(p, n)`, then
//! the normal from the new contact's forces, the vertex from its moments and from the
//! pose equation `n · (R p + t) = d`. Several starts (the existing faces' normals, the
//! residual force direction; the existing vertices, the residual line of action) are
//! tried and the fit with the smallest whitened residual and positive `φ_new` wins.
//!
//! The normal is taken from the part of the new contact's force that the old contacts
//! could not carry (`carried_removed`): three contacts on a face carry every force
//! along its normal at any point, so the new contact's share of such a force is not
//! observed, and left in, it only tilts the new face (the cube's wall in CF4, whose
//! tilt nothing else observes, started tens of degrees off and stayed there; over 40
//! cube seeds the spurious CF changes went 24 → 4 without it).
//!
//! Where along its line of action the new vertex lies is what the first samples
//! place worst: the pose equation separates the vertex's height along the normal from
//! the face's offset by second-order effects only (V-B), and the fit's weak prior
//! leaves the vertex near its start, the gripper origin's side of the line. When the
//! new contact's normal lies within the friction cone of a face already known to a
//! few millimetres, [`onto_known_face`] moves the vertex along that line onto the
//! face: the explanation that the library's merge hypotheses (`f2 = f1`) then test,
//! and a linearisation point at the right height for the friction directions.

use crate::geometry::{Pose, Sample};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix4, Vector3, Vector4, Vector6};

/// Inputs of the fit for one sample.
pub struct FitSample<'a> {
    /// The sample.
    pub sample: &'a Sample,
    /// Wrench bases of the existing contacts at this sample (6 × k).
    pub old: DMatrix<f64>,
}

/// A fitted new contact.
#[derive(Clone, Debug)]
pub struct Fit {
    /// Vertex in `{g}`.
    pub p: Vector3<f64>,
    /// Unit normal in `{w}` (force on the object along `+n`).
    pub n: Vector3<f64>,
    /// Face offset.
    pub d: f64,
    /// Whitened residual per sample (mean square).
    pub score: f64,
}

/// A face already in the model, in `{w}`: unit normal `n`, offset `d` (`n · x = d`)
/// and the covariance of `(n, d)` (4 × 4, the selected model's).
#[derive(Clone, Debug)]
pub struct KnownFace {
    /// Unit normal.
    pub n: Vector3<f64>,
    /// Offset (m).
    pub d: f64,
    /// Covariance of `(a, b, c, d)`.
    pub cov: Matrix4<f64>,
}

/// The new vertex `p` (in `{g}`, fitted with unit normal `n` in `{w}`) moved along its
/// line of action at `pose` onto the known face whose normal is nearest to `n`, among
/// those within `max_angle` (rad) of it on which the moved point is known to
/// `max_sigma` (m: the standard deviation of `n · x − d` there, from the face's
/// covariance). `None` when no face qualifies.
pub fn onto_known_face(
    p: &Vector3<f64>,
    n: &Vector3<f64>,
    pose: &Pose,
    faces: &[KnownFace],
    max_angle: f64,
    max_sigma: f64,
) -> Option<Vector3<f64>> {
    // The line of action in {g}: through p along the contact force's direction.
    let u = pose.r.transpose() * n;
    let mut best: Option<(f64, Vector3<f64>)> = None;
    for f in faces {
        let angle = f.n.dot(n).clamp(-1.0, 1.0).acos();
        if angle.is_nan() || angle > max_angle {
            continue;
        }
        // The line's direction along the face's normal: cos(angle), so at least
        // cos(max_angle); a line nearly parallel to the face meets it nowhere near.
        let den = f.n.dot(&(pose.r * u));
        if den < 0.1 {
            continue;
        }
        let lam = (f.d - f.n.dot(&pose.transform(p))) / den;
        let q = p + u * lam;
        let x = pose.transform(&q);
        let j = Vector4::new(x[0], x[1], x[2], -1.0);
        let var = (j.transpose() * f.cov * j)[0];
        if !var.is_finite() || var.max(0.0).sqrt() > max_sigma {
            continue;
        }
        if best.as_ref().is_none_or(|b| angle < b.0) {
            best = Some((angle, q));
        }
    }
    best.map(|b| b.1)
}

/// Non-negative least squares for the wrench coordinates (unilateral contacts,
/// eqs. 5–7), by the same active-set rule as the NMSKF.
fn solve_phi(g: &DMatrix<f64>, w: &Vector6<f64>, wh: &Vector6<f64>) -> DVector<f64> {
    let k = g.ncols();
    let mut active: Vec<usize> = (0..k).collect();
    let ww = DVector::from_fn(6, |r, _| w[r] * wh[r]);
    let mut out = DVector::zeros(k);
    while !active.is_empty() {
        let gw = DMatrix::from_fn(6, active.len(), |r, c| g[(r, active[c])] * wh[r]);
        // Normal equations with a tiny ridge: k ≤ 12 unknowns, solved per sample.
        let mut gtg = gw.transpose() * &gw;
        let ridge = 1e-10 * gtg.diagonal().max().max(1e-300);
        for i in 0..gtg.nrows() {
            gtg[(i, i)] += ridge;
        }
        let sol = gtg
            .cholesky()
            .map(|c| c.solve(&(gw.transpose() * &ww)))
            .unwrap_or_else(|| DVector::zeros(active.len()));
        let (imin, vmin) =
            sol.iter().enumerate().fold(
                (0, f64::INFINITY),
                |a, (i, v)| if *v < a.1 { (i, *v) } else { a },
            );
        if vmin < 0.0 {
            active.remove(imin);
            continue;
        }
        for (c, &i) in active.iter().enumerate() {
            out[i] = sol[c];
        }
        break;
    }
    out
}

/// `f` without its components that the old contacts carry as well: the force
/// directions `u` at `p` whose wrench `[u; p × u]` lies in the span of the old
/// contacts' columns (three contacts on a face carry every force along its normal,
/// at any point). The new contact's share of such a force is not observable, and
/// would only tilt its face; in any other direction `f` is unchanged.
fn carried_removed(old: &DMatrix<f64>, p: &Vector3<f64>, f: &Vector3<f64>) -> Vector3<f64> {
    if old.ncols() == 0 {
        return *f;
    }
    // An orthonormal basis of the old columns' span.
    let svd = old.clone().svd(true, false);
    let Some(u) = svd.u else {
        return *f;
    };
    let top = svd.singular_values.max();
    // M = [I; [p]×] maps a force at p to its wrench; B = (I − Q Qᵀ) M is the part of
    // that wrench outside the old span.
    let mut b = DMatrix::zeros(6, 3);
    b.view_mut((0, 0), (3, 3)).fill_with_identity();
    b.view_mut((3, 0), (3, 3))
        .copy_from(&crate::geometry::skew(p));
    let scale = b.norm().max(1e-300);
    for (j, sv) in svd.singular_values.iter().enumerate() {
        if *sv > 1e-9 * top {
            let q = u.column(j).into_owned();
            let proj = q.transpose() * &b;
            b -= &q * proj;
        }
    }
    let bs = b.svd(false, true);
    let Some(vt) = bs.v_t else {
        return *f;
    };
    let mut out = *f;
    for (i, sv) in bs.singular_values.iter().enumerate() {
        if *sv < 1e-6 * scale {
            let v = Vector3::new(vt[(i, 0)], vt[(i, 1)], vt[(i, 2)]);
            out -= v * v.dot(&out);
        }
    }
    out
}

fn new_base(p: &Vector3<f64>, n: &Vector3<f64>, s: &Sample) -> Vector6<f64> {
    let u = s.pose.r.transpose() * n;
    let m = p.cross(&u);
    Vector6::new(u[0], u[1], u[2], m[0], m[1], m[2])
}

/// Fit a new v-f contact. `whiten` holds `1/σ` per wrench component, `pose_std` the
/// standard deviation of a pose equation (m),
/// `prior_std` that of the vertex around each start (m).
pub fn fit_vertex_face(
    samples: &[FitSample],
    starts_n: &[Vector3<f64>],
    starts_p: &[Vector3<f64>],
    whiten: &Vector6<f64>,
    pose_std: f64,
    prior_std: f64,
) -> Option<Fit> {
    if samples.is_empty() {
        return None;
    }
    let k = samples[0].old.ncols();
    let mut best: Option<Fit> = None;
    for n0 in starts_n {
        if n0.norm() < 1e-9 {
            continue;
        }
        for p0 in starts_p {
            let mut n = n0.normalize();
            let mut p = *p0;
            let mut d = samples
                .iter()
                .map(|fs| n.dot(&fs.sample.pose.transform(&p)))
                .sum::<f64>()
                / samples.len() as f64;
            let mut score = f64::INFINITY;
            let mut positive = false;
            for _ in 0..12 {
                // (a) wrench coordinates per sample.
                let mut phis = Vec::with_capacity(samples.len());
                let mut sc = 0.0;
                for fs in samples {
                    let mut g = DMatrix::zeros(6, k + 1);
                    g.view_mut((0, 0), (6, k)).copy_from(&fs.old);
                    g.column_mut(k).copy_from(&new_base(&p, &n, fs.sample));
                    let phi = solve_phi(&g, &fs.sample.wrench, whiten);
                    let r = fs.sample.wrench - Vector6::from_column_slice((&g * &phi).as_slice());
                    sc += r.component_mul(whiten).norm_squared();
                    let pose_r = (n.dot(&fs.sample.pose.transform(&p)) - d) / pose_std;
                    sc += pose_r * pose_r;
                    phis.push(phi);
                }
                score = sc / samples.len() as f64;
                // Unilateral (eqs. 5–7): every contact pushes on most samples.
                positive = phis.iter().filter(|f| f[k] > 0.0).count() * 2 > phis.len();
                // (b) normal from the new contact's forces (in {w}).
                let mut nsum = Vector3::zeros();
                for (fs, phi) in samples.iter().zip(&phis) {
                    let mut r = fs.sample.wrench;
                    for i in 0..k {
                        r -= fs.old.column(i) * phi[i];
                    }
                    let f = carried_removed(&fs.old, &p, &Vector3::new(r[0], r[1], r[2]));
                    nsum += fs.sample.pose.r * f * phi[k].signum();
                }
                if nsum.norm() > 1e-9 {
                    n = nsum.normalize();
                }
                // (c) vertex and offset from the moments and the pose equation.
                // A weak prior (σ = prior_std) keeps directions the few samples do not
                // observe (along the line of action) at the start point.
                let rows = samples.len() * 4 + 3;
                let mut a = DMatrix::zeros(rows, 4);
                let mut b = DVector::zeros(rows);
                for c in 0..3 {
                    a[(rows - 3 + c, c)] = 1.0 / prior_std;
                    b[rows - 3 + c] = p0[c] / prior_std;
                }
                for (j, (fs, phi)) in samples.iter().zip(&phis).enumerate() {
                    let mut r = fs.sample.wrench;
                    for i in 0..k {
                        r -= fs.old.column(i) * phi[i];
                    }
                    let u = fs.sample.pose.r.transpose() * n;
                    let sk: Matrix3<f64> = -crate::geometry::skew(&u) * phi[k];
                    for q in 0..3 {
                        for c in 0..3 {
                            a[(4 * j + q, c)] = sk[(q, c)] * whiten[3 + q];
                        }
                        b[4 * j + q] = r[3 + q] * whiten[3 + q];
                    }
                    for c in 0..3 {
                        a[(4 * j + 3, c)] = u[c] / pose_std;
                    }
                    a[(4 * j + 3, 3)] = -1.0 / pose_std;
                    b[4 * j + 3] = -n.dot(&fs.sample.pose.t) / pose_std;
                }
                if let Ok(sol) = a.svd(true, true).solve(&b, 1e-12) {
                    p = Vector3::new(sol[0], sol[1], sol[2]);
                    d = sol[3];
                }
            }
            if positive && best.as_ref().is_none_or(|b| score < b.score) && score.is_finite() {
                best = Some(Fit { p, n, d, score });
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Closed form: vertical forces at three non-collinear points span every vertical
    /// force at any point, so a new force loses its vertical component and keeps the
    /// rest; one contact carries only the forces along its own line of action, so
    /// another point's force is unchanged unless the point lies on that line.
    #[test]
    fn forces_the_old_contacts_carry_are_removed() {
        let col = |c: [f64; 3], n: [f64; 3]| {
            let (c, n) = (Vector3::from(c), Vector3::from(n));
            let m = c.cross(&n);
            DVector::from_row_slice(&[n[0], n[1], n[2], m[0], m[1], m[2]])
        };
        let z = [0.0, 0.0, 1.0];
        let three = DMatrix::from_columns(&[
            col([0.1, 0.1, 0.3], z),
            col([-0.1, 0.1, 0.3], z),
            col([-0.1, -0.1, 0.3], z),
        ]);
        let one = DMatrix::from_columns(&[col([0.1, 0.1, 0.3], z)]);
        let mut checked = 0;
        for (p, f) in [
            ([0.1, 0.1, 0.05], [-20.0, 3.0, 15.0]),
            ([0.3, -0.2, 0.3], [1.0, 2.0, -40.0]),
            ([-0.05, 0.2, 0.1], [0.0, 0.0, 7.0]),
        ] {
            let (p, f) = (Vector3::from(p), Vector3::from(f));
            let out = carried_removed(&three, &p, &f);
            assert!((out - Vector3::new(f.x, f.y, 0.0)).norm() < 1e-9, "{out:?}");
            // The first point lies on the one contact's vertical line of action: its
            // vertical force is carried there too.
            let on_line = (p.x - 0.1).abs() < 1e-12 && (p.y - 0.1).abs() < 1e-12;
            let expected = if on_line {
                Vector3::new(f.x, f.y, 0.0)
            } else {
                f
            };
            let same = carried_removed(&one, &p, &f);
            assert!((same - expected).norm() < 1e-9, "{same:?}");
            checked += 2;
        }
        assert_eq!(checked, 6);
    }

    /// Closed form: a vertex fitted on its line of action 30 cm short of the floor is
    /// moved to where that line meets the floor (on the plane and on the line); a
    /// face outside the friction cone, one known too loosely, or a fitted normal too
    /// far from every face leaves it where it is; of two faces in the cone the
    /// nearer in angle is taken.
    #[test]
    fn a_new_vertex_is_moved_along_its_line_onto_the_nearest_known_face() {
        use crate::geometry::exp_so3;
        let pose = Pose {
            r: exp_so3(&Vector3::new(3.0, 0.2, -0.4)),
            t: Vector3::new(0.4, -0.1, 1.0),
        };
        let tight = Matrix4::identity() * 1e-10;
        let floor = KnownFace {
            n: Vector3::z(),
            d: 0.68,
            cov: tight,
        };
        let wall = KnownFace {
            n: -Vector3::x(),
            d: -1.0,
            cov: tight,
        };
        // A plane tilted 6° about x, through the same point of the floor.
        let ramp_n = exp_so3(&Vector3::new(6f64.to_radians(), 0.0, 0.0)) * Vector3::z();
        let on_floor = Vector3::new(0.7, 0.2, 0.68);
        let ramp = KnownFace {
            n: ramp_n,
            d: ramp_n.dot(&on_floor),
            cov: tight,
        };
        let (max_angle, max_sigma) = ((1.5f64 * 0.2).atan(), 0.005);
        // The fitted normal, 2° off the floor's, tilted away from the ramp.
        let n = exp_so3(&Vector3::new(-2f64.to_radians(), 0.0, 0.0)) * Vector3::z();
        let u = pose.r.transpose() * n;
        let q = pose.inverse_transform(&on_floor);
        let p = q - u * 0.3;
        let mut checked = 0;
        for faces in [
            vec![floor.clone()],
            vec![wall.clone(), floor.clone(), ramp.clone()],
        ] {
            let got = onto_known_face(&p, &n, &pose, &faces, max_angle, max_sigma).unwrap();
            assert!((got - q).norm() < 1e-12, "{got:?} vs {q:?}");
            assert!((floor.n.dot(&pose.transform(&got)) - floor.d).abs() < 1e-12);
            assert!((got - p).cross(&u).norm() < 1e-12);
            checked += 1;
        }
        // The ramp alone is in the cone too: the point moves onto the ramp.
        let got = onto_known_face(
            &p,
            &n,
            &pose,
            std::slice::from_ref(&ramp),
            max_angle,
            max_sigma,
        )
        .unwrap();
        assert!((ramp.n.dot(&pose.transform(&got)) - ramp.d).abs() < 1e-12);
        // None of these qualify.
        let loose = KnownFace {
            cov: Matrix4::from_diagonal(&Vector4::new(1e-10, 1e-10, 1e-10, 0.01)),
            ..floor.clone()
        };
        let steep = exp_so3(&Vector3::new(20f64.to_radians(), 0.0, 0.0)) * Vector3::z();
        for (faces, n) in [
            (vec![wall.clone()], n),
            (vec![loose], n),
            (vec![floor.clone()], steep),
        ] {
            assert!(onto_known_face(&p, &n, &pose, &faces, max_angle, max_sigma).is_none());
            checked += 1;
        }
        assert_eq!(checked, 5);
    }
}
