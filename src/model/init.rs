//! Initial estimates of a new contact from the wrench it adds (used as the prior mean
//! and first linearisation point of a new EC; V-A leaves the mean open).
//!
//! For a v-f contact the unexplained wrench `r = [f; m]` is a pure force along the face
//! normal (rotated to `{g}`) through the vertex: `n ∝ R f` (the force on the object
//! points out of the environment, so `n = R f / |f|`), and the vertex lies on the line
//! of action `p = (f × m)/|f|² + s f`; the point of that line closest to the gripper
//! origin is taken. The face offset follows from the pose: `d = n · (R p + t)`.

use crate::geometry::Pose;
use nalgebra::{Vector3, Vector6};

/// Initial `[px, py, pz, a, b, c, d]` of a v-f contact from its wrench, or `None` when
/// the force is too small (below `min_force`, N) to define a direction.
pub fn vertex_face_from_wrench(r: &Vector6<f64>, pose: &Pose, min_force: f64) -> Option<[f64; 7]> {
    let f = Vector3::new(r[0], r[1], r[2]);
    let m = Vector3::new(r[3], r[4], r[5]);
    let fn2 = f.norm_squared();
    if !(fn2.is_finite() && fn2.sqrt() > min_force) {
        return None;
    }
    let n = (pose.r * f) / fn2.sqrt();
    let p = f.cross(&m) / fn2;
    let d = n.dot(&pose.transform(&p));
    Some([p[0], p[1], p[2], n[0], n[1], n[2], d])
}
