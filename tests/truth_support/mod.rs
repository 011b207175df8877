//! Shared by the tests that run the NMSKF over the simulator's true segmentation.

use polyfeat::filter::iekf::{project, CfLift, Information, Normalisation, ProjectionConfig};
use polyfeat::filter::nmskf::Nmskf;

/// Re-linearise every block's noise Jacobians at the projection onto the primitive
/// model (no reduction; eqs. 19–22), as the engine does on its schedule.
pub fn relinearise(f: &mut Nmskf) {
    let post = f.posterior();
    let info = Information::from_posterior(&post).expect("information");
    let lift = CfLift::new(&post.kinds);
    let norm = Normalisation::new(&post.kinds);
    if let Ok(p) = project(
        &info,
        &lift,
        &norm,
        &[],
        &post.lin,
        &ProjectionConfig::default(),
    ) {
        for i in 0..post.kinds.len() {
            f.set_linearisation(i, &p.x.as_slice()[7 * i..7 * i + 7]);
        }
    }
}
