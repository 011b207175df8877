//! Edge-edge EC: object edge in {g} against an environment edge in {w}.
//!
//! (Being implemented: see issue 2.)

use super::ContactModel;
use crate::geometry::Pose;
use nalgebra::{Matrix6, Vector3, Vector6};

/// The EdgeEdge elementary contact.
pub struct EdgeEdge;

impl ContactModel for EdgeEdge {
    fn n_params(&self) -> usize {
        unimplemented!()
    }
    fn param_names(&self) -> &'static [&'static str] {
        unimplemented!()
    }
    fn n_lift(&self) -> usize {
        unimplemented!()
    }
    fn pose_residual(&self, _x: &[f64], _pose: &Pose) -> f64 {
        unimplemented!()
    }
    fn pose_jac_x(&self, _x: &[f64], _pose: &Pose, _out: &mut [f64]) {
        unimplemented!()
    }
    fn pose_jac_z(&self, _x: &[f64], _pose: &Pose) -> Vector6<f64> {
        unimplemented!()
    }
    fn wrench_base(&self, _x: &[f64], _pose: &Pose) -> Vector6<f64> {
        unimplemented!()
    }
    fn wrench_base_jac_x(&self, _x: &[f64], _pose: &Pose, _out: &mut [f64]) {
        unimplemented!()
    }
    fn wrench_base_jac_z(&self, _x: &[f64], _pose: &Pose) -> Matrix6<f64> {
        unimplemented!()
    }
    fn lift(&self, _x: &[f64], _out: &mut [f64]) {
        unimplemented!()
    }
    fn lift_jac(&self, _x: &[f64], _out: &mut [f64]) {
        unimplemented!()
    }
    fn pose_row(&self, _pose: &Pose, _row: &mut [f64]) -> f64 {
        unimplemented!()
    }
    fn wrench_base_from_lift(&self, _xl: &[f64], _pose: &Pose) -> Vector6<f64> {
        unimplemented!()
    }
    fn wrench_base_from_lift_jac(&self, _xl: &[f64], _pose: &Pose, _out: &mut [f64]) {
        unimplemented!()
    }
    fn contact_point_world(&self, _x: &[f64], _pose: &Pose) -> Vector3<f64> {
        unimplemented!()
    }
}
