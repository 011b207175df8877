//! Poses, planes and small-rotation helpers (section II-A).
//!
//! See the crate docs for the frame, unit and noise conventions.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3, Vector6};

/// A gripper pose: `x_w = r * x_g + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation from `{g}` to `{w}`.
    pub r: Matrix3<f64>,
    /// Position of the gripper origin in `{w}` (m).
    pub t: Vector3<f64>,
}

impl Pose {
    /// The identity pose.
    pub fn identity() -> Self {
        Pose {
            r: Matrix3::identity(),
            t: Vector3::zeros(),
        }
    }

    /// Pose from a unit quaternion and a translation.
    pub fn from_quaternion(q: &UnitQuaternion<f64>, t: Vector3<f64>) -> Self {
        Pose {
            r: *q.to_rotation_matrix().matrix(),
            t,
        }
    }

    /// Pose from w-first quaternion components (normalised here) and a translation.
    pub fn from_wxyz(qw: f64, qx: f64, qy: f64, qz: f64, t: Vector3<f64>) -> Self {
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz));
        Self::from_quaternion(&q, t)
    }

    /// The rotation as a unit quaternion.
    pub fn quaternion(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.r))
    }

    /// The quaternion as `[qw, qx, qy, qz]`, with `qw >= 0`.
    pub fn wxyz(&self) -> [f64; 4] {
        let q = self.quaternion();
        let (w, i, j, k) = (q.w, q.i, q.j, q.k);
        if w < 0.0 {
            [-w, -i, -j, -k]
        } else {
            [w, i, j, k]
        }
    }

    /// Map a point from `{g}` to `{w}`.
    pub fn transform(&self, x_g: &Vector3<f64>) -> Vector3<f64> {
        self.r * x_g + self.t
    }

    /// Map a point from `{w}` to `{g}`.
    pub fn inverse_transform(&self, x_w: &Vector3<f64>) -> Vector3<f64> {
        self.r.transpose() * (x_w - self.t)
    }

    /// Apply a pose perturbation `[δt; δθ]` as in the crate's noise convention:
    /// `(R exp([δθ]×), t + δt)`.
    pub fn perturbed(&self, d: &Vector6<f64>) -> Pose {
        let dt = Vector3::new(d[0], d[1], d[2]);
        let dth = Vector3::new(d[3], d[4], d[5]);
        Pose {
            r: self.r * exp_so3(&dth),
            t: self.t + dt,
        }
    }
}

/// A unit vector perpendicular to the unit vector `n` (the component of `e_x`, or of
/// `e_y` when `n` is close to `e_x`, orthogonal to `n`).
pub fn any_perp(n: &Vector3<f64>) -> Vector3<f64> {
    let a = if n[0].abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    (a - n * n.dot(&a)).normalize()
}

/// The skew-symmetric matrix `[v]×` with `[v]× u = v × u`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)
}

/// Rotation matrix `exp([θ]×)` (Rodrigues).
pub fn exp_so3(theta: &Vector3<f64>) -> Matrix3<f64> {
    *Rotation3::from_scaled_axis(*theta).matrix()
}

/// Rotation vector `θ` with `exp([θ]×) = r`.
///
/// Goes through the quaternion, so a rotation by π (where `Rotation3::scaled_axis`
/// returns zero) gets its axis back.
pub fn log_so3(r: &Matrix3<f64>) -> Vector3<f64> {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let q = if q.w < 0.0 {
        UnitQuaternion::new_unchecked(-q.into_inner())
    } else {
        q
    };
    let v = q.imag();
    let s = v.norm();
    if s < 1e-300 {
        return Vector3::zeros();
    }
    v * (2.0 * s.atan2(q.w) / s)
}

/// A plane `n · x = d`, in the frame its owner lives in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// Normal (unit for an estimate or ground truth), pointing into free space.
    pub n: Vector3<f64>,
    /// Offset (m).
    pub d: f64,
}

impl Plane {
    /// A plane from non-minimal parameters `(a, b, c, d)`, normalised so that `|n| = 1`.
    pub fn from_abcd(abcd: [f64; 4]) -> Self {
        let n = Vector3::new(abcd[0], abcd[1], abcd[2]);
        let s = n.norm();
        Plane {
            n: n / s,
            d: abcd[3] / s,
        }
    }

    /// `[a, b, c, d]`.
    pub fn abcd(&self) -> [f64; 4] {
        [self.n[0], self.n[1], self.n[2], self.d]
    }

    /// Signed distance of a point to the plane (positive on the free-space side).
    pub fn signed_distance(&self, x: &Vector3<f64>) -> f64 {
        self.n.dot(x) - self.d
    }
}

/// One sample of a demonstration: time, measured gripper pose and measured wrench.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Time (s).
    pub t: f64,
    /// Measured gripper pose.
    pub pose: Pose,
    /// Measured wrench `[f; m]` exerted by the environment on the object, in `{g}`,
    /// about the gripper origin (N, N·m).
    pub wrench: Vector6<f64>,
}
