//! Face ties in the NMSKF (`Nmskf::tie_faces`): tying the faces of two v-f ECs is a
//! linear-Gaussian conditioning of both the posterior and the lifted prior, so the data
//! information `P′⁻¹ − P′₀⁻¹` handed to the IEKF (and every Bayes factor built on it)
//! must not change, while the estimate must satisfy the tie. Independent check: the
//! information computed before and after the tie, on CF2 (e-f) of `cube_in_corner`.

use nalgebra::DVector;
use polyfeat::filter::iekf::Information;
use polyfeat::filter::nmskf::{default_prior_cov, Nmskf, NmskfConfig};
use polyfeat::filter::{NoiseModel, PriorConfig};
use polyfeat::model::init::vertex_face_from_wrench;
use polyfeat::model::EcKind;
use polyfeat::sim::{scenario, simulate, SegmentKind};

#[test]
fn a_face_tie_conditions_the_estimate_and_leaves_the_data_information_unchanged() {
    let s = scenario("cube_in_corner").expect("scenario");
    let pc = default_prior_cov(EcKind::VertexFace, &PriorConfig::default());
    let mut checked = 0;
    for seed in 0..3 {
        let sim = simulate(&s, seed).expect("simulate");
        let segs: Vec<_> = sim
            .truth
            .segments
            .iter()
            .filter(|g| g.kind == SegmentKind::Contact)
            .cloned()
            .collect();
        let mut cfg = NmskfConfig::new(NoiseModel::paper_sensor().inflated(5.0, 50.0));
        cfg.friction = 0.2;
        cfg.sliding_pose_noise = Some(NoiseModel::paper_sensor().pose);
        let mut f = Nmskf::new(cfg).expect("filter");
        let cf1 = sim.segment_samples(&segs[0]);
        let x0 = vertex_face_from_wrench(&cf1[0].wrench, &cf1[0].pose, 1.0).expect("force");
        f.add_contact(EcKind::VertexFace, &DVector::from_row_slice(&x0), &pc)
            .expect("v1");
        for smp in cf1.iter().take(300) {
            f.update(smp).expect("update");
        }
        let n1 = f.blocks()[0].lin.clone();
        let x2 = DVector::from_vec(vec![0.0, 0.0, 0.0, n1[3], n1[4], n1[5], 0.0]);
        f.add_contact(EcKind::VertexFace, &x2, &pc).expect("v2");
        for smp in sim.segment_samples(&segs[1]).iter().take(200) {
            f.update(smp).expect("update");
        }
        let before = Information::from_posterior(&f.posterior()).expect("information");
        let gap = |f: &Nmskf| -> f64 {
            let mu = f.mean();
            (9..13)
                .map(|r| (mu[r] - mu[13 + r]).abs())
                .fold(0.0, f64::max)
        };
        let gap0 = gap(&f);
        f.tie_faces(0, 1, 1e-4, 1e-4).expect("tie");
        assert!(f.tied(1, 0));
        let after = Information::from_posterior(&f.posterior()).expect("information");
        // The estimate satisfies the tie (to a few of its standard deviations) ...
        let gap1 = gap(&f);
        assert!(
            gap1 < 5e-4,
            "seed {seed}: face gap {gap0:.2e} -> {gap1:.2e}"
        );
        assert!(
            gap0 > 10.0 * gap1,
            "seed {seed}: the tie changed nothing ({gap0:.2e})"
        );
        // ... and the data information is the same.
        let scale = before.lambda.amax();
        let dl = (&after.lambda - &before.lambda).amax() / scale;
        assert!(
            dl < 1e-6,
            "seed {seed}: information changed by {dl:.2e} (relative)"
        );
        let de = (&after.eta - &before.eta).amax() / before.eta.amax();
        assert!(
            de < 1e-6,
            "seed {seed}: information vector changed by {de:.2e}"
        );
        // Updates after the tie keep it.
        for smp in sim.segment_samples(&segs[1]).iter().skip(200).take(100) {
            f.update(smp).expect("update");
        }
        assert!(
            gap(&f) < 5e-4,
            "seed {seed}: the tie drifted to {:.2e}",
            gap(&f)
        );
        checked += 1;
    }
    assert_eq!(checked, 3);
}
