//! Rigid-body kinematics of the simulator: pivot perturbations, the contact residuals of
//! the pose equation (2), and the Gauss–Newton projection of a pose onto a contact
//! manifold.

use crate::geometry::{exp_so3, Plane, Pose};
use nalgebra::{DMatrix, DVector, Matrix6, Vector3, Vector6};

/// One vertex-face contact by index: object vertex `v` on environment face `f`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Link {
    pub v: usize,
    pub f: usize,
}

/// Object vertices (in `{g}`) and environment faces (in `{w}`, unit normals).
#[derive(Clone, Debug)]
pub(crate) struct Geometry {
    pub vertices: Vec<Vector3<f64>>,
    pub faces: Vec<Plane>,
    /// Length scale of the object (m): weights translations against rotations.
    pub scale: f64,
}

/// Rotation vector of `r`, robust up to and including a rotation by π (where
/// `geometry::log_so3`, built on `Rotation3::scaled_axis`, returns zero).
pub(crate) fn log_rot(r: &nalgebra::Matrix3<f64>) -> Vector3<f64> {
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(*r),
    );
    let (w, v) = (q.w, q.imag());
    let (w, v) = if w < 0.0 { (-w, -v) } else { (w, v) };
    let s = v.norm();
    if s < 1e-300 {
        return Vector3::zeros();
    }
    v * (2.0 * s.atan2(w) / s)
}

/// `P ⊕ ξ` with `ξ = [δ; ω]` in `{w}`: rotate the object by `Exp(ω)` about the world
/// point `c`, then translate it by `δ`.
pub(crate) fn oplus(p: &Pose, c: &Vector3<f64>, xi: &Vector6<f64>) -> Pose {
    let d = Vector3::new(xi[0], xi[1], xi[2]);
    let w = Vector3::new(xi[3], xi[4], xi[5]);
    let e = exp_so3(&w);
    Pose {
        r: e * p.r,
        t: e * (p.t - c) + c + d,
    }
}

/// The inverse of [`oplus`]: the `ξ` with `b ⊕ ξ = p` (pivot `c`).
pub(crate) fn ominus(b: &Pose, p: &Pose, c: &Vector3<f64>) -> Vector6<f64> {
    let w = log_rot(&(p.r * b.r.transpose()));
    let e = exp_so3(&w);
    let d = p.t - c - e * (b.t - c);
    Vector6::new(d[0], d[1], d[2], w[0], w[1], w[2])
}

impl Geometry {
    /// Signed distance of vertex `v` to face `f` at pose `p` (eq. 2 residual).
    pub fn distance(&self, p: &Pose, v: usize, f: usize) -> f64 {
        self.faces[f].signed_distance(&p.transform(&self.vertices[v]))
    }

    /// Centroid (in `{w}`) of the contact vertices, or of all vertices without contacts.
    pub fn pivot(&self, p: &Pose, links: &[Link]) -> Vector3<f64> {
        let mut c = Vector3::zeros();
        if links.is_empty() {
            for v in &self.vertices {
                c += p.transform(v);
            }
            return c / self.vertices.len().max(1) as f64;
        }
        for l in links {
            c += p.transform(&self.vertices[l.v]);
        }
        c / links.len() as f64
    }

    /// Jacobian of the contact residuals with respect to `ξ` at `ξ = 0` (pivot `c`):
    /// row `[nᵀ, ((x − c) × n)ᵀ]` per contact, scaled to the weighted coordinates
    /// `y = [δ / scale; ω]`.
    fn weighted_jacobian(&self, p: &Pose, links: &[Link], c: &Vector3<f64>) -> DMatrix<f64> {
        let mut j = DMatrix::zeros(links.len(), 6);
        for (i, l) in links.iter().enumerate() {
            let n = self.faces[l.f].n;
            let x = p.transform(&self.vertices[l.v]);
            let m = (x - c).cross(&n);
            for k in 0..3 {
                j[(i, k)] = n[k] * self.scale;
                j[(i, 3 + k)] = m[k];
            }
        }
        j
    }

    /// Largest absolute contact residual.
    pub fn max_residual(&self, p: &Pose, links: &[Link]) -> f64 {
        links
            .iter()
            .map(|l| self.distance(p, l.v, l.f).abs())
            .fold(0.0, f64::max)
    }

    /// Project `p` onto the manifold where every link holds, by Gauss–Newton with
    /// minimum-norm steps in the weighted pose coordinates. Returns the projected pose
    /// or the residual reached.
    pub fn project(&self, p: &Pose, links: &[Link]) -> Result<Pose, f64> {
        let mut p = *p;
        if links.is_empty() {
            return Ok(p);
        }
        for _ in 0..40 {
            let r = DVector::from_iterator(
                links.len(),
                links.iter().map(|l| self.distance(&p, l.v, l.f)),
            );
            if r.amax() < 1e-14 {
                return Ok(p);
            }
            let c = self.pivot(&p, links);
            let a = self.weighted_jacobian(&p, links, &c);
            let pinv = a
                .svd(true, true)
                .pseudo_inverse(1e-10)
                .map_err(|_| r.amax())?;
            let y = -(pinv * r);
            let xi = Vector6::new(
                y[0] * self.scale,
                y[1] * self.scale,
                y[2] * self.scale,
                y[3],
                y[4],
                y[5],
            );
            p = oplus(&p, &c, &xi);
        }
        let res = self.max_residual(&p, links);
        if res < 1e-12 {
            Ok(p)
        } else {
            Err(res)
        }
    }

    /// Projector onto the tangent space of the contact manifold at `p`, acting on
    /// `ξ = [δ; ω]` with pivot `c` (orthogonal in the weighted coordinates).
    pub fn tangent_projector(&self, p: &Pose, links: &[Link], c: &Vector3<f64>) -> Matrix6<f64> {
        if links.is_empty() {
            return Matrix6::identity();
        }
        let a = self.weighted_jacobian(p, links, c);
        let pinv = match a.clone().svd(true, true).pseudo_inverse(1e-10) {
            Ok(m) => m,
            Err(_) => return Matrix6::identity(),
        };
        let py = DMatrix::<f64>::identity(6, 6) - pinv * a;
        let mut w = Matrix6::identity();
        let mut wi = Matrix6::identity();
        for k in 0..3 {
            w[(k, k)] = 1.0 / self.scale;
            wi[(k, k)] = self.scale;
        }
        let mut out = Matrix6::zeros();
        for i in 0..6 {
            for j in 0..6 {
                out[(i, j)] = py[(i, j)];
            }
        }
        wi * out * w
    }
}
