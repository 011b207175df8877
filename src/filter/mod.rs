//! Estimation (section III and IV-A): the implicit Kalman update, the non-minimal state
//! Kalman filter (NMSKF, eqs. 15–18), the IEKF projection onto a (possibly reduced)
//! minimal model (eqs. 19–22), consistency tests (SNIS eq. 23, transients eq. 24) and
//! the Laplace evidence (eqs. 25–29).

/// A reduced model (II-F) as a set of equality constraints `c(x) = 0` over the IEKF
/// state `x` of a contact formation.
///
/// The IEKF state of a CF with `s` ECs is the concatenation of the ECs' primitive
/// parameter blocks in CF order (v-f: `[px, py, pz, a, b, c, d]`, see
/// [`crate::model`]). Implementations must not allocate per call.
pub trait Constraints: Send + Sync {
    /// Number of scalar residuals.
    fn len(&self) -> usize;
    /// True when there are no residuals.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Evaluate `c(x)` into `res` (length [`Constraints::len`]) and `∂c/∂x` into `jac`
    /// (row-major, `len × x.len()`).
    fn eval(&self, x: &[f64], res: &mut [f64], jac: &mut [f64]);
}
