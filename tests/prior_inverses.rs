//! The NMSKF hands one cache of its priors' inverses to all its posteriors
//! (`LiftedPosterior::prior_inverses`) and starts a new one whenever its prior
//! changes. Independent check: at each change of the prior (a contact added, two faces
//! tied, a contact removed), after the old cache was filled, the information computed
//! through the cache is the one computed from scratch (an empty cache), to the bit.

use nalgebra::DVector;
use polyfeat::filter::iekf::Information;
use polyfeat::filter::nmskf::{default_prior_cov, Nmskf, NmskfConfig};
use polyfeat::filter::{NoiseModel, PriorConfig};
use polyfeat::model::init::vertex_face_from_wrench;
use polyfeat::model::EcKind;
use polyfeat::sim::{scenario, simulate};

/// The information through the filter's cache equals the one from an empty cache.
fn same_as_fresh(f: &Nmskf, stage: &str) {
    let cached = Information::from_posterior(&f.posterior()).expect("information");
    let mut post = f.posterior();
    post.prior_inverses = Default::default();
    let fresh = Information::from_posterior(&post).expect("information");
    assert_eq!(cached.lambda.shape(), fresh.lambda.shape(), "{stage}");
    assert!(cached.lambda == fresh.lambda, "{stage}: Λ differs");
    assert!(cached.eta == fresh.eta, "{stage}: η differs");
    assert_eq!(
        cached.c0.to_bits(),
        fresh.c0.to_bits(),
        "{stage}: c₀ differs"
    );
}

#[test]
fn the_cached_prior_inverses_follow_every_change_of_the_prior() {
    let s = scenario("cube_in_corner").expect("scenario");
    let sim = simulate(&s, 0).expect("simulate");
    let segs: Vec<_> = sim.truth.contact_segments().cloned().collect();
    let pc = default_prior_cov(EcKind::VertexFace, &PriorConfig::default());
    let mut f = Nmskf::new(NmskfConfig::new(
        NoiseModel::paper_sensor().inflated(5.0, 50.0),
    ))
    .expect("filter");
    let cf1 = sim.segment_samples(&segs[0]);
    let x0 = vertex_face_from_wrench(&cf1[0].wrench, &cf1[0].pose, 1.0).expect("force");
    f.add_contact(EcKind::VertexFace, &DVector::from_row_slice(&x0), &pc)
        .expect("v1");
    for smp in cf1.iter().take(100) {
        f.update(smp).expect("update");
    }
    let mut stages = 0;
    same_as_fresh(&f, "one contact");
    stages += 1;
    let n1 = f.blocks()[0].lin.clone();
    let x2 = DVector::from_vec(vec![0.0, 0.0, 0.0, n1[3], n1[4], n1[5], 0.0]);
    f.add_contact(EcKind::VertexFace, &x2, &pc).expect("v2");
    same_as_fresh(&f, "a contact added");
    stages += 1;
    for smp in sim.segment_samples(&segs[1]).iter().take(100) {
        f.update(smp).expect("update");
    }
    same_as_fresh(&f, "updates");
    stages += 1;
    f.tie_faces(0, 1, 1e-4, 1e-4).expect("tie");
    same_as_fresh(&f, "faces tied");
    stages += 1;
    f.remove_contact(0);
    same_as_fresh(&f, "a contact removed");
    stages += 1;
    assert_eq!(stages, 5);
}
