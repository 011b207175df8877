//! Shared by the tests that run the NMSKF over the simulator's true segmentation.

use nalgebra::DVector;
use polyfeat::filter::iekf::{project, CfLift, Information, Normalisation, ProjectionConfig};
use polyfeat::filter::nmskf::{default_prior_cov, relinearise_due, Nmskf, NmskfConfig};
use polyfeat::filter::PriorConfig;
use polyfeat::model::init::vertex_face_from_wrench;
use polyfeat::model::EcKind;
use polyfeat::sim::Simulation;

/// Re-linearise every block's noise Jacobians at the projection onto the primitive
/// model (no reduction; eqs. 19–22), as the engine does on its schedule.
fn relinearise(f: &mut Nmskf) {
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

/// The NMSKF with `cfg` over CF1 + CF2 of `cube_in_corner` (v1 on f1, then v2 on f1),
/// the true segmentation given: block 1 from CF1's first wrench, block 2 added at the
/// start of CF2 with the V-A prior (p = 0 ± l, abc from the previous NMSKF estimate
/// ± 2, d = 0 ± √5 l), re-linearised on the NMSKF's schedule.
pub fn through_edge_face(sim: &Simulation, cfg: NmskfConfig) -> Nmskf {
    let segs: Vec<_> = sim.truth.contact_segments().cloned().collect();
    assert_eq!(segs[1].formation, "e-f");
    let pc = default_prior_cov(EcKind::VertexFace, &PriorConfig::default());
    let mut f = Nmskf::new(cfg).expect("filter");
    let cf1 = sim.segment_samples(&segs[0]);
    let x0 = vertex_face_from_wrench(&cf1[0].wrench, &cf1[0].pose, 1.0).expect("force");
    f.add_contact(EcKind::VertexFace, &DVector::from_row_slice(&x0), &pc)
        .expect("add v1");
    for (k, smp) in cf1.iter().enumerate() {
        f.update(smp).expect("update");
        if relinearise_due(k + 1) {
            relinearise(&mut f);
        }
    }
    let n1 = &f.blocks()[0].lin;
    let x2 = DVector::from_vec(vec![0.0, 0.0, 0.0, n1[3], n1[4], n1[5], 0.0]);
    f.add_contact(EcKind::VertexFace, &x2, &pc).expect("add v2");
    for (k, smp) in sim.segment_samples(&segs[1]).iter().enumerate() {
        f.update(smp).expect("update");
        if relinearise_due(k + 1) {
            relinearise(&mut f);
        }
    }
    f
}
