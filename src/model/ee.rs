//! Edge-edge EC: object edge in `{g}` against an environment edge in `{w}`.
//!
//! Parameters `x = [pox, poy, poz, uox, uoy, uoz, qx, qy, qz, uex, uey, uez]`: the object
//! edge is the line `p_o + s u_o` in `{g}`, the environment edge the line `q + s u_e`
//! in `{w}`. Directions need not be unit.
//!
//! ## Derivation
//!
//! Seen from the gripper, the environment edge is the line `q_g + s v` with
//! `q_g = Rᵀ (q − t)` and `v = Rᵀ u_e`. Let `n_c = u_o × v` (the common normal of the
//! two lines, in `{g}`) and `w₀ = p_o − q_g`.
//!
//! * **Pose equation** (2): the two lines intersect,
//!   `h = (R p_o + t − q) · (R u_o × u_e) = w₀ · n_c`. It is the distance between the
//!   lines times `|n_c| = |u_o||u_e| sin θ`, signed positive when the object edge is on
//!   the `+n_c` side of the environment edge.
//!   * `∂h/∂p_o = n_c`, `∂h/∂u_o = v × w₀`, `∂h/∂q = −R n_c`, `∂h/∂u_e = R (w₀ × u_o)`.
//!   * Perturbation `(R exp([δθ]×), t + δt)`: `v ≈ v + [v]× δθ`,
//!     `q_g ≈ q_g − Rᵀ δt + [q_g]× δθ`, so `∂h/∂δt = R n_c` and
//!     `∂h/∂δθ = (w₀ × u_o) × v + q_g × n_c`.
//! * **Wrench base** (II-C): a unit force along the common normal
//!   `n̂ = n_c / |n_c|` (so that `φ` is the contact force in newtons), applied at the
//!   point of the object edge closest to the environment edge,
//!   `P = p_o + s u_o` with `s = ((q_g − p_o) × v) · n_c / |n_c|²` (the classical
//!   closest-point parameter of two lines): `G = [n̂; P × n̂]`. Its Jacobians follow by
//!   the chain rule through `(p_o, u_o, v, q_g)`; `G` is nonlinear in the lift, so
//!   [`ContactModel::wrench_base_from_lift`] evaluates it from the raw-parameter part of
//!   the lift, whose Jacobian is `∂G/∂x` in the first 12 columns and zero elsewhere.
//!   * Sign: `R n̂ · ∂h/∂δt = |n_c| > 0`, so a positive `φ` pushes the object in the
//!     direction that opens the contact, as for v-f and f-v.
//! * **Lift** (III-B): `x′ = [x (12); U (9); T₁ (27); T₂ (27)]` (75 entries) with
//!   `U_bk = u_o,b u_e,k`, `T₁_abk = p_o,a u_o,b u_e,k`, `T₂_ibk = q_i u_o,b u_e,k`
//!   (row-major, last index fastest). Using the invariance of the triple product under
//!   rotation, `h = p_o · (u_o × Rᵀ u_e) + (t − q) · (R u_o × u_e)`, i.e.
//!   `h = Σ C₁_abk T₁_abk + Σ C₀_bk U_bk + Σ C₂_ibk T₂_ibk` with
//!   `C₁_abk = Σ_c ε_abc R_kc`, `C₀_bk = Σ_ij ε_ijk t_i R_jb`,
//!   `C₂_ibk = −Σ_j ε_ijk R_jb`, and `c(z) = 0`: exactly linear.
//!
//! ## Parallel edges (degenerate case)
//!
//! When `|n_c| ≤ 10⁻⁹ |u_o| |v|` (the edges are parallel to within 10⁻⁹ rad, or a
//! direction is zero) the common normal and the closest point are undefined: a contact
//! between parallel edges is a line contact, which this EC cannot represent (model it
//! as two vertex contacts). Then the pose equation stays as written (it tends to 0 for
//! any position), the wrench base and its Jacobians are **zero** (the EC explains no
//! wrench), and the contact point is the foot of `q_g` on the object edge. Everything
//! returned is finite; nothing is NaN for finite input.

use super::vf::eps;
use super::ContactModel;
use crate::geometry::{skew, Pose};
use nalgebra::{Matrix3, Matrix6, RowVector3, SMatrix, Vector3, Vector6};

/// The edge-edge elementary contact.
pub struct EdgeEdge;

/// Edges whose directions make an angle with `sin θ` at most this are treated as
/// parallel (see the module docs).
pub const PARALLEL_SIN_TOL: f64 = 1e-9;

type Mat6x12 = SMatrix<f64, 6, 12>;

fn v3(x: &[f64], i: usize) -> Vector3<f64> {
    Vector3::new(x[i], x[i + 1], x[i + 2])
}

/// The geometry of the two edges seen from `{g}`.
struct Local {
    p: Vector3<f64>,
    u: Vector3<f64>,
    v: Vector3<f64>,
    qg: Vector3<f64>,
    nc: Vector3<f64>,
    /// `|n_c|²`.
    dd: f64,
    degenerate: bool,
}

impl Local {
    fn new(x: &[f64], pose: &Pose) -> Local {
        let p = v3(x, 0);
        let u = v3(x, 3);
        let q = v3(x, 6);
        let ue = v3(x, 9);
        let rt = pose.r.transpose();
        let v = rt * ue;
        let qg = rt * (q - pose.t);
        let nc = u.cross(&v);
        let dd = nc.norm_squared();
        let degenerate =
            dd <= PARALLEL_SIN_TOL * PARALLEL_SIN_TOL * u.norm_squared() * v.norm_squared();
        Local {
            p,
            u,
            v,
            qg,
            nc,
            dd,
            degenerate,
        }
    }

    /// Closest-point parameter `s` on the object edge (foot of `q_g` when degenerate).
    fn s(&self) -> f64 {
        let r = self.qg - self.p;
        if self.degenerate {
            let a = self.u.norm_squared();
            if a > 0.0 {
                r.dot(&self.u) / a
            } else {
                0.0
            }
        } else {
            r.cross(&self.v).dot(&self.nc) / self.dd
        }
    }

    /// `G` and `∂G/∂(p_o, u_o, v, q_g)` (6 × 12, blocks in that order).
    fn wrench(&self) -> (Vector6<f64>, Mat6x12) {
        let mut jy = Mat6x12::zeros();
        if self.degenerate {
            return (Vector6::zeros(), jy);
        }
        let (p, u, v, qg, nc, dd) = (self.p, self.u, self.v, self.qg, self.nc, self.dd);
        let norm = dd.sqrt();
        let nh = nc / norm;
        let r = qg - p;
        let k = r.cross(&v);
        let s = k.dot(&nc) / dd;
        let pc = p + s * u;
        let m = pc.cross(&nh);

        // d n_c / d(u, v)
        let dnc_du: Matrix3<f64> = -skew(&v);
        let dnc_dv: Matrix3<f64> = skew(&u);
        let pn: Matrix3<f64> = (Matrix3::identity() - nh * nh.transpose()) / norm;
        let dnh_du = pn * dnc_du;
        let dnh_dv = pn * dnc_dv;

        // d num, d D (rows)
        let vxn = v.cross(&nc).transpose();
        let dnum_dp: RowVector3<f64> = -vxn;
        let dnum_dqg: RowVector3<f64> = vxn;
        let dnum_du: RowVector3<f64> = k.transpose() * dnc_du;
        let dnum_dv: RowVector3<f64> = nc.transpose() * skew(&r) + k.transpose() * dnc_dv;
        let dd_du: RowVector3<f64> = 2.0 * nc.transpose() * dnc_du;
        let dd_dv: RowVector3<f64> = 2.0 * nc.transpose() * dnc_dv;
        let ds_dp = dnum_dp / dd;
        let ds_dqg = dnum_dqg / dd;
        let ds_du = (dnum_du - s * dd_du) / dd;
        let ds_dv = (dnum_dv - s * dd_dv) / dd;

        let dp_dp: Matrix3<f64> = Matrix3::identity() + u * ds_dp;
        let dp_du: Matrix3<f64> = Matrix3::identity() * s + u * ds_du;
        let dp_dv: Matrix3<f64> = u * ds_dv;
        let dp_dqg: Matrix3<f64> = u * ds_dqg;

        let snh = skew(&nh);
        let spc = skew(&pc);
        // m = P × n̂: dm = −[n̂]× dP + [P]× dn̂
        let dm_dp = -snh * dp_dp;
        let dm_du = -snh * dp_du + spc * dnh_du;
        let dm_dv = -snh * dp_dv + spc * dnh_dv;
        let dm_dqg = -snh * dp_dqg;

        jy.fixed_view_mut::<3, 3>(0, 3).copy_from(&dnh_du);
        jy.fixed_view_mut::<3, 3>(0, 6).copy_from(&dnh_dv);
        jy.fixed_view_mut::<3, 3>(3, 0).copy_from(&dm_dp);
        jy.fixed_view_mut::<3, 3>(3, 3).copy_from(&dm_du);
        jy.fixed_view_mut::<3, 3>(3, 6).copy_from(&dm_dv);
        jy.fixed_view_mut::<3, 3>(3, 9).copy_from(&dm_dqg);
        (Vector6::new(nh[0], nh[1], nh[2], m[0], m[1], m[2]), jy)
    }
}

impl ContactModel for EdgeEdge {
    fn n_params(&self) -> usize {
        12
    }
    fn param_names(&self) -> &'static [&'static str] {
        &[
            "pox", "poy", "poz", "uox", "uoy", "uoz", "qx", "qy", "qz", "uex", "uey", "uez",
        ]
    }
    fn n_lift(&self) -> usize {
        75
    }

    /// Pose equation (2): `h = (R p_o + t − q) · (R u_o × u_e)`.
    fn pose_residual(&self, x: &[f64], pose: &Pose) -> f64 {
        let p = v3(x, 0);
        let u = v3(x, 3);
        let q = v3(x, 6);
        let ue = v3(x, 9);
        (pose.transform(&p) - q).dot(&(pose.r * u).cross(&ue))
    }

    fn pose_jac_x(&self, x: &[f64], pose: &Pose, out: &mut [f64]) {
        let l = Local::new(x, pose);
        let w0 = l.p - l.qg;
        let du = l.v.cross(&w0);
        let dq = -(pose.r * l.nc);
        let due = pose.r * w0.cross(&l.u);
        out[..3].copy_from_slice(l.nc.as_slice());
        out[3..6].copy_from_slice(du.as_slice());
        out[6..9].copy_from_slice(dq.as_slice());
        out[9..12].copy_from_slice(due.as_slice());
    }

    fn pose_jac_z(&self, x: &[f64], pose: &Pose) -> Vector6<f64> {
        let l = Local::new(x, pose);
        let w0 = l.p - l.qg;
        let dt = pose.r * l.nc;
        let dth = w0.cross(&l.u).cross(&l.v) + l.qg.cross(&l.nc);
        Vector6::new(dt[0], dt[1], dt[2], dth[0], dth[1], dth[2])
    }

    /// Wrench base (II-C, column of eq. 9): `G = [n̂; P × n̂]`, unit force along the
    /// common normal at the closest point `P` of the object edge (zero when parallel).
    fn wrench_base(&self, x: &[f64], pose: &Pose) -> Vector6<f64> {
        Local::new(x, pose).wrench().0
    }

    fn wrench_base_jac_x(&self, x: &[f64], pose: &Pose, out: &mut [f64]) {
        let (_, jy) = Local::new(x, pose).wrench();
        let rt = pose.r.transpose();
        let mut jx = Mat6x12::zeros();
        jx.fixed_view_mut::<6, 3>(0, 0)
            .copy_from(&jy.fixed_view::<6, 3>(0, 0));
        jx.fixed_view_mut::<6, 3>(0, 3)
            .copy_from(&jy.fixed_view::<6, 3>(0, 3));
        jx.fixed_view_mut::<6, 3>(0, 6)
            .copy_from(&(jy.fixed_view::<6, 3>(0, 9) * rt));
        jx.fixed_view_mut::<6, 3>(0, 9)
            .copy_from(&(jy.fixed_view::<6, 3>(0, 6) * rt));
        for i in 0..6 {
            for j in 0..12 {
                out[i * 12 + j] = jx[(i, j)];
            }
        }
    }

    fn wrench_base_jac_z(&self, x: &[f64], pose: &Pose) -> Matrix6<f64> {
        let l = Local::new(x, pose);
        let (_, jy) = l.wrench();
        let rt = pose.r.transpose();
        let jv = jy.fixed_view::<6, 3>(0, 6);
        let jq = jy.fixed_view::<6, 3>(0, 9);
        let mut j = Matrix6::zeros();
        j.fixed_view_mut::<6, 3>(0, 0).copy_from(&(-(jq * rt)));
        j.fixed_view_mut::<6, 3>(0, 3)
            .copy_from(&(jv * skew(&l.v) + jq * skew(&l.qg)));
        j
    }

    /// Lift (III-B): `[x; u_o ⊗ u_e; p_o ⊗ u_o ⊗ u_e; q ⊗ u_o ⊗ u_e]`.
    fn lift(&self, x: &[f64], out: &mut [f64]) {
        out[..12].copy_from_slice(&x[..12]);
        let p = v3(x, 0);
        let u = v3(x, 3);
        let q = v3(x, 6);
        let ue = v3(x, 9);
        for b in 0..3 {
            for k in 0..3 {
                let ubk = u[b] * ue[k];
                out[12 + 3 * b + k] = ubk;
                for a in 0..3 {
                    out[21 + 9 * a + 3 * b + k] = p[a] * ubk;
                    out[48 + 9 * a + 3 * b + k] = q[a] * ubk;
                }
            }
        }
    }

    fn lift_jac(&self, x: &[f64], out: &mut [f64]) {
        let p = v3(x, 0);
        let u = v3(x, 3);
        let q = v3(x, 6);
        let ue = v3(x, 9);
        out.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..12 {
            out[i * 12 + i] = 1.0;
        }
        for b in 0..3 {
            for k in 0..3 {
                let row = 12 + 3 * b + k;
                out[row * 12 + 3 + b] += ue[k];
                out[row * 12 + 9 + k] += u[b];
                for a in 0..3 {
                    let row = 21 + 9 * a + 3 * b + k;
                    out[row * 12 + a] += u[b] * ue[k];
                    out[row * 12 + 3 + b] += p[a] * ue[k];
                    out[row * 12 + 9 + k] += p[a] * u[b];
                    let row = 48 + 9 * a + 3 * b + k;
                    out[row * 12 + 6 + a] += u[b] * ue[k];
                    out[row * 12 + 3 + b] += q[a] * ue[k];
                    out[row * 12 + 9 + k] += q[a] * u[b];
                }
            }
        }
    }

    /// Pose equation (2) in the lift (eq. 15), with the coefficients `C₀, C₁, C₂` of the
    /// module docs; `c(z) = 0`.
    fn pose_row(&self, pose: &Pose, row: &mut [f64]) -> f64 {
        let r = &pose.r;
        let t = &pose.t;
        row[..75].iter_mut().for_each(|v| *v = 0.0);
        for a in 0..3 {
            for b in 0..3 {
                for k in 0..3 {
                    let mut c1 = 0.0;
                    let mut c2 = 0.0;
                    let mut c0 = 0.0;
                    for c in 0..3 {
                        c1 += eps(a, b, c) * r[(k, c)];
                        // here `a` plays the role of i, `c` of j
                        c2 -= eps(a, c, k) * r[(c, b)];
                        c0 += eps(a, c, k) * t[a] * r[(c, b)];
                    }
                    row[21 + 9 * a + 3 * b + k] = c1;
                    row[48 + 9 * a + 3 * b + k] = c2;
                    row[12 + 3 * b + k] += c0;
                }
            }
        }
        0.0
    }

    fn wrench_base_from_lift(&self, xl: &[f64], pose: &Pose) -> Vector6<f64> {
        self.wrench_base(&xl[..12], pose)
    }

    fn wrench_base_from_lift_jac(&self, xl: &[f64], pose: &Pose, out: &mut [f64]) {
        let mut jx = [0.0; 72];
        self.wrench_base_jac_x(&xl[..12], pose, &mut jx);
        out.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..6 {
            out[i * 75..i * 75 + 12].copy_from_slice(&jx[i * 12..i * 12 + 12]);
        }
    }

    /// The point of the object edge closest to the environment edge, in `{w}` (the foot
    /// of `q` on the object edge when the edges are parallel).
    fn contact_point_world(&self, x: &[f64], pose: &Pose) -> Vector3<f64> {
        let l = Local::new(x, pose);
        pose.transform(&(l.p + l.s() * l.u))
    }
}
