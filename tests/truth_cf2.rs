//! Bayes factors in CF2 of `cube_in_corner` with the TRUE segmentation given: two v-f
//! ECs (v1 and v2 on f1). The e-f reduced model (f2 = f1 and v2 on the edge through v1
//! along the gripper x axis) must beat both "two independent v-f ECs" and the two
//! hypotheses that v2 is v1 ("v2 = v1"; and "the same contact", v2 = v1 and f2 = f1,
//! the false-alarm hypothesis of Table I) by log B > 3 on each of 20 seeds (IV-A,
//! eqs. 25–29). The constraints are written here, independent of the library compiler.
//!
//! The NMSKF runs over CF1 + CF2: block 1 from CF1 onwards, block 2 added at the start
//! of CF2 with the V-A prior (p = 0 ± l, abc from the previous NMSKF estimate ± 2,
//! d = 0 ± √5 l). Noise: the paper's (× 5, × 50) with friction as structured noise.
//!
//! The filter runs with its default settings: the wrench coordinates eliminated
//! exactly (an uninformative `P_φ`) and decomposed by non-negative least squares
//! (unilateral contacts, eqs. 5–7). Why the sign constraint matters here: in an e-f the
//! position of v2 along the edge is not observable (pose: every motion keeps the edge on
//! the face; wrench: the span of the two bases does not change as v2 slides along the
//! edge), and without it the NMSKF drifts to v2 → v1 with `|φ̂| → 10⁵ N`, a degenerate
//! solution under which "same contact" wins (measured before the NNLS decomposition:
//! log B(e-f : same contact) ≈ −7.5 on seeds 0–4).

use nalgebra::Vector3;
use polyfeat::filter::iekf::{
    project, project_with_prior, CfLift, Information, Normalisation, ProjectionConfig,
};
use polyfeat::filter::nmskf::NmskfConfig;
use polyfeat::filter::{Equalities, NoiseModel};
use polyfeat::sim::{scenario, simulate};

mod truth_support;
use truth_support::through_edge_face;

/// e-f: f2 = f1 (a, b, c, d) and v2 − v1 along the gripper x axis (equal y and z).
fn edge_face() -> Equalities {
    Equalities(vec![(10, 3), (11, 4), (12, 5), (13, 6), (8, 1), (9, 2)])
}

/// v2 = v1 (faces free).
fn same_vertex() -> Equalities {
    Equalities(vec![(7, 0), (8, 1), (9, 2)])
}

/// v2 = v1 and f2 = f1: the new EC is the old one (a false alarm).
fn same_contact() -> Equalities {
    Equalities(vec![
        (7, 0),
        (8, 1),
        (9, 2),
        (10, 3),
        (11, 4),
        (12, 5),
        (13, 6),
    ])
}

#[test]
fn edge_face_beats_independent_and_same_vertex_in_cf2() {
    let s = scenario("cube_in_corner").expect("scenario");
    let mut worst = [f64::INFINITY; 3];
    for seed in 0..20 {
        let sim = simulate(&s, seed).expect("simulate");
        let v1 = Vector3::from(sim.truth.vertex("v1").expect("v1").position);
        let v2 = Vector3::from(sim.truth.vertex("v2").expect("v2").position);
        // The test's e-f constraint assumes the edge v1–v2 is along the gripper x axis.
        assert!((v2 - v1).cross(&Vector3::x()).norm() < 1e-12);
        let mut cfg = NmskfConfig::new(NoiseModel::paper_sensor().inflated(5.0, 50.0));
        cfg.friction = 0.2;
        cfg.sliding_pose_noise = Some(NoiseModel::paper_sensor().pose);
        let f = through_edge_face(&sim, cfg);
        let post = f.posterior();
        let info = Information::from_posterior(&post).expect("information");
        let lift = CfLift::new(&post.kinds);
        let norm = Normalisation::new(&post.kinds);
        let cfgp = ProjectionConfig::default();
        let free = project(&info, &lift, &norm, &[], &post.lin, &cfgp).expect("independent");
        let ev = |c: &Equalities| {
            let p = project(&info, &lift, &norm, &[c], &free.x, &cfgp).expect("projection");
            assert!(p.converged, "seed {seed}: projection did not converge");
            p
        };
        let ef = ev(&edge_face());
        // The prior normaliser depends on the prior and the constraints only: passed
        // back (as the engine caches it) the evidence is unchanged, and it is used.
        let again = |pn: f64| {
            project_with_prior(
                &info,
                &lift,
                &norm,
                &[&edge_face()],
                &free.x,
                &cfgp,
                Some(pn),
            )
            .expect("projection")
            .log_evidence
        };
        assert!((again(ef.prior_normaliser) - ef.log_evidence).abs() < 1e-6);
        assert!((again(ef.prior_normaliser + 1.0) - ef.log_evidence - 1.0).abs() < 1e-6);
        let sv = ev(&same_vertex());
        let sc = ev(&same_contact());
        assert!(free.converged);
        // The paper's parameter counts (II-F): e-f 14 → 8 with a known edge direction.
        assert_eq!(ef.n_params, 8);
        let b = [
            ef.log_evidence - free.log_evidence,
            ef.log_evidence - sv.log_evidence,
            ef.log_evidence - sc.log_evidence,
        ];
        println!(
            "seed {seed}: log B e-f vs independent {:.1}, vs v2 = v1 {:.1}, vs same contact \
             {:.1}; e-f v2 = ({:.1}, {:.1}, {:.1}) mm",
            b[0],
            b[1],
            b[2],
            ef.x[7] * 1e3,
            ef.x[8] * 1e3,
            ef.x[9] * 1e3
        );
        for (w, v) in worst.iter_mut().zip(b) {
            *w = w.min(v);
        }
        assert!(b.iter().all(|v| *v > 3.0), "seed {seed}: log B {b:?}");
        // The e-f estimate keeps v1's y and z for v2 and the floor for f2.
        assert!((ef.x[8] - v2[1]).abs() < 5e-3 && (ef.x[9] - v2[2]).abs() < 5e-3);
    }
    println!("worst log B over 20 seeds: {worst:?}");
}
