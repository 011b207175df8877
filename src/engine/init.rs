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

use crate::geometry::Sample;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3, Vector6};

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
}
