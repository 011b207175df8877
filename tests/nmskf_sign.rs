//! The unilateral constraints (eqs. 5–7) of the NMSKF in CF2 of `cube_in_corner`, with
//! the TRUE segmentation and model (v1 and v2 on f1): where v2 lies along the edge is
//! observed by neither the poses (the edge stays on the floor) nor the span of the
//! wrench base; only the centres of pressure bound it (v2 lies beyond every one of
//! them), with the friction moments.
//!
//! The equality form of the active sign constraints (`SignUpdate::Equality`, the
//! default) pins v2 at the boundary and makes it certain there; processed as probit
//! likelihoods by moment matching (`SignUpdate::MomentMatching`) the estimate moves past
//! the bound. Both are compared here with the simulator's v2 after e-f (measured: the
//! equality leaves v2 89–119 mm short of its true place with σ ≈ 1.5 mm on seeds 0–7,
//! moment matching 16–46 mm with σ ≈ 6 mm, still too confident).

use nalgebra::Vector3;
use polyfeat::filter::nmskf::{NmskfConfig, SignUpdate};
use polyfeat::filter::NoiseModel;
use polyfeat::sim::{scenario, simulate};

mod truth_support;
use truth_support::through_edge_face;

/// v2's error along the edge (the gripper x axis) and its standard deviation after
/// CF1 + CF2 of one seed.
fn v2_after_edge_face(seed: u64, sign: SignUpdate) -> (f64, f64) {
    let s = scenario("cube_in_corner").expect("scenario");
    let sim = simulate(&s, seed).expect("simulate");
    let mut cfg = NmskfConfig::new(NoiseModel::paper_sensor().inflated(5.0, 50.0));
    cfg.friction = 0.2;
    cfg.sliding_pose_noise = Some(NoiseModel::paper_sensor().pose);
    cfg.sign_update = sign;
    let f = through_edge_face(&sim, cfg);
    let truth = Vector3::from(sim.truth.vertex("v2").expect("v2").position);
    let (v, c) = f.vertex_estimate(1).expect("v2 is a v-f block");
    assert!(v.iter().all(|x| x.is_finite()) && c.iter().all(|x| x.is_finite()));
    (v[0] - truth[0], c[(0, 0)].sqrt())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

#[test]
fn moment_matched_sign_constraints_place_v2_along_the_edge_better_than_the_equality() {
    let seeds: Vec<u64> = (0..8).collect();
    let mut eq = Vec::new();
    let mut mm = Vec::new();
    for &seed in &seeds {
        let (e_eq, s_eq) = v2_after_edge_face(seed, SignUpdate::Equality);
        let (e_mm, s_mm) = v2_after_edge_face(seed, SignUpdate::MomentMatching);
        println!(
            "seed {seed}: v2 along the edge, equality {:.1} ± {:.1} mm, moment matching \
             {:.1} ± {:.1} mm",
            e_eq * 1e3,
            s_eq * 1e3,
            e_mm * 1e3,
            s_mm * 1e3
        );
        eq.push(e_eq.abs());
        mm.push(e_mm.abs());
    }
    assert_eq!((eq.len(), mm.len()), (seeds.len(), seeds.len()));
    let (m_eq, m_mm) = (median(eq), median(mm));
    println!(
        "median |error|: equality {:.1} mm, moment matching {:.1} mm",
        m_eq * 1e3,
        m_mm * 1e3
    );
    assert!(
        m_mm < 0.5 * m_eq,
        "moment matching {m_mm} vs equality {m_eq}"
    );
    assert!(m_mm < 0.05, "moment matching median error {m_mm} m");
}
