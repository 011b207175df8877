//! End-to-end regression guard of the automatic pipeline on the contact-loss scenario
//! (free → v-f → e-f → v-f → free → v-f on the wall) and on `cube_in_corner` (issue 4's
//! own 20 seeds, `cube_in_corner_sequence_is_recognised`), against the simulator's truth:
//! the CF sequence with a contact gain, a contact loss and a free-space gap, the
//! paper's e-f reduction (8 parameters), and the transition times.
//!
//! The first 20 seeds, each transition at most 6 samples after its transient, on all
//! of them (seed 13 missed until `EngineConfig::known_face_tolerance`, see below).

use polyfeat::compile::load_library;
use polyfeat::engine::report::SegmentKind;
use polyfeat::engine::{run, EngineConfig, SecondStart, TransientDecision};
use polyfeat::library::LoadOptions;
use polyfeat::sim::{scenario, simulate};
use std::path::Path;

///
/// Seed 13 was the one miss from the friction model's central differences
/// (`EngineConfig::friction_lookahead`) until `EngineConfig::known_face_tolerance`:
/// its e-f model was selected with v2 on the wrong side of v1 along the edge (x =
/// 143 mm where the truth is −125 mm), where it would have to pull (its wrench
/// coordinate about −330 N); the NMSKF then carried no load on v2, and a third floor
/// contact was gained 190 samples later. Along the edge the wrench leaves the
/// vertex's place free but for the friction moments, and those were taken at a
/// linearisation point far from the floor (the new contact's initial fit). The new
/// vertex now starts where its line of action meets the floor
/// (`a_new_contact_on_a_known_face_starts_on_it`).
#[test]
fn contact_loss_sequence_is_recognised() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let cfg = EngineConfig::from_library(&lib);
    let mut checked = 0;
    let mut missed: Vec<String> = Vec::new();
    let seeds: Vec<u64> = (0..20).collect();
    for &seed in &seeds {
        let sim = simulate(&scenario("contact_loss").unwrap(), seed).unwrap();
        let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
        // Recognised: consecutive segments of the same formation merged, transients out.
        let mut seq: Vec<(String, usize, usize)> = Vec::new();
        for s in out
            .model
            .segments
            .iter()
            .filter(|s| s.kind != SegmentKind::Transient)
        {
            match seq.last_mut() {
                Some(last) if last.0 == s.formation => {}
                _ => seq.push((s.formation.clone(), s.start, s.parameters)),
            }
        }
        checked += 1;
        let names: Vec<&str> = seq.iter().map(|s| s.0.as_str()).collect();
        let want = [
            "free",
            "vertex_face",
            "edge_face",
            "vertex_face",
            "free",
            "vertex_face",
        ];
        if names != want {
            missed.push(format!("seed {seed}: {names:?}"));
            continue;
        }
        if seq[2].2 != 8 {
            missed.push(format!("seed {seed}: e-f with {} parameters", seq[2].2));
            continue;
        }
        // Truth: the start of each change of contacts (transient included) and the
        // first sample after its transient.
        let mut truth: Vec<(usize, usize)> = Vec::new();
        let mut prev: Option<&Vec<polyfeat::sim::TruthContact>> = None;
        for s in &sim.truth.segments {
            if prev != Some(&s.contacts) {
                let settled = sim.truth.settled(s.start);
                truth.push((s.start, settled));
            }
            prev = Some(&s.contacts);
        }
        assert_eq!(truth.len(), seq.len(), "seed {seed}");
        // Issue 4: each transition recognised at most 6 samples after the true one's
        // transient (and not before the SNIS window that detects it).
        for (i, ((t, settled), s)) in truth.iter().zip(&seq).enumerate().skip(1) {
            if !(s.1 + cfg.snis_window >= *t && s.1 <= settled + 6) {
                missed.push(format!(
                    "seed {seed}: transition {i} at {} vs true {t} (transient until {settled})",
                    s.1
                ));
            }
        }
    }
    assert_eq!(checked, seeds.len());
    assert!(missed.is_empty(), "{missed:#?}");
}

/// Issue 4 on `cube_in_corner`, seeds 0–19, no manual input: the recognised sequence
/// is v-f, e-f, f-f, f-f + v-f, f-f + 2 v-f after free space; every transition is
/// decided by the pipeline (its `transition` decision) from the SNIS window before the
/// true change to 6 samples after the true transient, with that CF recognised; no
/// false transition stays (`compare::transitions_seen` finds no spurious CF change:
/// false alarms resolved as the same CF are fine); and CF1–CF4 get the paper's H1
/// parameter counts (V-B: 7, 8, 10, 15). Measured: all 20 seeds since the pose rows'
/// window (`EngineConfig::pose_row_window`); without it 16 (seeds 0 and 16 took a
/// spurious gain, seeds 3 and 10 another CF4 reduction). Since
/// `EngineConfig::known_face_tolerance` seed 3 needs `restart_wald_quantile` (see
/// `a_consistent_reduction_stuck_below_the_unreduced_model_is_projected_again`) or the
/// second start of `EngineConfig::second_start`.
#[test]
fn cube_in_corner_sequence_is_recognised() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let cfg = EngineConfig::from_library(&lib);
    let want = [
        "free",
        "vertex_face",
        "edge_face",
        "face_face",
        "face_face_vertex",
        "face_face_edge",
    ];
    let mut failed: Vec<String> = Vec::new();
    let mut checked = 0;
    for seed in 0..20u64 {
        let sim = simulate(&scenario("cube_in_corner").unwrap(), seed).unwrap();
        let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
        checked += 1;
        let mut seq: Vec<(String, usize)> = Vec::new();
        for s in out
            .model
            .segments
            .iter()
            .filter(|s| s.kind != SegmentKind::Transient)
        {
            if seq.last().map(|l| &l.0) != Some(&s.formation) {
                seq.push((s.formation.clone(), s.parameters));
            }
        }
        let names: Vec<&str> = seq.iter().map(|s| s.0.as_str()).collect();
        if names != want {
            failed.push(format!("seed {seed}: {names:?}"));
            continue;
        }
        let counts: Vec<usize> = seq[1..5].iter().map(|s| s.1).collect();
        if counts != [7, 8, 10, 15] {
            failed.push(format!("seed {seed}: CF1–CF4 with {counts:?} parameters"));
        }
        let seen = polyfeat::compare::transitions_seen(&out.model, &sim.truth, cfg.snis_window);
        if !seen.spurious.is_empty() {
            failed.push(format!(
                "seed {seed}: spurious CF changes at {:?}",
                seen.spurious
            ));
        }
        assert_eq!(
            seen.transitions.len(),
            5,
            "seed {seed}: the scenario's transitions"
        );
        for &(t, hit) in &seen.transitions {
            let settled = sim.truth.settled(t);
            let decided = out.model.decisions.iter().any(|d| {
                d.what == "transition" && d.sample + cfg.snis_window >= t && d.sample <= settled + 6
            });
            if hit.is_none() || !decided {
                failed.push(format!(
                    "seed {seed}: the transition at {t} (transient until {settled}) not decided in time"
                ));
            }
        }
    }
    assert_eq!(checked, 20);
    assert!(failed.is_empty(), "{failed:#?}");
}

/// New features are numbered in the order they are touched: the gain candidates of a
/// detection that turns out a false alarm (or another transition) do not spend ids,
/// so the vertices of a run are `v1, v2, …` without gaps and every vertex id names a
/// contact. Checked on contact-loss and cube runs, which include false alarms.
#[test]
fn feature_ids_are_consecutive_across_false_alarms() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let cfg = EngineConfig::from_library(&lib);
    let mut false_alarms = 0;
    let mut runs = 0;
    let cases = (0..20u64)
        .map(|s| ("contact_loss", s))
        .chain([("cube_in_corner", 3)]);
    for (name, seed) in cases {
        let sim = simulate(&scenario(name).unwrap(), seed).unwrap();
        let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
        false_alarms += out
            .model
            .decisions
            .iter()
            .filter(|d| d.what == "false-alarm")
            .count();
        let mut seen: Vec<String> = Vec::new();
        for s in &out.model.segments {
            for c in &s.contacts {
                if !seen.contains(&c.vertex) {
                    seen.push(c.vertex.clone());
                }
            }
        }
        let expected: Vec<String> = (1..=seen.len()).map(|i| format!("v{i}")).collect();
        assert_eq!(
            seen, expected,
            "{name} seed {seed}: vertex ids in order of contact"
        );
        let mut ids: Vec<String> = out
            .model
            .object_vertices
            .iter()
            .map(|v| v.id.clone())
            .collect();
        ids.sort();
        let mut want = expected.clone();
        want.sort();
        assert_eq!(ids, want, "{name} seed {seed}: reported vertices");
        runs += 1;
    }
    assert_eq!(runs, 21);
    assert!(
        false_alarms > 0,
        "no false alarm in these runs: the test does not exercise the candidates' naming"
    );
}

/// The reported covariances cover the simulator's truth (issue 4: the 2σ must be
/// right): over 20 contact-loss seeds, each final vertex and face error lies inside
/// the 95 % ellipsoid of its covariance (Mahalanobis² ≤ χ²₀.₉₅(3) = 7.81) on at least
/// 17 of the 20 seeds, and is matched on all of them (a calibrated covariance fails
/// that with probability 1.6 %). This holds
/// for `v2` too, whose position along the edge it shares with `v1` no pose ever
/// reveals (the edge stays on the floor): its reported uncertainty there must be
/// large, not the centimetre the measured poses' scatter lends the pose equations.
#[test]
fn reported_covariances_cover_the_truth() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let cfg = EngineConfig::from_library(&lib);
    let mut inside: std::collections::BTreeMap<String, (usize, usize)> = Default::default();
    for seed in 0..20u64 {
        let sim = simulate(&scenario("contact_loss").unwrap(), seed).unwrap();
        let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
        for (id, m2) in polyfeat::compare::matched_mahalanobis2(&out.model, &sim.truth) {
            let c = inside.entry(id).or_default();
            c.0 += usize::from(m2 <= 7.81);
            c.1 += 1;
        }
    }
    // Every feature the scenario touches, on every seed (seed 13's v2, taken on the
    // wrong side of v1 before `EngineConfig::known_face_tolerance`, matched no true
    // vertex).
    let ids: Vec<&str> = inside.keys().map(|k| k.as_str()).collect();
    assert_eq!(ids, ["f1", "f2", "v1", "v2", "v4"]);
    for (id, (ok, n)) in &inside {
        assert_eq!(*n, 20, "{id} matched on {n} seeds");
        assert!(
            *ok >= 17,
            "{id}: inside its 95 % ellipsoid on {ok} of {n} seeds"
        );
    }
}

/// An alarm raised by a wrong hypothesis, not by a change of contacts, is a false
/// alarm with a switch (IV-C step 5), not a contact loss. A gained contact taken at
/// first for an existing vertex (at rest, just after the gain, the evidence cannot yet
/// tell) makes the same CF inconsistent when the SNIS fires later; the pipeline used
/// to declare a contact lost then (and regain it: three spurious changes on
/// `tilted_box` seed 6, when its settings were taken per sample at 25 Hz). Re-selected
/// on the snapshot, the same CF's models change and the window is consistent: the
/// recognised contact sets follow the simulator's truth. On `tilted_box` seeds 25 and
/// 62 the third floor contact is first taken as `v3 = v2` and switched to the new
/// vertex (TR2-H1) at a false alarm (measured; the only two of seeds 0–99 that take a
/// wrong model first. Seeds 6 and 24, on which this test was first written, take the
/// right model first since the friction model's central differences,
/// `EngineConfig::friction_lookahead`, and seed 18, whose wall contact was first
/// `v4 = v1`, since the pose rows' window, `EngineConfig::pose_row_window`). The
/// decisions after transients at rest
/// (`TransientDecision::AtRest`, the default since session 23) judge these gains on
/// the window right after their transient and take the new vertex at once, so the
/// switch is tested with the SNIS's decisions alone. So is it with the guard against a
/// contact counted twice off (`EngineConfig::duplicate_tolerance`): `v3 = v2` on a
/// copy of the floor is that, and with the guard seed 62 takes the new vertex without
/// a switch (its contact sets still follow the truth: checked below).
#[test]
fn a_wrong_hypothesis_is_switched_not_taken_for_a_contact_loss() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let guarded = EngineConfig {
        decide_after_transient: TransientDecision::Never,
        ..EngineConfig::from_library(&lib)
    };
    let cfg = EngineConfig {
        duplicate_tolerance: 0.0,
        ..guarded
    };
    let mut checked = 0;
    for (seed, cfg, switch) in [(25, &cfg, true), (62, &cfg, true), (62, &guarded, false)] {
        let sim = simulate(&scenario("tilted_box").unwrap(), seed).unwrap();
        let out = run(&lib, cfg, &sim.samples, &mut |_| {}).unwrap();
        // The number of contacts of each recognised formation, repeats merged, against
        // the truth's.
        let mut got: Vec<usize> = Vec::new();
        for s in out
            .model
            .segments
            .iter()
            .filter(|s| s.kind != SegmentKind::Transient)
        {
            if got.last() != Some(&s.contacts.len()) {
                got.push(s.contacts.len());
            }
        }
        let mut want: Vec<usize> = Vec::new();
        for s in &sim.truth.segments {
            if want.last() != Some(&s.contacts.len()) {
                want.push(s.contacts.len());
            }
        }
        assert_eq!(
            got, want,
            "seed {seed}: contact counts of the recognised CFs"
        );
        // The alarm that used to be a loss: a switch and a false alarm at one sample.
        let switched_alarm = out.model.decisions.iter().any(|d| {
            d.what == "false-alarm"
                && out
                    .model
                    .decisions
                    .iter()
                    .any(|e| e.what == "switch" && e.sample == d.sample)
        });
        if switch {
            assert!(switched_alarm, "seed {seed}: no false alarm with a switch");
        }
        checked += 1;
    }
    assert_eq!(checked, 3);
}

/// A lost contact shows in its own pose equation: a loss is not declared while the
/// vertex stays on its face. On `cube_in_corner` (gains only) seeds 14 and 22 a wrong
/// CF4 model left a contact unloaded in the decomposition, the same CF was
/// inconsistent and a loss consistent, and the pipeline declared a loss and regained
/// the contact a few dozen samples later; the lost EC's pose equation held throughout.
#[test]
fn a_contact_whose_pose_equation_holds_is_not_lost() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let cfg = EngineConfig::from_library(&lib);
    let mut checked = 0;
    for seed in [14, 22] {
        let sim = simulate(&scenario("cube_in_corner").unwrap(), seed).unwrap();
        assert!(
            sim.truth
                .segments
                .windows(2)
                .all(|w| w[1].contacts.len() >= w[0].contacts.len()),
            "the scenario has no loss"
        );
        let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
        let losses: Vec<usize> = out
            .model
            .decisions
            .iter()
            .filter(|d| d.what == "transition" && d.detail.contains("contact loss"))
            .map(|d| d.sample)
            .collect();
        assert!(
            losses.is_empty(),
            "seed {seed}: losses declared at {losses:?}"
        );
        checked += 1;
    }
    assert_eq!(checked, 2);
}

/// A gained contact put at an existing vertex (`v5 = v2`) leaves no new vertex to
/// reduce: a reduction of v5's position would constrain old geometry. On
/// `cube_in_corner` seed 1 (the demo's), "v5 = v2 + v5 at v4's height" used to win
/// CF5: it moved v4 onto v1 and both wall contacts onto the floor's corner line,
/// where the wall's tilt is free, and the wall ended 83° off. Such pairs are not
/// compared; the wall ends within a degree of the truth.
#[test]
fn a_new_contact_at_an_old_vertex_does_not_reduce_old_geometry() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let cfg = EngineConfig::from_library(&lib);
    let sim = simulate(&scenario("cube_in_corner").unwrap(), 1).unwrap();
    let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
    let cf5: Vec<_> = out
        .model
        .segments
        .iter()
        .filter(|s| s.formation == "face_face_edge")
        .collect();
    assert!(!cf5.is_empty(), "CF5 recognised");
    for s in &cf5 {
        for key in s.log_evidence.keys() {
            assert!(
                !(key.starts_with("v5 = v") && key.contains("v5 in the object plane")),
                "compared: {key}"
            );
        }
    }
    let truth = sim.truth.face("f2").expect("the wall");
    let n = nalgebra::Vector3::from(truth.normal);
    let wall = out
        .model
        .environment_faces
        .iter()
        .map(|f| nalgebra::Vector3::from(f.normal).angle(&n).to_degrees())
        .fold(f64::INFINITY, f64::min);
    assert!(wall < 1.0, "the wall is {wall}° off");
}

/// An alarm raised by a wrong early reduction is a false alarm, not a gain. On
/// `cube_rotated_grasp` (the cube held turned 29° about the gripper's z axis) the first
/// window of e-f cannot tell an edge "along `ex`" (false here) from the true models,
/// and the NMSKF, linearised at that reduction's estimate, turns inconsistent a few
/// dozen samples later; a third contact then explained the misfit. Judged also at the
/// unreduced model's linearisation (`EngineConfig::false_alarm_unreduced`), seeds 0–23
/// have spurious CF changes on at most 6 runs and miss at most 14 of the 120 true
/// transitions; without it, more of both. Measured: 3 runs and 8 missed, all on seeds
/// 0–7; with session 21's round-robin order in the Jacobi SVD of the wrench base, which
/// moves the results at rounding level only, 4 and 9; without the judgement 9 and
/// 23–24. (Over seeds 0–7 alone, with the bounds 3 and 8, the test had no margin, and
/// that rounding change failed it.) Measured with the guard against a contact counted
/// twice off (`EngineConfig::duplicate_tolerance`, session 27): with it most of these
/// runs no longer take the degenerate model the misfit led to, and the judgement
/// changes little (3 runs and 6 missed with it, 2 and 5 without; over the 800 runs of
/// `pipeline_seeds -- 40 FIRST`, FIRST = 0, 100, 200, 300, 38 spurious changes and
/// 669 clean runs with it, 42 and 673 without).
#[test]
fn a_wrong_early_reduction_is_not_taken_for_a_contact_gain() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let on = EngineConfig {
        duplicate_tolerance: 0.0,
        ..EngineConfig::from_library(&lib)
    };
    let off = EngineConfig {
        false_alarm_unreduced: false,
        ..on
    };
    let tally = |cfg: &EngineConfig| {
        let (mut spurious_runs, mut missed, mut total) = (0, 0, 0);
        for seed in 0..24 {
            let sim = simulate(&scenario("cube_rotated_grasp").unwrap(), seed).unwrap();
            let out = run(&lib, cfg, &sim.samples, &mut |_| {}).unwrap();
            let seen = polyfeat::compare::transitions_seen(&out.model, &sim.truth, cfg.snis_window);
            spurious_runs += usize::from(!seen.spurious.is_empty());
            missed += seen.transitions.iter().filter(|t| t.1.is_none()).count();
            total += seen.transitions.len();
        }
        (spurious_runs, missed, total)
    };
    let (s_on, m_on, total) = tally(&on);
    let (s_off, m_off, _) = tally(&off);
    assert_eq!(total, 120);
    assert!(
        s_on <= 6 && m_on <= 14,
        "judged unreduced too: {s_on} runs, {m_on} missed"
    );
    assert!(
        s_off > s_on && m_off > m_on,
        "reduced only: {s_off} runs, {m_off} missed (unreduced too: {s_on}, {m_on})"
    );
}

/// Issue 4's measure for the true transition at `t`: a `transition` decision from `m`
/// samples before it to 6 samples after its transient.
fn decided_in_time(
    model: &polyfeat::engine::report::ModelReport,
    truth: &polyfeat::sim::Truth,
    t: usize,
    m: usize,
) -> bool {
    let settled = truth.settled(t);
    model
        .decisions
        .iter()
        .any(|d| d.what == "transition" && d.sample + m >= t && d.sample <= settled + 6)
}

/// `EngineConfig::decide_after_transient`: a contact gained while the object stands
/// still pushes within the static friction of the others, so the SNIS sees the gain
/// only once sliding begins; a decision after each transient at rest puts it to the
/// Bayes factor at once. On `tilted_box` seeds 100–111 (25 Hz, a setting none of the
/// engine's was chosen on), the transitions not detected within 6 samples after
/// their transient (a transition decision from `m` samples before the true one to 6
/// after its transient, with the CF recognised): measured 9 of 48 without the
/// decisions, 1 with them (after the transients at rest, the default, or after
/// every transient), and no spurious CF change in any of the three.
#[test]
fn a_decision_after_each_transient_finds_gains_made_at_rest() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library");
    let on = EngineConfig::from_library(&lib);
    assert_eq!(on.decide_after_transient, TransientDecision::AtRest);
    let off = EngineConfig {
        decide_after_transient: TransientDecision::Never,
        ..on
    };
    let always = EngineConfig {
        decide_after_transient: TransientDecision::Always,
        ..on
    };
    let tally = |cfg: &EngineConfig| {
        let (mut late, mut spurious, mut total) = (0, 0, 0);
        for seed in 100..112 {
            let sim = simulate(&scenario("tilted_box").unwrap(), seed).unwrap();
            let out = run(&lib, cfg, &sim.samples, &mut |_| {}).unwrap();
            let seen = polyfeat::compare::transitions_seen(&out.model, &sim.truth, cfg.snis_window);
            for &(t, hit) in &seen.transitions {
                let decided = decided_in_time(&out.model, &sim.truth, t, cfg.snis_window);
                late += usize::from(!(hit.is_some() && decided));
                total += 1;
            }
            spurious += seen.spurious.len();
        }
        (late, spurious, total)
    };
    let (late_off, spurious_off, total) = tally(&off);
    let (late_on, spurious_on, _) = tally(&on);
    let (late_always, spurious_always, _) = tally(&always);
    // Only the transients at rest: none of the gains a decision after every
    // transient finds is lost.
    assert!(
        late_on <= late_always && spurious_on <= spurious_always,
        "late/spurious: at rest {late_on}/{spurious_on}, after every transient \
         {late_always}/{spurious_always}"
    );
    assert_eq!(total, 48);
    assert!(
        late_on <= 3 && late_off >= 6,
        "late: {late_on} with the decisions, {late_off} without"
    );
    assert!(
        spurious_on <= spurious_off + 1,
        "spurious CF changes: {spurious_on} with, {spurious_off} without"
    );
}

/// `EngineConfig::forced_wrench_test`: in the decision after a transient at rest the
/// same CF is judged on its wrench rows, where a gained contact shows. On
/// `prism_in_corner` the wall contact's force builds up over 1.5 s after its
/// transient, and judged on all its rows the same CF stayed consistent over the
/// window: on seeds 12, 13, 14 and 17 (measured) the wall contact is detected within 6
/// samples after its transient with the wrench rows, and later without them.
#[test]
fn a_decision_after_a_transient_judges_the_same_cf_on_its_wrench_rows() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library");
    let on = EngineConfig::from_library(&lib);
    assert!(on.forced_wrench_test);
    let off = EngineConfig {
        forced_wrench_test: false,
        ..on
    };
    let in_time = |cfg: &EngineConfig| {
        let mut n = 0;
        for seed in [12, 13, 14, 17] {
            let sim = simulate(&scenario("prism_in_corner").unwrap(), seed).unwrap();
            let out = run(&lib, cfg, &sim.samples, &mut |_| {}).unwrap();
            // The wall contact: the last true transition.
            let t = *sim.truth.transitions().last().unwrap();
            let seen = polyfeat::compare::transitions_seen(&out.model, &sim.truth, cfg.snis_window);
            let hit = seen
                .transitions
                .iter()
                .any(|&(tt, h)| tt == t && h.is_some());
            let decided = decided_in_time(&out.model, &sim.truth, t, cfg.snis_window);
            n += usize::from(hit && decided);
        }
        n
    };
    let (n_on, n_off) = (in_time(&on), in_time(&off));
    assert!(
        n_on >= 3 && n_off <= 1,
        "wall contacts detected within 6 samples after their transient: {n_on} of 4 on \
         the wrench rows, {n_off} of 4 on all rows"
    );
}

/// A segment's `log_evidence` lists the models of its CF's last comparison only: log
/// evidences over different data are not Bayes factors. On `tilted_box` seed 0 the
/// primitive `TR3-H1` ends CF4 trailing `v4 = v1` by more than a
/// `EngineConfig::primitive_margin` of 10 nats, so its reductions are not compared at the end;
/// they were listed before with the evidence of their last comparison, about 1000
/// samples earlier and 4770 nats lower, which read as a decisive rejection. On the
/// cube, where `TR3-H1` is selected, its reductions are compared and listed.
#[test]
fn log_evidences_are_those_of_one_comparison() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    // The margin of 10 nats (the default until session 29; TR3-H1 trails by 14 there,
    // within the default's 20).
    let cfg = EngineConfig {
        primitive_margin: 10.0,
        ..EngineConfig::from_library(&lib)
    };
    let cf4 = |name: &str| {
        let sim = simulate(&scenario(name).unwrap(), 0).unwrap();
        let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
        out.model
            .segments
            .iter()
            .rev()
            .find(|s| s.formation == "face_face_vertex")
            .expect("CF4 recognised")
            .clone()
    };
    let tb = cf4("tilted_box");
    let best = tb
        .log_evidence
        .values()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let general = tb.log_evidence["TR3-H1"];
    assert!(
        best - general > cfg.primitive_margin,
        "TR3-H1 trails by {:.1} nats",
        best - general
    );
    let reductions: Vec<&String> = tb
        .log_evidence
        .keys()
        .filter(|k| k.starts_with("TR3-H1 + "))
        .collect();
    assert!(reductions.is_empty(), "listed: {reductions:?}");
    let cube = cf4("cube_in_corner");
    assert!(
        cube.hypothesis.starts_with("v4 on the edge"),
        "{}",
        cube.hypothesis
    );
    let listed = cube
        .log_evidence
        .keys()
        .filter(|k| k.starts_with("TR3-H1 + "))
        .count();
    assert!(
        listed >= 3,
        "{listed} reductions of TR3-H1 listed on the cube"
    );
}

/// Segments of `model` whose selected model counts one contact twice: two v-f
/// contacts whose vertices, as estimated at the segment's end, lie within `frac · l`
/// of each other, on faces whose unit normals differ by less than `frac` and whose
/// offsets differ by less than `frac · l` (read off the reported features, not the
/// engine's own test).
fn segments_with_a_contact_twice(
    model: &polyfeat::engine::report::ModelReport,
    frac: f64,
    l: f64,
) -> usize {
    let dist = |a: &[f64; 3], b: &[f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    model
        .segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Contact)
        .filter(|s| {
            let Some(fs) = &s.features else { return false };
            let vertex = |id: &str| fs.object_vertices.iter().find(|v| v.id == id);
            let face = |id: &str| fs.environment_faces.iter().find(|f| f.id == id);
            let c: Vec<_> = s
                .contacts
                .iter()
                .filter(|c| c.ty == "v-f")
                .filter_map(|c| Some((vertex(&c.vertex)?, face(&c.face)?)))
                .collect();
            c.iter().enumerate().any(|(i, (va, fa))| {
                c[i + 1..].iter().any(|(vb, fb)| {
                    dist(&va.position, &vb.position) < frac * l
                        && dist(&fa.normal, &fb.normal) < frac
                        && (fa.offset - fb.offset).abs() < frac * l
                })
            })
        })
        .count()
}

/// `EngineConfig::duplicate_tolerance`: on `cube_rotated_grasp` (the box hypotheses
/// along `ex` and `ey` false) an NMSKF linearised at a false early reduction of e-f
/// can collapse the second contact onto the first (`v2` 0.1 mm from `v1`, on a copy
/// of the floor), and the unreduced model then wins its Bayes factor by hundreds of
/// nats; the CF behaves as one contact and the moments about the true edge raise
/// alarms that end in spurious CF changes. Seeds 120–139, measured: without the
/// guard 11 spurious changes and 11 true transitions missed, and a contact counted
/// twice in the reported models of 4 runs; with it none of these (every transition
/// found, 99 of 100 within 6 samples after their transients).
#[test]
fn a_contact_counted_twice_is_not_selected() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let on = EngineConfig::from_library(&lib);
    let off = EngineConfig {
        duplicate_tolerance: 0.0,
        ..on
    };
    let l = on.prior.length_scale;
    let tally = |cfg: &EngineConfig| {
        let (mut spurious, mut missed, mut twice, mut total) = (0, 0, 0, 0);
        for seed in 120..140 {
            let sim = simulate(&scenario("cube_rotated_grasp").unwrap(), seed).unwrap();
            let out = run(&lib, cfg, &sim.samples, &mut |_| {}).unwrap();
            let seen = polyfeat::compare::transitions_seen(&out.model, &sim.truth, cfg.snis_window);
            spurious += seen.spurious.len();
            missed += seen.transitions.iter().filter(|t| t.1.is_none()).count();
            total += seen.transitions.len();
            twice += usize::from(segments_with_a_contact_twice(&out.model, 0.01, l) > 0);
        }
        (spurious, missed, twice, total)
    };
    let (s_on, m_on, d_on, total) = tally(&on);
    let (s_off, m_off, d_off, _) = tally(&off);
    assert_eq!(total, 100);
    assert!(
        s_on <= 2 && m_on <= 2 && d_on == 0,
        "with the guard: {s_on} spurious, {m_on} missed, {d_on} runs with a contact twice"
    );
    assert!(
        d_off >= 3 && s_off >= s_on + 5,
        "without the guard: {s_off} spurious, {m_off} missed, {d_off} runs with a contact twice"
    );
}

/// `EngineConfig::known_face_tolerance`: on `contact_loss` seeds 13, 234 and 237 the
/// e-f vertex `v2` was first fitted on its line of action near the gripper origin's
/// height, 30–40 cm off the floor. The friction directions taken there moved it to the
/// wrong side of `v1` along the edge, where the sign constraint only pushes it
/// further out (seed 234: +0.28 m, truth −0.125 m), and a spurious third floor
/// contact followed on each seed (measured). Started where its line of action meets
/// the floor, `v2` stays on the side of the truth, and each run is recognised without
/// a spurious change.
#[test]
fn a_new_contact_on_a_known_face_starts_on_it() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let on = EngineConfig::from_library(&lib);
    let off = EngineConfig {
        known_face_tolerance: 0.0,
        ..on
    };
    let mut checked = 0;
    for seed in [13u64, 234, 237] {
        let sim = simulate(&scenario("contact_loss").unwrap(), seed).unwrap();
        let mut sides = Vec::new();
        let mut spurious = Vec::new();
        for (with_it, cfg) in [(false, &off), (true, &on)] {
            let out = run(&lib, cfg, &sim.samples, &mut |_| {}).unwrap();
            let seen = polyfeat::compare::transitions_seen(&out.model, &sim.truth, cfg.snis_window);
            spurious.push(seen.spurious.len());
            let m = polyfeat::compare::match_features(&out.model, &sim.truth);
            let pos = |truth_id: &str| {
                let id = m.vertices.get(truth_id)?;
                let v = out.model.object_vertices.iter().find(|v| &v.id == id)?;
                Some(nalgebra::Vector3::from(v.position))
            };
            let t = |id: &str| nalgebra::Vector3::from(sim.truth.vertex(id).unwrap().position);
            // The side of v1 along the true edge on which the estimated v2 lies.
            let side = match (pos("v1"), pos("v2")) {
                (Some(a), Some(b)) => (b - a).dot(&(t("v2") - t("v1"))),
                _ => f64::NAN,
            };
            sides.push(side);
            if with_it {
                assert!(
                    seen.transitions.iter().all(|t| t.1.is_some()),
                    "seed {seed}: a transition missed"
                );
            }
        }
        assert!(
            spurious[0] >= 1,
            "seed {seed} without the start on the floor: {spurious:?}"
        );
        assert_eq!(spurious[1], 0, "seed {seed}: spurious changes with it");
        assert!(
            sides[1] > 0.0,
            "seed {seed}: v2 on the wrong side of v1 ({sides:?})"
        );
        checked += 1;
    }
    assert_eq!(checked, 3);
}

/// `EngineConfig::restart_wald_quantile`: on `cube_in_corner` seed 3 the CF4
/// reduction "v4 on the edge through v1 along ez" (true in the simulator: the cube's
/// vertical edge) is satisfied by the unreduced model's estimate, yet its projection
/// from the CF's last estimate converged 110 nats below that model. Without the
/// second start from the unreduced estimate CF4 keeps 17 parameters; with it the
/// paper's 15 (V-B).
#[test]
fn a_consistent_reduction_stuck_below_the_unreduced_model_is_projected_again() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    // The second start from the NMSKF mean at transitions finds the optimum too: off
    // here, to see the restart alone.
    let on = EngineConfig {
        second_start: SecondStart::Unconverged,
        ..EngineConfig::from_library(&lib)
    };
    let off = EngineConfig {
        restart_wald_quantile: 0.0,
        ..on
    };
    let sim = simulate(&scenario("cube_in_corner").unwrap(), 3).unwrap();
    let mut counts = Vec::new();
    for cfg in [&off, &on] {
        let out = run(&lib, cfg, &sim.samples, &mut |_| {}).unwrap();
        let cf4: Vec<usize> = out
            .model
            .segments
            .iter()
            .filter(|s| s.kind != SegmentKind::Transient && s.formation == "face_face_vertex")
            .map(|s| s.parameters)
            .collect();
        counts.push(cf4.last().copied());
    }
    assert_eq!(counts[1], Some(15), "with the second start: {counts:?}");
    assert_ne!(
        counts[0],
        Some(15),
        "without it (the case this guards): {counts:?}"
    );
}

/// `EngineConfig::second_start`: every model compared after a detection is projected
/// from the CF's last estimate and from the unlifted NMSKF mean, the better kept. On
/// `cube_in_corner` seed 100 and `cube_rotated_grasp` seed 23 the projections from
/// the last estimate alone (`SecondStart::Unconverged`, the default until session 29)
/// took the CF4 and CF5 gains late, with two spurious CF changes; with the second
/// start the runs are clean (found against the simulator's truth).
#[test]
fn models_compared_at_a_detection_are_projected_from_the_nmskf_mean_too() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let on = EngineConfig::from_library(&lib);
    assert_eq!(on.second_start, SecondStart::Transitions, "the default");
    let off = EngineConfig {
        second_start: SecondStart::Unconverged,
        ..on
    };
    let mut checked = 0;
    for (name, seed) in [("cube_in_corner", 100u64), ("cube_rotated_grasp", 23)] {
        let sim = simulate(&scenario(name).unwrap(), seed).unwrap();
        let mut spurious = Vec::new();
        for cfg in [&off, &on] {
            let out = run(&lib, cfg, &sim.samples, &mut |_| {}).unwrap();
            let seen = polyfeat::compare::transitions_seen(&out.model, &sim.truth, cfg.snis_window);
            spurious.push(seen.spurious.len());
            if cfg.second_start == SecondStart::Transitions {
                assert!(
                    seen.transitions.iter().all(|t| t.1.is_some()),
                    "{name} seed {seed}: a transition missed"
                );
            }
        }
        assert!(spurious[0] >= 1, "{name} seed {seed} without: {spurious:?}");
        assert_eq!(spurious[1], 0, "{name} seed {seed} with the second start");
        checked += 1;
    }
    assert_eq!(checked, 2);
}

/// `EngineConfig::selection_margin` and `primitive_margin`: on `tilted_box` (the
/// scenario no setting was chosen on) CF4's wall contact is v4, on the vertical
/// edge through v1 12 cm below it, and no motion of f-f + v-f tells the contact's
/// height along the floor normal (V-B: the pose moves it at one height; the floor's
/// normal forces absorb the wrench's). `v4 = v1` then beats the true edge model by
/// about 2 nats, and pins the skew wall through v1's trace, 14 mm off the true wall
/// where the covariance allows 1 mm. Selecting, of the models within 3 nats of the
/// best, the most general at the comparison that closes a CF, with the general
/// primitive's reductions compared within 20 nats, the wall is covered by its 95 %
/// ellipsoid on most seeds (against the simulator's truth).
#[test]
fn a_reduction_the_evidence_cannot_tell_is_not_taken_for_knowledge() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let on = EngineConfig::from_library(&lib);
    let off = EngineConfig {
        selection_margin: 0.0,
        primitive_margin: 10.0,
        ..on
    };
    let mut covered = [0usize; 2];
    let mut checked = 0;
    for seed in 0..10u64 {
        let sim = simulate(&scenario("tilted_box").unwrap(), seed).unwrap();
        for (k, cfg) in [&off, &on].into_iter().enumerate() {
            let out = run(&lib, cfg, &sim.samples, &mut |_| {}).unwrap();
            let wall = polyfeat::compare::matched_mahalanobis2(&out.model, &sim.truth)
                .into_iter()
                .find(|(id, _)| id == "f2");
            let Some((_, m2)) = wall else {
                continue;
            };
            covered[k] += usize::from(m2 <= 7.81);
        }
        checked += 1;
    }
    assert_eq!(checked, 10);
    assert!(covered[0] <= 3, "without: the wall covered on {covered:?}");
    assert!(covered[1] >= 8, "with: the wall covered on {covered:?}");
}
