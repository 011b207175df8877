//! Elementary contact (EC) models: measurement equations `h(x, z) = 0` (II-B … II-E).
//!
//! Every EC kind implements [`ContactModel`]:
//!
//! * the **pose equation** (2) with its Jacobians in the EC's parameters `x` and in the
//!   pose perturbation `z = [δt; δθ]` (see the crate's noise convention);
//! * the **wrench base** `G(x, R)`, one column (6-vector) per EC, so that a CF's
//!   wrench equation (3)/(9) is `w − Σ φ_i G_i = 0`;
//! * the **lift** `x′ = g(x)` used by the NMSKF (III-B, eqs. 15–18): a non-minimal
//!   state in which the pose equation is *linear*, `h = H(z) x′ + c(z)`, and from which
//!   the wrench base can be evaluated.
//!
//! A contact formation (CF) is `s` ECs in parallel (eqs. 8–10): the state is the
//! concatenation of the ECs' parameter blocks plus the wrench coordinates `φ`.

use crate::geometry::Pose;
use nalgebra::{DMatrix, Matrix6, Vector6};

pub mod ee;
pub mod fv;
pub mod init;
pub mod vf;

/// The three elementary contact kinds of the paper (Fig. 2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum EcKind {
    /// Object vertex (in `{g}`) on an environment face (in `{w}`).
    VertexFace,
    /// Environment vertex (in `{w}`) on an object face (in `{g}`).
    FaceVertex,
    /// Object edge (in `{g}`) against an environment edge (in `{w}`).
    EdgeEdge,
}

impl EcKind {
    /// All kinds, in a fixed order.
    pub const ALL: [EcKind; 3] = [EcKind::VertexFace, EcKind::FaceVertex, EcKind::EdgeEdge];

    /// The short name used in files and reports: `v-f`, `f-v`, `e-e`.
    pub fn name(self) -> &'static str {
        match self {
            EcKind::VertexFace => "v-f",
            EcKind::FaceVertex => "f-v",
            EcKind::EdgeEdge => "e-e",
        }
    }

    /// Parse a short name (`v-f`, `f-v`, `e-e`).
    pub fn from_name(s: &str) -> Option<EcKind> {
        EcKind::ALL.into_iter().find(|k| k.name() == s)
    }

    /// The model implementing this kind.
    pub fn model(self) -> &'static dyn ContactModel {
        match self {
            EcKind::VertexFace => &vf::VertexFace,
            EcKind::FaceVertex => &fv::FaceVertex,
            EcKind::EdgeEdge => &ee::EdgeEdge,
        }
    }
}

/// Interface of one elementary contact kind. All slices are the EC's own parameter
/// block `x` (length [`ContactModel::n_params`]) or its lift `x′` (length
/// [`ContactModel::n_lift`]). Jacobian outputs are dense, row-major by equation.
pub trait ContactModel: Sync {
    /// Number of primitive (non-minimal) geometric parameters, e.g. 7 for v-f.
    fn n_params(&self) -> usize;
    /// Names of the parameters, e.g. `["px", "py", "pz", "a", "b", "c", "d"]`.
    fn param_names(&self) -> &'static [&'static str];
    /// Dimension of the lifted NMSKF state `x′ = g(x)`.
    fn n_lift(&self) -> usize;

    /// Pose equation (2): the scalar residual `h(x, z)`; zero when the contact holds.
    fn pose_residual(&self, x: &[f64], pose: &Pose) -> f64;
    /// `∂h/∂x`, written into `out` (length `n_params`).
    fn pose_jac_x(&self, x: &[f64], pose: &Pose, out: &mut [f64]);
    /// `∂h/∂z` with `z = [δt; δθ]`.
    fn pose_jac_z(&self, x: &[f64], pose: &Pose) -> Vector6<f64>;

    /// Wrench base `G` (one column of eq. 9) for a unit wrench coordinate `φ = 1`,
    /// in `{g}` about the gripper origin.
    fn wrench_base(&self, x: &[f64], pose: &Pose) -> Vector6<f64>;
    /// `∂G/∂x` (6 × n_params, row-major into `out`).
    fn wrench_base_jac_x(&self, x: &[f64], pose: &Pose, out: &mut [f64]);
    /// `∂G/∂z` with `z = [δt; δθ]` (6 × 6).
    fn wrench_base_jac_z(&self, x: &[f64], pose: &Pose) -> Matrix6<f64>;

    /// The lift `x′ = g(x)` (length `n_lift`).
    fn lift(&self, x: &[f64], out: &mut [f64]);
    /// `∂g/∂x` (n_lift × n_params, row-major into `out`).
    fn lift_jac(&self, x: &[f64], out: &mut [f64]);
    /// The pose equation as a linear function of the lift: writes `H(z)` into `row`
    /// and returns `c(z)` so that `h(x, z) = H(z) · g(x) + c(z)` exactly.
    fn pose_row(&self, pose: &Pose, row: &mut [f64]) -> f64;
    /// The derivative of [`ContactModel::pose_row`]'s row `H(z)` along the pose
    /// perturbation `dz = [δt; δθ]` (as in [`Pose::perturbed`]), into `out` (length
    /// `n_lift`). The default takes central differences with the step `10⁻³ dz`; a
    /// model whose row is affine in `(R, t)` gives it exactly.
    fn pose_row_dz(&self, pose: &Pose, dz: &nalgebra::Vector6<f64>, out: &mut [f64]) {
        let nl = self.n_lift();
        let h = 1e-3;
        // `out` holds the row one side, `dn` the other (on the stack for the kinds here).
        let mut stack = [0.0; 96];
        let mut heap = Vec::new();
        let dn = if nl <= stack.len() {
            &mut stack[..nl]
        } else {
            heap.resize(nl, 0.0);
            &mut heap[..]
        };
        self.pose_row(&pose.perturbed(&(dz * h)), out);
        self.pose_row(&pose.perturbed(&(dz * -h)), dn);
        for (o, d) in out.iter_mut().zip(dn.iter()) {
            *o = (*o - d) / (2.0 * h);
        }
    }
    /// The wrench base evaluated from a lifted state `x′`.
    fn wrench_base_from_lift(&self, xl: &[f64], pose: &Pose) -> Vector6<f64>;
    /// `∂G/∂x′` (6 × n_lift, row-major into `out`).
    fn wrench_base_from_lift_jac(&self, xl: &[f64], pose: &Pose, out: &mut [f64]);

    /// Contact normal of this EC in `{w}` (the direction of the contact force on the
    /// object, rotated to `{w}`), used for the unilateral sign (eqs. 5–6).
    fn normal_world(&self, x: &[f64], pose: &Pose) -> nalgebra::Vector3<f64> {
        pose.r * self.wrench_base(x, pose).fixed_rows::<3>(0)
    }
    /// Contact point in `{w}`, used to measure its approach velocity (eqs. 5–6).
    fn contact_point_world(&self, x: &[f64], pose: &Pose) -> nalgebra::Vector3<f64>;
}

/// Sign rule of the unilateral constraint (eqs. 5–6): given the contact normal `n`
/// and the approach velocity `v` of the contact point before contact (both in `{w}`),
/// the expected sign of `φ`: `+1` if `n · v < 0` (approaching along `−n`), else `−1`.
pub fn unilateral_sign(n: &nalgebra::Vector3<f64>, v: &nalgebra::Vector3<f64>) -> f64 {
    if n.dot(v) < 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// Unilateral constraint (7): `h_φ = Σ_i (sign(φ_i) φ_i − s_i φ_i)` where `s_i` is
/// the expected sign of `φ_i` from [`unilateral_sign`]. Zero iff every `φ_i` has its
/// expected sign (or is zero); otherwise `2 Σ |φ_i|` over the violating contacts.
///
/// The paper writes the sign term as `+ sign(n_i · v_i) φ_i`; with
/// `s_i = −sign(n_i · v_i)` the two forms are the same.
pub fn unilateral_residual(phi: &[f64], expected_sign: &[f64]) -> f64 {
    phi.iter()
        .zip(expected_sign)
        .map(|(p, s)| p.abs() - s * p)
        .sum()
}

/// Helper: a dense row-major `rows × cols` buffer as a nalgebra matrix.
pub fn to_matrix(rows: usize, cols: usize, data: &[f64]) -> DMatrix<f64> {
    DMatrix::from_row_slice(rows, cols, data)
}
