//! Demonstrations sampled faster than the rate the library's settings are for
//! (`stats.rate_hz`, the paper's 10 Hz): `EngineConfig::at_rate` keeps the evidence and
//! the SNIS false alarms per second, and `Scenario::at_rate` resamples a built-in
//! scenario (the same motion in time).

use polyfeat::compare::transitions_seen;
use polyfeat::compile::load_library;
use polyfeat::engine::report::SegmentKind;
use polyfeat::engine::{median_rate, run, EngineConfig};
use polyfeat::library::LoadOptions;
use polyfeat::sim::{scenario, simulate};
use std::path::Path;

/// The model's f1 and v1 (the built-in scenarios' floor and first vertex).
fn f1_v1(
    model: &polyfeat::engine::report::ModelReport,
) -> (
    polyfeat::engine::report::FaceReport,
    polyfeat::engine::report::VertexReport,
) {
    let f = model
        .environment_faces
        .iter()
        .find(|f| f.id == "f1")
        .unwrap();
    let v = model.object_vertices.iter().find(|v| v.id == "v1").unwrap();
    (f.clone(), v.clone())
}

fn shipped() -> polyfeat::compile::CompiledLibrary {
    load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("the shipped library loads")
}

/// Closed form: at the reference rate (also read back from a file's round-off) and
/// below it nothing changes; at ten times the rate the likelihood's power and the SNIS
/// tail probability are a tenth, and nothing else changes.
#[test]
fn settings_are_folded_back_to_the_reference_rate() {
    let lib = shipped();
    let cfg = EngineConfig::from_library(&lib);
    assert_eq!(cfg.reference_rate_hz, 10.0, "the library declares 10 Hz");
    for rate in [10.0, 1.0 / 0.099_999_999_999, 5.0, 0.5, f64::NAN, -3.0, 0.0] {
        assert_eq!(cfg.at_rate(rate), cfg, "{rate} Hz");
    }
    let fast = cfg.at_rate(100.0);
    assert!((fast.likelihood_tempering - 0.1 * cfg.likelihood_tempering).abs() < 1e-15);
    assert!((fast.snis_alpha - 0.1 * cfg.snis_alpha).abs() < 1e-15);
    let rest = EngineConfig {
        likelihood_tempering: cfg.likelihood_tempering,
        snis_alpha: cfg.snis_alpha,
        ..fast
    };
    assert_eq!(rest, cfg, "only the two per-second settings change");
}

/// `Scenario::at_rate`: the same script in time. Every truth segment starts at the
/// same time within one sample, the simulator's own checks hold (contacts exact), and
/// the demonstration's median rate is the one asked for.
#[test]
fn a_resampled_scenario_keeps_its_timing() {
    let base = scenario("cube_in_corner").unwrap();
    let slow = simulate(&base, 2).unwrap();
    let mut checked = 0;
    for rate in [5.0, 25.0, 50.0] {
        let sc = base.clone().at_rate(rate).unwrap();
        assert_eq!(sc.rate_hz, rate);
        let fast = simulate(&sc, 2).unwrap();
        assert_eq!(fast.truth.segments.len(), slow.truth.segments.len());
        for (a, b) in slow.truth.segments.iter().zip(&fast.truth.segments) {
            assert_eq!(a.contacts, b.contacts);
            let (ta, tb) = (a.start as f64 / base.rate_hz, b.start as f64 / rate);
            assert!(
                (ta - tb).abs() <= 1.0 / rate.min(base.rate_hz),
                "{rate} Hz: segment at {ta} s starts at {tb} s"
            );
        }
        let r = median_rate(&fast.samples).unwrap();
        assert!((r - rate).abs() < 1e-6 * rate, "median rate {r}");
        checked += 1;
    }
    assert_eq!(checked, 3);
    assert!(base.clone().at_rate(0.0).is_err());
    assert!(base.at_rate(f64::INFINITY).is_err());
}

/// One run at `rate`: (the first four contact formations recognised carry the paper's
/// parameter counts 7, 8, 10, 15; the gains into CF1–CF3 are recognised within 1 s
/// after their transients; the spurious CF changes).
fn outcome(cfg: &EngineConfig, seed: u64, rate: f64) -> (bool, bool, usize) {
    let lib = shipped();
    let sc = scenario("cube_in_corner").unwrap().at_rate(rate).unwrap();
    let sim = simulate(&sc, seed).unwrap();
    let out = run(&lib, cfg, &sim.samples, &mut |_| {}).unwrap();
    let seen = transitions_seen(&out.model, &sim.truth, cfg.snis_window);
    let mut counts: Vec<usize> = Vec::new();
    let mut last: Option<&str> = None;
    for s in out
        .model
        .segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Contact)
    {
        if last != Some(s.formation.as_str()) {
            counts.push(s.parameters);
        }
        last = Some(s.formation.as_str());
    }
    let paper = counts.len() >= 4 && counts[..4] == [7, 8, 10, 15];
    let within = rate as usize;
    let in_time = seen.transitions.len() >= 3
        && seen.transitions[..3]
            .iter()
            .all(|&(t, hit)| hit.is_some_and(|h| h <= sim.truth.settled(t) + within));
    (paper, in_time, seen.spurious.len())
}

/// The cube at 50 Hz (five times the paper's rate, 21 620 samples), seeds 0–7.
/// Folded back to 10 Hz: the paper's parameter counts for CF1–CF4 on all runs but at
/// most one, the gains into CF1–CF3 recognised within 1 s after their transients,
/// and a spurious CF change on at most one run (measured: seed 6, whose CF5 gain is
/// taken 500 samples early; there CF4, gained at its true transition, is reduced to
/// 16 parameters instead of 15; before the friction model's central differences,
/// `EngineConfig::friction_lookahead`, the same seed took a spurious CF4 gain 800
/// samples early, with 15). Judged per sample (the library's settings taken as set
/// for 50 Hz), the coherent friction misfit of five times the samples used to buy
/// unreduced models: the paper's counts were missed on four runs. Since the central
/// differences that misfit is smaller, and per sample the counts are missed on one
/// run (seed 1), with no spurious change (measured; not asserted: at 50 Hz on these
/// seeds the folding no longer shows an advantage, and what it keeps, covariances
/// that do not shrink with the rate, is the next test's).
#[test]
fn a_faster_demonstration_is_recognised_as_at_the_papers_rate() {
    let lib = shipped();
    let folded = EngineConfig::from_library(&lib);
    let rate = 50.0;
    let (mut paper, mut in_time, mut spurious_runs, mut runs) = (0, 0, 0, 0);
    for seed in 0..8 {
        let (p, t, s) = outcome(&folded, seed, rate);
        paper += usize::from(p);
        in_time += usize::from(t);
        spurious_runs += usize::from(s > 0);
        runs += 1;
    }
    assert_eq!(runs, 8);
    assert!(
        paper + 1 >= runs,
        "paper's counts on {paper} of {runs} runs"
    );
    assert_eq!(in_time, runs, "CF1–CF3 in time on {in_time} of {runs} runs");
    assert!(
        spurious_runs <= 1,
        "{spurious_runs} runs with a spurious CF change"
    );
}

/// The reported uncertainty does not shrink with the rate either: the contact-loss
/// scenario (the same motion) at 10 and at 100 Hz reports f1 (its normal across
/// itself, in two directions, and its offset) and v1 with standard deviations within a
/// factor 1.6 of each other on every axis (measured 0.73–1.01),
/// where ten times the samples counted in full would make them √10 ≈ 3.2 times
/// smaller; and at 100 Hz the errors stay inside the reported 3σ.
#[test]
fn the_reported_uncertainty_is_that_of_the_reference_rate() {
    let lib = shipped();
    let cfg = EngineConfig::from_library(&lib);
    let sd = |rate: f64| {
        let sc = scenario("contact_loss").unwrap().at_rate(rate).unwrap();
        let sim = simulate(&sc, 1).unwrap();
        let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
        let (f, v) = f1_v1(&out.model);
        let tf = sim.truth.face("f1").unwrap();
        let tv = sim.truth.vertex("v1").unwrap();
        let mut sds = Vec::new();
        let mut z = Vec::new();
        // The normal's two tangent directions (its component along itself is second
        // order: a unit normal moves only across itself), then the offset.
        let n = nalgebra::Vector3::from(f.normal);
        let t1 = polyfeat::geometry::any_perp(&n);
        let t2 = n.cross(&t1);
        let dn = n - nalgebra::Vector3::from(tf.normal);
        for t in [t1, t2] {
            let mut v = 0.0;
            for i in 0..3 {
                for j in 0..3 {
                    v += t[i] * f.covariance[i][j] * t[j];
                }
            }
            sds.push(v.sqrt());
            z.push(dn.dot(&t).abs() / v.sqrt());
        }
        let s = f.covariance[3][3].sqrt();
        sds.push(s);
        z.push((f.offset - tf.offset).abs() / s);
        for i in 0..3 {
            let s = v.covariance[i][i].sqrt();
            sds.push(s);
            z.push((v.position[i] - tv.position[i]).abs() / s);
        }
        (sds, z)
    };
    let (slow, _) = sd(10.0);
    let (fast, z) = sd(100.0);
    assert_eq!(slow.len(), 6);
    for (i, (a, b)) in slow.iter().zip(&fast).enumerate() {
        let r = b / a;
        assert!((1.0 / 1.6..=1.6).contains(&r), "parameter {i}: σ ratio {r}");
    }
    assert!(z.iter().all(|&z| z < 3.0), "errors in σ at 100 Hz: {z:?}");
}

/// A new contact is fitted (the mean of its prior and its first linearisation point)
/// over twelve samples spaced as at the reference rate, not over the first twelve of a
/// faster demonstration: at 100 Hz those span 0.11 s, too little motion to tell the
/// new vertex from its mirror image through the old contact's line of action, pulled
/// from the other side. Cube seed 2 at 100 Hz took its e-f gain so, with the new face
/// the floor's plane with its normal down, which no reduction `f2 = f1` could match:
/// an unreduced e-f (14 parameters) and three spurious CF changes after it. Thinned to
/// the reference spacing, seeds 0–3 at 100 Hz get the paper's counts for CF1–CF4 with
/// the gains into CF1–CF3 within 1 s after their transients and no spurious CF change
/// (measured; before, the counts on 2 of 4 and 3 spurious changes).
#[test]
fn a_faster_demonstrations_new_contacts_are_fitted_as_at_the_reference_rate() {
    let lib = shipped();
    let cfg = EngineConfig::from_library(&lib);
    let mut runs = 0;
    for seed in 0..4 {
        let (paper, in_time, spurious) = outcome(&cfg, seed, 100.0);
        assert!(
            paper && in_time && spurious == 0,
            "seed {seed} at 100 Hz: the paper's counts {paper}, CF1–CF3 in time {in_time}, {spurious} spurious CF changes"
        );
        runs += 1;
    }
    assert_eq!(runs, 4);
}

/// A gain that the data later show to add no wrench direction is retracted
/// (`EngineConfig::retract_redundant_gains`). `cube_in_corner` at 50 Hz, seed 505: in
/// f-f the friction moments about the floor vertices' in-face positions (bounded only
/// by the centres of pressure) leave the SNIS inconsistent, and a fourth contact with
/// 9.8 N of a 96 N load passes the gain's tests (at 10 Hz the same fit carries none).
/// Its face in the NMSKF then turns parallel to the floor (a point of the object on a
/// horizontal plane at its own height: every pose and wrench of a flat slide agree),
/// while the selected wall model holds it perpendicular; the projections that
/// reconcile the two dragged the floor 14 cm and 5° away over 2000 samples, with a
/// covariance of 0.1 mm, and CF5 ended with v1 = v2 = v3. Retracted (a loss of that
/// contact), the floor and v1 keep their sub-millimetre accuracy and the true CF4 and
/// CF5 gains are recognised at their transitions.
#[test]
fn a_gain_that_adds_no_wrench_direction_is_retracted() {
    let lib = shipped();
    let sc = scenario("cube_in_corner").unwrap().at_rate(50.0).unwrap();
    let sim = simulate(&sc, 505).unwrap();
    let tf = sim.truth.face("f1").unwrap().clone();
    let tv = sim.truth.vertex("v1").unwrap().clone();
    let outcome = |retract: bool| {
        let cfg = EngineConfig {
            retract_redundant_gains: retract,
            ..EngineConfig::from_library(&lib)
        };
        let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
        let (f, v) = f1_v1(&out.model);
        let angle = nalgebra::Vector3::from(f.normal)
            .angle(&nalgebra::Vector3::from(tf.normal))
            .to_degrees();
        let offset = (f.offset - tf.offset).abs();
        let vertex =
            (nalgebra::Vector3::from(v.position) - nalgebra::Vector3::from(tv.position)).norm();
        let retractions = out
            .model
            .decisions
            .iter()
            .filter(|d| d.what == "transition" && d.detail.contains("the gain is retracted"))
            .count();
        let seen = transitions_seen(&out.model, &sim.truth, cfg.snis_window);
        let gains_in_time = seen
            .transitions
            .iter()
            .filter(|&&(t, hit)| hit.is_some_and(|h| h <= sim.truth.settled(t) + 50))
            .count();
        (
            angle,
            offset,
            vertex,
            retractions,
            gains_in_time,
            seen.transitions.len(),
        )
    };
    let (angle, offset, vertex, retractions, in_time, n) = outcome(true);
    assert!(
        angle < 0.05 && offset < 1e-3 && vertex < 2e-3,
        "floor {angle}° and {offset} m off, v1 {vertex} m off"
    );
    assert!(retractions >= 1, "the spurious gain was not retracted");
    assert!(
        n == 5 && in_time == n,
        "{in_time} of {n} transitions within 1 s"
    );
    // Without the retraction, the failure it removes.
    let (angle, _, vertex, retractions, _, _) = outcome(false);
    assert!(
        angle > 1.0 && vertex > 0.05 && retractions == 0,
        "without retraction: floor {angle}° off, v1 {vertex} m off"
    );
}

/// A retraction the decision window refutes starts the contact again instead
/// (`EngineConfig::restart_refused_retractions`). `prism_in_corner` (20 Hz), seeds 216
/// and 236: a true contact (a second floor contact in f-f on 216, the wall contact of
/// f-f + v-f on 236) has its face turned parallel to the floor in the NMSKF, off the
/// floor's plane (in a flat slide a point on a horizontal plane at its own height
/// agrees with every pose), and the retraction test fires. But the contact pushes:
/// without it the window is inconsistent (236: χ² 1118 on 240 degrees of freedom).
/// Retracted anyway, each run loses the contact and gains it again later (2 and 4
/// spurious CF changes); started again from a fit over the window, each keeps its true
/// CF sequence with no spurious change, and every feature the simulator's truth
/// matches lies inside the 95 % ellipsoid of its reported covariance.
#[test]
fn a_retraction_the_window_refutes_restarts_the_contact() {
    use polyfeat::compare::{match_features, matched_mahalanobis2};
    let lib = shipped();
    let sc = scenario("prism_in_corner").unwrap();
    let mut checked = 0;
    for seed in [216u64, 236] {
        let sim = simulate(&sc, seed).unwrap();
        let outcome = |restart: bool| {
            let cfg = EngineConfig {
                restart_refused_retractions: restart,
                ..EngineConfig::from_library(&lib)
            };
            let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
            let seen = transitions_seen(&out.model, &sim.truth, cfg.snis_window);
            let restarts = out
                .model
                .decisions
                .iter()
                .filter(|d| d.what == "restart")
                .count();
            (out.model, seen, restarts)
        };
        let (model, seen, restarts) = outcome(true);
        assert!(restarts >= 1, "seed {seed}: no contact restarted");
        assert!(
            seen.spurious.is_empty() && seen.transitions.iter().all(|(_, hit)| hit.is_some()),
            "seed {seed}: {seen:?}"
        );
        let found = match_features(&model, &sim.truth);
        assert!(
            found.vertices.len() >= 4 && found.faces.len() >= 2,
            "seed {seed}: matched {found:?}"
        );
        let outside: Vec<String> = matched_mahalanobis2(&model, &sim.truth)
            .into_iter()
            .filter(|(_, m2)| *m2 > 7.81)
            .map(|(id, _)| id)
            .collect();
        assert!(
            outside.is_empty(),
            "seed {seed}: outside their 95 % ellipsoids: {outside:?}"
        );
        // Retracted instead: the contact lost and gained again.
        let (_, seen, restarts) = outcome(false);
        assert!(
            restarts == 0 && seen.spurious.len() >= 2,
            "seed {seed}, retracted: {seen:?}"
        );
        checked += 1;
    }
    assert_eq!(checked, 2);
}
