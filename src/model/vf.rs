//! Vertex-face EC: object vertex `p` in `{g}`, environment face `(a, b, c, d)` in `{w}`.
//!
//! Parameters `x = [px, py, pz, a, b, c, d]`, `n = (a, b, c)`.
//!
//! * Pose equation (1)/(2): `h = n · (R p + t) − d`.
//! * Wrench base (II-C): `G = [Rᵀ n; p × Rᵀ n]`, the unit force along the face normal
//!   applied at the vertex, in `{g}` about the gripper origin.
//! * Lift (III-B): `x′ = [N; n; d]` with `N_ij = n_i p_j` (row-major, 9 entries), in
//!   which `h = Σ_ij R_ij N_ij + t · n − d` is linear, and `G` is linear too:
//!   `(Rᵀn)_a = Σ_i R_ia n_i`, `(p × Rᵀn)_a = Σ ε_abc R_ic N_ib`.

use super::ContactModel;
use crate::geometry::{skew, Pose};
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// The vertex-face elementary contact.
pub struct VertexFace;

fn split(x: &[f64]) -> (Vector3<f64>, Vector3<f64>, f64) {
    (
        Vector3::new(x[0], x[1], x[2]),
        Vector3::new(x[3], x[4], x[5]),
        x[6],
    )
}

/// Levi-Civita symbol.
pub(crate) fn eps(a: usize, b: usize, c: usize) -> f64 {
    match (a, b, c) {
        (0, 1, 2) | (1, 2, 0) | (2, 0, 1) => 1.0,
        (0, 2, 1) | (2, 1, 0) | (1, 0, 2) => -1.0,
        _ => 0.0,
    }
}

impl ContactModel for VertexFace {
    fn n_params(&self) -> usize {
        7
    }
    fn param_names(&self) -> &'static [&'static str] {
        &["px", "py", "pz", "a", "b", "c", "d"]
    }
    fn n_lift(&self) -> usize {
        13
    }

    fn pose_residual(&self, x: &[f64], pose: &Pose) -> f64 {
        let (p, n, d) = split(x);
        n.dot(&pose.transform(&p)) - d
    }

    fn pose_jac_x(&self, x: &[f64], pose: &Pose, out: &mut [f64]) {
        let (p, n, _) = split(x);
        let dp = pose.r.transpose() * n;
        let dn = pose.transform(&p);
        out[..3].copy_from_slice(dp.as_slice());
        out[3..6].copy_from_slice(dn.as_slice());
        out[6] = -1.0;
    }

    fn pose_jac_z(&self, x: &[f64], pose: &Pose) -> Vector6<f64> {
        let (p, n, _) = split(x);
        let u = pose.r.transpose() * n;
        let dth = p.cross(&u);
        Vector6::new(n[0], n[1], n[2], dth[0], dth[1], dth[2])
    }

    fn wrench_base(&self, x: &[f64], pose: &Pose) -> Vector6<f64> {
        let (p, n, _) = split(x);
        let u = pose.r.transpose() * n;
        let m = p.cross(&u);
        Vector6::new(u[0], u[1], u[2], m[0], m[1], m[2])
    }

    fn wrench_base_jac_x(&self, x: &[f64], pose: &Pose, out: &mut [f64]) {
        let (p, n, _) = split(x);
        let rt = pose.r.transpose();
        let u = rt * n;
        let dm_dp: Matrix3<f64> = -skew(&u);
        let dm_dn: Matrix3<f64> = skew(&p) * rt;
        out.iter_mut().for_each(|v| *v = 0.0);
        for a in 0..3 {
            for j in 0..3 {
                out[a * 7 + 3 + j] = rt[(a, j)];
                out[(3 + a) * 7 + j] = dm_dp[(a, j)];
                out[(3 + a) * 7 + 3 + j] = dm_dn[(a, j)];
            }
        }
    }

    fn wrench_base_jac_z(&self, x: &[f64], pose: &Pose) -> Matrix6<f64> {
        let (p, n, _) = split(x);
        let u = pose.r.transpose() * n;
        let du: Matrix3<f64> = skew(&u);
        let dm: Matrix3<f64> = skew(&p) * du;
        let mut j = Matrix6::zeros();
        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&du);
        j.fixed_view_mut::<3, 3>(3, 3).copy_from(&dm);
        j
    }

    fn lift(&self, x: &[f64], out: &mut [f64]) {
        let (p, n, d) = split(x);
        for i in 0..3 {
            for j in 0..3 {
                out[3 * i + j] = n[i] * p[j];
            }
            out[9 + i] = n[i];
        }
        out[12] = d;
    }

    fn lift_jac(&self, x: &[f64], out: &mut [f64]) {
        let (p, n, _) = split(x);
        out.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..3 {
            for j in 0..3 {
                let row = 3 * i + j;
                out[row * 7 + j] = n[i];
                out[row * 7 + 3 + i] = p[j];
            }
            out[(9 + i) * 7 + 3 + i] = 1.0;
        }
        out[12 * 7 + 6] = 1.0;
    }

    fn pose_row(&self, pose: &Pose, row: &mut [f64]) -> f64 {
        for i in 0..3 {
            for j in 0..3 {
                row[3 * i + j] = pose.r[(i, j)];
            }
            row[9 + i] = pose.t[i];
        }
        row[12] = -1.0;
        0.0
    }

    /// The row `[R; t; −1]` is linear in `(R, t)`: along `[δt; δθ]` it moves by
    /// `[R [δθ]×; δt; 0]`.
    fn pose_row_dz(&self, pose: &Pose, dz: &Vector6<f64>, out: &mut [f64]) {
        let dr = pose.r * skew(&Vector3::new(dz[3], dz[4], dz[5]));
        for i in 0..3 {
            for j in 0..3 {
                out[3 * i + j] = dr[(i, j)];
            }
            out[9 + i] = dz[i];
        }
        out[12] = 0.0;
    }

    fn wrench_base_from_lift(&self, xl: &[f64], pose: &Pose) -> Vector6<f64> {
        let mut g = Vector6::zeros();
        let r = &pose.r;
        for a in 0..3 {
            g[a] = (0..3).map(|i| r[(i, a)] * xl[9 + i]).sum();
        }
        for a in 0..3 {
            let mut s = 0.0;
            for b in 0..3 {
                for c in 0..3 {
                    let e = eps(a, b, c);
                    if e != 0.0 {
                        for i in 0..3 {
                            s += e * r[(i, c)] * xl[3 * i + b];
                        }
                    }
                }
            }
            g[3 + a] = s;
        }
        g
    }

    fn wrench_base_from_lift_jac(&self, _xl: &[f64], pose: &Pose, out: &mut [f64]) {
        let r = &pose.r;
        out.iter_mut().for_each(|v| *v = 0.0);
        for a in 0..3 {
            for i in 0..3 {
                out[a * 13 + 9 + i] = r[(i, a)];
            }
            for b in 0..3 {
                for c in 0..3 {
                    let e = eps(a, b, c);
                    if e != 0.0 {
                        for i in 0..3 {
                            out[(3 + a) * 13 + 3 * i + b] += e * r[(i, c)];
                        }
                    }
                }
            }
        }
    }

    fn contact_point_world(&self, x: &[f64], pose: &Pose) -> Vector3<f64> {
        let (p, _, _) = split(x);
        pose.transform(&p)
    }
}
