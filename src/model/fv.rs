//! Face-vertex EC: environment vertex `q` in `{w}` on an object face `(a, b, c, d)` in `{g}`.
//!
//! Parameters `x = [qx, qy, qz, a, b, c, d]`, `n = (a, b, c)`, the object face is
//! `n · y = d` for `y` in `{g}`, with `n` pointing out of the object into free space.
//!
//! ## Derivation
//!
//! * **Contact point in `{g}`.** The environment vertex seen from the gripper is
//!   `c = Rᵀ (q − t)`.
//! * **Pose equation** (1)/(2): the vertex lies in the object face,
//!   `h = n · Rᵀ (q − t) − d`. It is the signed distance (times `|n|`) of the
//!   environment vertex to the object face, positive when the vertex is outside the
//!   object.
//!   * `∂h/∂q = R n`, `∂h/∂n = c`, `∂h/∂d = −1`.
//!   * Perturbation `(R exp([δθ]×), t + δt)`: `c(z) = exp(−[δθ]×) Rᵀ (q − t − δt)
//!     ≈ c − Rᵀ δt + c × δθ`, so `∂h/∂δt = −R n` and `∂h/∂δθ = n × c`.
//! * **Wrench base** (II-C): the environment vertex pushes the object face along the
//!   inward normal, i.e. the force on the object is `−n` (in `{g}`), applied at `c`:
//!   `G = [−n; c × (−n)] = [−n; n × c]`. Any point `c + λ n` on the line of action
//!   gives the same moment, so it does not matter that `c` is only on the face when
//!   `h = 0`.
//!   * `∂G/∂n = [−I; −[c]×]`, `∂G/∂q = [0; [n]× Rᵀ]`;
//!   * `∂G/∂δt = [0; −[n]× Rᵀ]`, `∂G/∂δθ = [0; [n]× [c]×]`.
//!   * With this sign, `R G_f · ∂h/∂δt = |n|² > 0`: a positive `φ` pushes the object
//!     in the direction that opens the contact (same as v-f).
//! * **Lift** (III-B): `x′ = [M; n; d]` with `M_ij = n_i q_j` (row-major, 9 entries).
//!   Writing `τ = Rᵀ t`:
//!   * `h = Σ_ij R_ji M_ij − τ · n − d`, linear in `x′` with `c(z) = 0`;
//!   * `G_f = −n` and `(n × c)_a = Σ_bk ε_abk (Σ_j R_jk M_bj − n_b τ_k)`: the wrench
//!     base is linear in `x′` too (the bilinear `n ⊗ q` is exactly `M`, and the `t`
//!     part is linear in `n`), so no further products are needed.
//!   * `q` is recovered from the lift as `Mᵀ n / |n|²`.
//! * **Contact point in `{w}`** (for the unilateral sign, eqs. 5–6): the object point
//!   facing the vertex, i.e. the projection of `c` on the object face, mapped to
//!   `{w}`: `q − (h / |n|²) R n`. Along the contact normal `−R n` its velocity is
//!   exactly `ḣ`, so approaching (`ḣ < 0`) gives `φ > 0`, as for v-f.

use super::vf::eps;
use super::ContactModel;
use crate::geometry::{skew, Pose};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// The face-vertex elementary contact.
pub struct FaceVertex;

fn split(x: &[f64]) -> (Vector3<f64>, Vector3<f64>, f64) {
    (
        Vector3::new(x[0], x[1], x[2]),
        Vector3::new(x[3], x[4], x[5]),
        x[6],
    )
}

impl ContactModel for FaceVertex {
    fn n_params(&self) -> usize {
        7
    }
    fn param_names(&self) -> &'static [&'static str] {
        &["qx", "qy", "qz", "a", "b", "c", "d"]
    }
    fn n_lift(&self) -> usize {
        13
    }

    /// Pose equation (2): `h = n · Rᵀ(q − t) − d`.
    fn pose_residual(&self, x: &[f64], pose: &Pose) -> f64 {
        let (q, n, d) = split(x);
        n.dot(&pose.inverse_transform(&q)) - d
    }

    fn pose_jac_x(&self, x: &[f64], pose: &Pose, out: &mut [f64]) {
        let (q, n, _) = split(x);
        let dq = pose.r * n;
        let dn = pose.inverse_transform(&q);
        out[..3].copy_from_slice(dq.as_slice());
        out[3..6].copy_from_slice(dn.as_slice());
        out[6] = -1.0;
    }

    fn pose_jac_z(&self, x: &[f64], pose: &Pose) -> Vector6<f64> {
        let (q, n, _) = split(x);
        let c = pose.inverse_transform(&q);
        let dt = -(pose.r * n);
        let dth = n.cross(&c);
        Vector6::new(dt[0], dt[1], dt[2], dth[0], dth[1], dth[2])
    }

    /// Wrench base (II-C, column of eq. 9): `G = [−n; n × Rᵀ(q − t)]`.
    fn wrench_base(&self, x: &[f64], pose: &Pose) -> Vector6<f64> {
        let (q, n, _) = split(x);
        let c = pose.inverse_transform(&q);
        let m = n.cross(&c);
        Vector6::new(-n[0], -n[1], -n[2], m[0], m[1], m[2])
    }

    fn wrench_base_jac_x(&self, x: &[f64], pose: &Pose, out: &mut [f64]) {
        let (q, n, _) = split(x);
        let rt = pose.r.transpose();
        let c = rt * (q - pose.t);
        let dm_dq: Matrix3<f64> = skew(&n) * rt;
        let dm_dn: Matrix3<f64> = -skew(&c);
        out.iter_mut().for_each(|v| *v = 0.0);
        for a in 0..3 {
            out[a * 7 + 3 + a] = -1.0;
            for j in 0..3 {
                out[(3 + a) * 7 + j] = dm_dq[(a, j)];
                out[(3 + a) * 7 + 3 + j] = dm_dn[(a, j)];
            }
        }
    }

    fn wrench_base_jac_z(&self, x: &[f64], pose: &Pose) -> Matrix6<f64> {
        let (q, n, _) = split(x);
        let rt = pose.r.transpose();
        let c = rt * (q - pose.t);
        let sn = skew(&n);
        let dm_dt: Matrix3<f64> = -(sn * rt);
        let dm_dth: Matrix3<f64> = sn * skew(&c);
        let mut j = Matrix6::zeros();
        j.fixed_view_mut::<3, 3>(3, 0).copy_from(&dm_dt);
        j.fixed_view_mut::<3, 3>(3, 3).copy_from(&dm_dth);
        j
    }

    /// Lift (III-B): `x′ = [n ⊗ q (row-major); n; d]`.
    fn lift(&self, x: &[f64], out: &mut [f64]) {
        let (q, n, d) = split(x);
        for i in 0..3 {
            for j in 0..3 {
                out[3 * i + j] = n[i] * q[j];
            }
            out[9 + i] = n[i];
        }
        out[12] = d;
    }

    fn lift_jac(&self, x: &[f64], out: &mut [f64]) {
        let (q, n, _) = split(x);
        out.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..3 {
            for j in 0..3 {
                let row = 3 * i + j;
                out[row * 7 + j] = n[i];
                out[row * 7 + 3 + i] = q[j];
            }
            out[(9 + i) * 7 + 3 + i] = 1.0;
        }
        out[12 * 7 + 6] = 1.0;
    }

    /// Pose equation (2) in the lift (eq. 15): `h = Σ_ij R_ji M_ij − (Rᵀt) · n − d`.
    fn pose_row(&self, pose: &Pose, row: &mut [f64]) -> f64 {
        let tau = pose.r.transpose() * pose.t;
        for i in 0..3 {
            for j in 0..3 {
                row[3 * i + j] = pose.r[(j, i)];
            }
            row[9 + i] = -tau[i];
        }
        row[12] = -1.0;
        0.0
    }

    /// The row `[Rᵀ; −Rᵀt; −1]` along `[δt; δθ]` (`R → R exp([δθ]×)`): `Rᵀ` moves by
    /// `−[δθ]× Rᵀ`, so `−Rᵀt` by `[δθ]× Rᵀ t − Rᵀ δt`.
    fn pose_row_dz(&self, pose: &Pose, dz: &Vector6<f64>, out: &mut [f64]) {
        let dth = Vector3::new(dz[3], dz[4], dz[5]);
        let dr = pose.r * skew(&dth);
        let dtau = dth.cross(&(pose.r.transpose() * pose.t))
            - pose.r.transpose() * Vector3::new(dz[0], dz[1], dz[2]);
        for i in 0..3 {
            for j in 0..3 {
                out[3 * i + j] = dr[(j, i)];
            }
            out[9 + i] = dtau[i];
        }
        out[12] = 0.0;
    }

    fn wrench_base_from_lift(&self, xl: &[f64], pose: &Pose) -> Vector6<f64> {
        let r = &pose.r;
        let tau = r.transpose() * pose.t;
        let mut g = Vector6::zeros();
        for a in 0..3 {
            g[a] = -xl[9 + a];
            let mut s = 0.0;
            for b in 0..3 {
                for k in 0..3 {
                    let e = eps(a, b, k);
                    if e != 0.0 {
                        let mut rq = 0.0;
                        for j in 0..3 {
                            rq += r[(j, k)] * xl[3 * b + j];
                        }
                        s += e * (rq - xl[9 + b] * tau[k]);
                    }
                }
            }
            g[3 + a] = s;
        }
        g
    }

    fn wrench_base_from_lift_jac(&self, _xl: &[f64], pose: &Pose, out: &mut [f64]) {
        let r = &pose.r;
        let tau = r.transpose() * pose.t;
        out.iter_mut().for_each(|v| *v = 0.0);
        for a in 0..3 {
            out[a * 13 + 9 + a] = -1.0;
            for b in 0..3 {
                for k in 0..3 {
                    let e = eps(a, b, k);
                    if e != 0.0 {
                        for j in 0..3 {
                            out[(3 + a) * 13 + 3 * b + j] += e * r[(j, k)];
                        }
                        out[(3 + a) * 13 + 9 + b] -= e * tau[k];
                    }
                }
            }
        }
    }

    /// The object point facing the environment vertex, in `{w}`: `q − (h/|n|²) R n`
    /// (just `q` for a zero normal).
    fn contact_point_world(&self, x: &[f64], pose: &Pose) -> Vector3<f64> {
        let (q, n, _) = split(x);
        let nn = n.norm_squared();
        if nn > 0.0 && nn.is_finite() {
            q - (self.pose_residual(x, pose) / nn) * (pose.r * n)
        } else {
            q
        }
    }
}
