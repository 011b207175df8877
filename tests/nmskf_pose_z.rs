//! Each EC's own pose innovation (`UpdateInfo::pose_z`, `ν_i / √S_ii`): the signal the
//! pipeline requires before it declares that EC's contact lost (a lost contact shows in
//! its pose equation). Against the simulator's truth on `contact_loss`: through the e-f
//! segment (true model, started at the true geometry) both ECs' innovations are
//! consistent; once the simulator lifts one vertex off the floor (e-f → v-f), that EC's
//! innovation is inconsistent within 10 samples (mean z² 22–42 on these seeds) and
//! larger than the other's (2.7–9: the shared face and pose pull it along).

use nalgebra::DVector;
use polyfeat::filter::nmskf::{default_prior_cov, Nmskf, NmskfConfig};
use polyfeat::filter::{NoiseModel, PriorConfig};
use polyfeat::model::EcKind;
use polyfeat::sim::{scenario, simulate, SegmentKind};
use statrs::distribution::{ChiSquared, ContinuousCDF};

#[test]
fn the_lost_contact_shows_in_its_own_pose_innovation() {
    let s = scenario("contact_loss").expect("scenario");
    let pc = default_prior_cov(EcKind::VertexFace, &PriorConfig::default());
    let mut checked = 0;
    for seed in 0..5 {
        let sim = simulate(&s, seed).expect("simulate");
        let segs = &sim.truth.segments;
        // The e-f segment, and the first contact segment after it (one contact fewer).
        let ef = segs
            .iter()
            .position(|g| g.kind == SegmentKind::Contact && g.contacts.len() == 2)
            .expect("an e-f segment");
        let after = segs[ef + 1..]
            .iter()
            .find(|g| g.kind == SegmentKind::Contact)
            .expect("a segment after it");
        assert_eq!(after.contacts.len(), 1, "seed {seed}: a loss follows e-f");
        let lost = segs[ef]
            .contacts
            .iter()
            .position(|c| !after.contacts.contains(c))
            .expect("a lost contact");
        let mut cfg = NmskfConfig::new(NoiseModel::paper_sensor().inflated(5.0, 50.0));
        cfg.friction = 0.2;
        cfg.sliding_pose_noise = Some(NoiseModel::paper_sensor().pose);
        let mut f = Nmskf::new(cfg).expect("filter");
        for c in &segs[ef].contacts {
            let p = sim.truth.vertex(&c.vertex).expect("vertex").position;
            let face = sim.truth.face(&c.face).expect("face");
            let x = [
                p[0],
                p[1],
                p[2],
                face.normal[0],
                face.normal[1],
                face.normal[2],
                face.offset,
            ];
            f.add_contact(EcKind::VertexFace, &DVector::from_row_slice(&x), &pc)
                .expect("add");
        }
        f.tie_faces(0, 1, 1e-4, 1e-4).expect("tie");
        let mut z2 = [0.0; 2];
        let mut n = 0.0;
        for smp in sim.segment_samples(&segs[ef]) {
            let u = f.update(smp).expect("update");
            assert_eq!(u.pose_z.len(), 2);
            for (a, z) in z2.iter_mut().zip(&u.pose_z) {
                *a += z * z;
            }
            n += 1.0;
        }
        for (i, a) in z2.iter().enumerate() {
            assert!(a / n < 1.0, "seed {seed}: EC {i} mean z² {} in e-f", a / n);
        }
        // The first 10 samples after the loss's transient, still under the e-f model.
        let (mut lost2, mut kept2) = (0.0, 0.0);
        for smp in sim.segment_samples(after).iter().take(10) {
            let u = f.update(smp).expect("update");
            lost2 += u.pose_z[lost].powi(2) / 10.0;
            kept2 += u.pose_z[1 - lost].powi(2) / 10.0;
        }
        // Inconsistent at the SNIS level (χ²(10) at 0.5 %), and more than the EC that
        // stays (which the shared face and pose pull along).
        let q = ChiSquared::new(10.0).expect("χ²").inverse_cdf(0.995);
        assert!(
            10.0 * lost2 > q,
            "seed {seed}: lost EC's Σz² {} ≤ {q}",
            10.0 * lost2
        );
        assert!(
            lost2 > 2.0 * kept2,
            "seed {seed}: lost {lost2}, kept {kept2}"
        );
        checked += 1;
    }
    assert_eq!(checked, 5);
}
