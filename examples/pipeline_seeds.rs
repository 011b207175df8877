//! The automatic pipeline over many seeds of the built-in scenarios, against the
//! simulator's truth: per run the recognised CF sequence, the true transitions missed
//! and the spurious CF changes (as `polyfeat demo` reports them, see
//! [`polyfeat::compare::transitions_seen`]), and the wall time of `engine::run`.
//!
//! `cargo run --release --example pipeline_seeds [-- SEEDS [FIRST]] [--dense N]
//! [--acceleration K|none] [--scenario NAME] [--sim-friction MU]
//! [--decide-after-transient never|rest|always] [--forced-wrench-test true|false]
//! [--project-pose true|false] [--pose-row-window H] [--sign-update equality|moment]
//! [--noise-times K] [--rate HZ] [--wrench-information RHO] [--max-iterations N]
//! [--primitive-margin NATS] [--duplicate-tolerance FRAC] [--known-face-tolerance FRAC]
//! [--restart-wald-quantile Q] [--second-start unconverged|transitions|always]
//! [--selection-margin NATS] [--retract-redundant-gains true|false]
//! [--restart-refused-retractions true|false]
//! [--false-alarm-unreduced true|false]`:
//! SEEDS seeds from
//! FIRST (defaults 20 and 0), with the engine's dense re-linearisation and the
//! projection's geodesic acceleration set (defaults: the engine's), one scenario only,
//! the simulator's friction coefficient instead of the scenario's (the engine keeps
//! its own: with `0`, what remains wrong is not the friction model's), the pose rows
//! on the contact manifold, the half-width of the pose rows' window, the sign
//! constraints' update, and K times the paper's
//! sensor noise in the simulator, told to the engine, the scenario resampled to
//! another rate (the engine folds its settings back), the weight of the wrench
//! information in the evidence (`EngineConfig::wrench_information`), the IEKF's
//! iteration cap (`ProjectionConfig::max_iterations`), the margin within which a
//! trailing primitive model's reductions are compared (`EngineConfig::primitive_margin`)
//! the tolerance of a contact counted twice (`EngineConfig::duplicate_tolerance`,
//! 0 for none), that of a known face a new contact starts on
//! (`EngineConfig::known_face_tolerance`, 0 for none), the χ² probability below which
//! a reduction is projected again from the unreduced estimate
//! (`EngineConfig::restart_wald_quantile`, 0 for never), when a projection is also
//! started from the NMSKF mean (`EngineConfig::second_start`), the margin within which
//! the most general model is selected when a CF closes
//! (`EngineConfig::selection_margin`), whether a gain retraction that the window
//! refutes starts the contact again (`EngineConfig::restart_refused_retractions`) and
//! whether
//! false alarms are
//! judged at the unreduced estimate too (`EngineConfig::false_alarm_unreduced`).
//! On the cube, each run's Fig. 5 rows beyond χ²(1)'s 99 % point are listed after the
//! run's line, and with the environment variable `OUTLIERS` set so are its features
//! outside their 95 % ellipsoid. A true
//! transition counts as found in time when its CF is recognised at most `LATE` samples
//! after it (the transients here last 2–18 samples, and issue 4 asks for 6 after the
//! transient); a clean run finds every transition in time with no spurious change. The
//! stricter count is issue 4's own: a `transition` decision (taken at the SNIS alarm)
//! from `m` samples before the true transition to 6 samples after its transient, with
//! the CF recognised. For
//! `cube_in_corner` it also counts the runs whose first four transitions are found in
//! time with the paper's H1 parameter counts (V-B: 7, 8, 10, 15), and, per parameter
//! of the paper's Fig. 5, how often the final estimate beats the paper's error and the
//! mean of (error/σ)² against its χ² band (the calibration of the reported 2σ).
//! For every scenario it lists, per true face and vertex touched (matched to the
//! estimated ones by their contacts, [`polyfeat::compare::match_features`]), the
//! median final error and the seeds whose error lies inside the 95 % ellipsoid of the
//! reported covariance (3 degrees of freedom each). `tilted_box` (25 Hz, an
//! off-centre box, a tilted floor and a skew wall) is the scenario none of the
//! engine's settings was chosen on; `cube_rotated_grasp` (the cube held turned 29°
//! about the gripper's z axis, so the library's box hypotheses along `ex` and `ey` are
//! false) tests the hypothesis selection where the library's assumptions fail.

use polyfeat::compare::{fig5_rows, mahalanobis2, match_features, transitions_seen};
use polyfeat::compile::load_library;
use polyfeat::engine::report::SegmentKind;
use polyfeat::engine::{run, EngineConfig, SecondStart, TransientDecision};
use polyfeat::library::LoadOptions;
use polyfeat::sim::{scenario, simulate};
use std::path::Path;
use std::time::Instant;

/// Largest delay (samples) of a transition found in time.
const LATE: usize = 24;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    // `--dense N` and `--acceleration K|none` set the engine's dense re-linearisation
    // and the projection's geodesic acceleration; the positional arguments are SEEDS
    // and FIRST.
    let mut cfg_args: Vec<(String, String)> = Vec::new();
    let mut positional = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.strip_prefix("--") {
            Some(flag) => cfg_args.push((flag.to_string(), it.next().cloned().unwrap_or_default())),
            None => positional.push(a.clone()),
        }
    }
    let seeds: u64 = positional
        .first()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    // The first seed (default 0): a range no earlier choice was made on checks a
    // change for what it does beyond the seeds it was judged on.
    let first: u64 = positional.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let mut lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("the shipped library loads");
    let mut cfg = EngineConfig::from_library(&lib);
    let mut only: Option<String> = None;
    let mut sim_friction: Option<f64> = None;
    // `--noise-times K`: the simulator's sensor noise K times the paper's, told to the
    // engine (`EngineConfig::sensor_noise`).
    let mut noise_times: Option<f64> = None;
    // `--rate HZ`: the scenario resampled to HZ (`Scenario::at_rate`).
    let mut rate: Option<f64> = None;
    for (flag, value) in &cfg_args {
        match flag.as_str() {
            "dense" => cfg.dense_relinearisation = value.parse().expect("--dense N"),
            "acceleration" => cfg.projection.geodesic_acceleration = value.parse().ok(),
            "primitive-margin" => {
                cfg.primitive_margin = value.parse().expect("--primitive-margin NATS")
            }
            "max-iterations" => {
                cfg.projection.max_iterations = value.parse().expect("--max-iterations N")
            }
            "scenario" => only = Some(value.clone()),
            "sim-friction" => sim_friction = Some(value.parse().expect("--sim-friction MU")),
            "friction-at-rest" => {
                cfg.friction_at_rest = match value.as_str() {
                    "disk" => polyfeat::filter::nmskf::FrictionAtRest::Disk,
                    "circle" => polyfeat::filter::nmskf::FrictionAtRest::Circle,
                    _ => panic!("--friction-at-rest disk|circle"),
                }
            }
            "friction-load-cap" => {
                cfg.friction_load_cap = value.parse().expect("--friction-load-cap true|false")
            }
            "forced-wrench-test" => {
                cfg.forced_wrench_test = value.parse().expect("--forced-wrench-test true|false")
            }
            "retract-redundant-gains" => {
                cfg.retract_redundant_gains =
                    value.parse().expect("--retract-redundant-gains true|false")
            }
            "restart-refused-retractions" => {
                cfg.restart_refused_retractions =
                    value.parse().expect("--restart-refused-retractions true|false")
            }
            "project-pose" => cfg.project_pose = value.parse().expect("--project-pose true|false"),
            "pose-factor" => cfg.pose_factor = value.parse().expect("--pose-factor F"),
            "wrench-factor" => cfg.wrench_factor = value.parse().expect("--wrench-factor F"),
            "wrench-information" => {
                cfg.wrench_information = value.parse().expect("--wrench-information RHO")
            }
            "false-alarm-unreduced" => {
                cfg.false_alarm_unreduced =
                    value.parse().expect("--false-alarm-unreduced true|false")
            }
            "duplicate-tolerance" => {
                cfg.duplicate_tolerance = value.parse().expect("--duplicate-tolerance FRAC")
            }
            "selection-margin" => {
                cfg.selection_margin = value.parse().expect("--selection-margin NATS")
            }
            "second-start" => {
                cfg.second_start = match value.as_str() {
                    "unconverged" => SecondStart::Unconverged,
                    "transitions" => SecondStart::Transitions,
                    "always" => SecondStart::Always,
                    _ => panic!("--second-start unconverged|transitions|always"),
                }
            }
            "restart-wald-quantile" => {
                cfg.restart_wald_quantile = value.parse().expect("--restart-wald-quantile Q")
            }
            "known-face-tolerance" => {
                cfg.known_face_tolerance = value.parse().expect("--known-face-tolerance FRAC")
            }
            "pose-row-window" => {
                cfg.pose_row_window = value.parse().expect("--pose-row-window H")
            }
            "noise-times" => noise_times = Some(value.parse().expect("--noise-times K")),
            "rate" => rate = Some(value.parse().expect("--rate HZ")),
            "sign-update" => {
                cfg.sign_update = match value.as_str() {
                    "equality" => polyfeat::filter::nmskf::SignUpdate::Equality,
                    "moment" => polyfeat::filter::nmskf::SignUpdate::MomentMatching,
                    _ => panic!("--sign-update equality|moment"),
                }
            }
            "decide-after-transient" => {
                cfg.decide_after_transient = match value.as_str() {
                    "never" | "false" => TransientDecision::Never,
                    "rest" => TransientDecision::AtRest,
                    "always" | "true" => TransientDecision::Always,
                    _ => panic!("--decide-after-transient never|rest|always"),
                }
            }
            "without-assumption" => {
                lib.exclude_assumptions(std::slice::from_ref(value))
                    .expect("--without-assumption NAME: an assumption of the library");
            }
            _ => panic!(
                "unknown option --{flag} (--dense N, --acceleration K|none, --scenario NAME, \
                 --sim-friction MU, --without-assumption NAME, --friction-at-rest disk|circle, \
                 --friction-load-cap true|false, --decide-after-transient never|rest|always, --forced-wrench-test true|false, \
                 --project-pose true|false, --pose-row-window H, --noise-times K, \
                 --pose-factor F, --wrench-factor F, --wrench-information RHO, --max-iterations N, --primitive-margin NATS, \
                 --duplicate-tolerance FRAC, --false-alarm-unreduced true|false, --sign-update equality|moment, --rate HZ)"
            ),
        }
    }
    // K times the paper's sensor (`Noise::default`), told to the engine once.
    let told_noise = noise_times.map(|k| {
        let p = polyfeat::sim::Noise::default();
        polyfeat::sim::Noise {
            force: p.force * k,
            torque: p.torque * k,
            position: p.position * k,
            orientation: p.orientation * k,
        }
    });
    if let Some(n) = told_noise {
        cfg.sensor_noise = n.model();
    }
    for name in [
        "contact_loss",
        "cube_in_corner",
        "tilted_box",
        "cube_rotated_grasp",
        "prism_in_corner",
    ] {
        if only.as_deref().is_some_and(|o| o != name) {
            continue;
        }
        let (mut matched, mut in_time, mut total, mut spurious, mut clean, mut h1) =
            (0, 0, 0, 0, 0, 0);
        // Issue 4's own measure: the transition detected (a `transition` decision, at
        // the SNIS alarm) at most 6 samples after the true transient, its CF recognised.
        let mut strict = 0;
        let mut times = Vec::new();
        // Per Fig. 5 parameter: (seeds estimated, error below the paper's, (error/σ)²
        // per seed).
        let mut fig5: Vec<(&'static str, usize, usize, Vec<f64>)> = Vec::new();
        let mut feats: Vec<FeatureStats> = Vec::new();
        for seed in first..first + seeds {
            let mut sc = scenario(name).expect("built-in");
            if let Some(mu) = sim_friction {
                sc = sc.with_friction(mu);
            }
            if let Some(r) = rate {
                sc = sc.at_rate(r).expect("--rate HZ: a positive rate");
            }
            if let Some(n) = told_noise {
                sc = sc.with_noise(n);
            }
            let sim = simulate(&sc, seed).expect("simulates");
            let t0 = Instant::now();
            let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).expect("runs");
            let dt = t0.elapsed().as_secs_f64();
            times.push(dt);
            let model = &out.model;
            let seen = transitions_seen(model, &sim.truth, cfg.snis_window);
            let timely = |t: &(usize, Option<usize>)| t.1.is_some_and(|s| s <= t.0 + LATE);
            let hits = seen.transitions.iter().filter(|t| t.1.is_some()).count();
            let mut not_strict: Vec<String> = Vec::new();
            let timely_hits = seen.transitions.iter().filter(|t| timely(t)).count();
            for &(t, hit) in &seen.transitions {
                let settled = sim.truth.settled(t);
                let detected = model.decisions.iter().any(|d| {
                    d.what == "transition"
                        && d.sample + cfg.snis_window >= t
                        && d.sample <= settled + 6
                });
                strict += usize::from(hit.is_some() && detected);
                if !(hit.is_some() && detected) {
                    // The first transition decision after the true transition.
                    let first = model
                        .decisions
                        .iter()
                        .find(|d| d.what == "transition" && d.sample + cfg.snis_window >= t)
                        .map(|d| d.sample as i64 - settled as i64);
                    not_strict.push(match first {
                        Some(dd) => format!("{t} ({dd:+} after the transient)"),
                        None => format!("{t} (none)"),
                    });
                }
            }
            matched += hits;
            in_time += timely_hits;
            total += seen.transitions.len();
            spurious += seen.spurious.len();
            if timely_hits == seen.transitions.len() && seen.spurious.is_empty() {
                clean += 1;
            }
            let params_at = |start: usize| {
                model
                    .segments
                    .iter()
                    .find(|s| s.start == start)
                    .map(|s| s.parameters)
            };
            let paper = [7, 8, 10, 15];
            if name == "cube_in_corner"
                && seen.transitions.len() >= 4
                && seen.transitions[..4]
                    .iter()
                    .zip(paper)
                    .all(|(t, p)| timely(t) && t.1.and_then(params_at) == Some(p))
            {
                h1 += 1;
            }
            // Printed after the run's line.
            let mut notes: Vec<String> = Vec::new();
            if name == "cube_in_corner" {
                let mut outliers = Vec::new();
                for r in fig5_rows(model, &sim.truth) {
                    let k = match fig5.iter().position(|e| e.0 == r.parameter) {
                        Some(k) => k,
                        None => {
                            fig5.push((r.parameter, 0, 0, Vec::new()));
                            fig5.len() - 1
                        }
                    };
                    if let (Some(e), Some(s2)) = (r.error(), r.two_sigma) {
                        fig5[k].1 += 1;
                        fig5[k].2 += usize::from(e < r.paper_error());
                        fig5[k].3.push((2.0 * e / s2).powi(2));
                        if (2.0 * e / s2).powi(2) > 6.63 {
                            outliers.push(format!("{} {:.1}", r.parameter, (2.0 * e / s2).powi(2)));
                        }
                    }
                }
                if !outliers.is_empty() {
                    notes.push(format!(
                        "    Fig. 5 rows beyond χ²(1)'s 99 %: {}",
                        outliers.join(", ")
                    ));
                }
            }
            let m = match_features(model, &sim.truth);
            let mut record = |id: String, err: [f64; 2], e: Vec<f64>, cov: &[Vec<f64>]| {
                let k = match feats.iter().position(|f| f.id == id) {
                    Some(k) => k,
                    None => {
                        feats.push(FeatureStats {
                            id,
                            errors: Vec::new(),
                            m2: Vec::new(),
                        });
                        feats.len() - 1
                    }
                };
                feats[k].errors.push(err);
                let m2 = mahalanobis2(&e, cov);
                if std::env::var_os("OUTLIERS").is_some() && m2 > 7.81 {
                    notes.push(format!(
                        "    {} outside its 95 % ellipsoid: Mahalanobis² {:.1}, error {:.2?}",
                        feats[k].id, m2, err
                    ));
                }
                feats[k].m2.push(m2);
            };
            for (tf, ef) in &m.faces {
                let (Some(t), Some(f)) = (
                    sim.truth.face(tf),
                    model.environment_faces.iter().find(|f| &f.id == ef),
                ) else {
                    continue;
                };
                let mut e: Vec<f64> = (0..3).map(|i| f.normal[i] - t.normal[i]).collect();
                e.push(f.offset - t.offset);
                let dot: f64 = (0..3).map(|i| f.normal[i] * t.normal[i]).sum();
                let angle = dot.clamp(-1.0, 1.0).acos().to_degrees();
                record(tf.clone(), [angle, 1e3 * e[3].abs()], e, &f.covariance);
            }
            for (tv, ev) in &m.vertices {
                let (Some(t), Some(v)) = (
                    sim.truth.vertex(tv),
                    model.object_vertices.iter().find(|v| &v.id == ev),
                ) else {
                    continue;
                };
                let e: Vec<f64> = (0..3).map(|i| v.position[i] - t.position[i]).collect();
                let norm = e.iter().map(|x| x * x).sum::<f64>().sqrt();
                record(tv.clone(), [1e3 * norm, 0.0], e, &v.covariance);
            }
            let mut seq: Vec<String> = Vec::new();
            let mut last: Option<&str> = None;
            for s in model
                .segments
                .iter()
                .filter(|s| s.kind != SegmentKind::Transient)
            {
                if last != Some(s.formation.as_str()) {
                    seq.push(format!("{}({})@{}", s.formation, s.parameters, s.start));
                }
                last = Some(s.formation.as_str());
            }
            let missed: Vec<String> = seen
                .transitions
                .iter()
                .filter(|t| !timely(t))
                .map(|t| match t.1 {
                    Some(s) => format!("{} (+{})", t.0, s - t.0),
                    None => t.0.to_string(),
                })
                .collect();
            println!("{name} {seed} ({dt:.2} s): {}", seq.join(" "));
            if !not_strict.is_empty() {
                println!(
                    "    not detected within 6 samples after the transient: {}",
                    not_strict.join(", ")
                );
            }
            if !missed.is_empty() || !seen.spurious.is_empty() {
                println!(
                    "    missed or late {:?}, spurious {:?}",
                    missed.join(" "),
                    seen.spurious
                );
            }
            for n in &notes {
                println!("{n}");
            }
        }
        times.sort_by(f64::total_cmp);
        println!(
            "{name}: transitions found {matched}/{total}, in time {in_time}/{total} (detected \
             within 6 samples after the transient {strict}/{total}), spurious CF changes \
             {spurious}, clean runs {clean}/{seeds}{}; run time median {:.2} s, max {:.2} s",
            if name == "cube_in_corner" {
                format!(", paper's 7, 8, 10, 15 at the right CF1-CF4 transitions {h1}/{seeds}")
            } else {
                String::new()
            },
            times[times.len() / 2],
            times[times.len() - 1]
        );
        // A face has 3 degrees of freedom (its 4 × 4 covariance over a, b, c, d has
        // rank 3), a vertex 3: with a right covariance the Mahalanobis² of the final
        // error is χ²(3), below 7.81 on 95 % of the seeds.
        println!(
            "{name} final features (true id: seeds matched; median error: faces angle ° and \
             offset mm, vertices mm; seeds with Mahalanobis² ≤ 7.81 (95 % of χ²(3)))"
        );
        feats.sort_by(|a, b| a.id.cmp(&b.id));
        for FeatureStats {
            id,
            errors: errs,
            m2,
        } in &feats
        {
            let n = errs.len();
            let med = |j: usize| {
                let mut v: Vec<f64> = errs.iter().map(|e| e[j]).collect();
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            let inside = m2.iter().filter(|x| **x <= 7.81).count();
            if id.starts_with('f') {
                println!(
                    "  {id}: {n}; {:.3}°, {:.2} mm; {inside}/{n}",
                    med(0),
                    med(1)
                );
            } else {
                println!("  {id}: {n}; {:.2} mm; {inside}/{n}", med(0));
            }
        }
        if !fig5.is_empty() {
            // With a right 2σ, (error/σ)² is χ²(1) per seed: median 0.45, above 6.63 on
            // 1 % of the seeds. The mean over n seeds is χ²(n)/n (its 95 % band is
            // printed), and a single broken run dominates it.
            println!(
                "{name} Fig. 5, final estimates: parameter: seeds estimated, error below the \
                 paper's; (error/σ)²: median, seeds above 6.63, mean (95 % band)"
            );
            for (p, n, below, z2) in &mut fig5 {
                if z2.is_empty() {
                    println!("  {p}: 0");
                    continue;
                }
                z2.sort_by(f64::total_cmp);
                let chi = statrs::distribution::ChiSquared::new(*n as f64).expect("dof");
                use statrs::distribution::ContinuousCDF;
                println!(
                    "  {p}: {n}, {below}; {:.2}, {}, {:.2} ([{:.2}, {:.2}])",
                    z2[z2.len() / 2],
                    z2.iter().filter(|v| **v > 6.63).count(),
                    z2.iter().sum::<f64>() / *n as f64,
                    chi.inverse_cdf(0.025) / *n as f64,
                    chi.inverse_cdf(0.975) / *n as f64
                );
            }
        }
    }
}

/// One true face or vertex over the seeds where it was matched: its final errors
/// (faces: angle ° and offset mm; vertices: distance mm) and Mahalanobis² values.
struct FeatureStats {
    id: String,
    errors: Vec<[f64; 2]>,
    m2: Vec<f64>,
}
