//! A noisier sensor, told to the pipeline (`EngineConfig::sensor_noise`,
//! `polyfeat run --sensor-noise`): the filter adds V-A's model errors to the sensor's
//! own noise instead of scaling it (`NoiseModel::with_model_error`), so the sequence
//! is still recognised. Against the simulator's truth on `cube_in_corner` with ten
//! times the paper's noise (1 N, 0.1 N·m, 1 mm, 5 mrad), seeds 0–4: told, 16 of the 25
//! gains are found within 20 samples after their transients, with 4 spurious CF
//! changes; untold (the filter assumes the paper's sensor), 127 spurious changes. At
//! three and five times the noise told and untold do about as well (20 of 25 with 0
//! and 4 spurious changes told, 21 and 16 with 2 and 4 untold).

use nalgebra::Matrix6;
use polyfeat::compile::load_library;
use polyfeat::engine::{run, EngineConfig};
use polyfeat::filter::NoiseModel;
use polyfeat::library::LoadOptions;
use polyfeat::sim::{scenario, simulate, Noise};
use std::path::Path;

/// Closed form: the reference sensor gets exactly its inflated noise; another sensor
/// adds its own covariance to the reference's model error `(f² − 1) Σ_ref`.
#[test]
fn model_errors_add_to_the_sensor_noise() {
    let paper = NoiseModel::paper_sensor();
    let same = paper.with_model_error(&paper, 5.0, 50.0);
    assert_eq!(same, paper.inflated(5.0, 50.0));
    let other = NoiseModel::from_std(3e-4, 2e-3, 0.5, 0.04);
    let m = other.with_model_error(&paper, 5.0, 50.0);
    let want = |s: &Matrix6<f64>, r: &Matrix6<f64>, f: f64| s + r * (f * f - 1.0);
    assert!((m.pose - want(&other.pose, &paper.pose, 5.0)).amax() < 1e-20);
    assert!((m.wrench - want(&other.wrench, &paper.wrench, 50.0)).amax() < 1e-12);
    // Force: 0.5² + (50² − 1) 0.1² = 25.24 N².
    assert!((m.wrench[(0, 0)] - 25.24).abs() < 1e-12);
}

#[test]
fn a_noisier_sensor_told_to_the_pipeline_keeps_the_sequence() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let noise = Noise {
        force: 1.0,
        torque: 0.1,
        position: 1e-3,
        orientation: 5e-3,
    };
    let mut cfg = EngineConfig::from_library(&lib);
    cfg.sensor_noise =
        NoiseModel::from_std(noise.position, noise.orientation, noise.force, noise.torque);
    let (mut spurious, mut matched, mut total, mut checked) = (0, 0, 0, 0);
    for seed in 0..5 {
        let sim = simulate(&scenario("cube_in_corner").unwrap().with_noise(noise), seed).unwrap();
        let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
        // The recognised CF changes against the truth's.
        let changes: Vec<usize> = out
            .model
            .decisions
            .iter()
            .filter(|d| d.what == "transition")
            .map(|d| d.sample)
            .collect();
        let truth = sim.truth.transitions();
        spurious += changes.len().saturating_sub(truth.len());
        // A true gain is matched by a recognised change from the SNIS window before
        // it to 20 samples after its transient (at ten times the noise a gain takes
        // longer to show than the 6 samples of the paper's sensor).
        for &t in &truth {
            let settled = sim.truth.settled(t);
            if changes
                .iter()
                .any(|&g| g + cfg.snis_window >= t && g <= settled + 20)
            {
                matched += 1;
            }
        }
        total += truth.len();
        checked += 1;
    }
    assert_eq!(checked, 5);
    assert!(spurious <= 5, "{spurious} spurious CF changes over 5 seeds");
    assert!(matched >= 15, "{matched} of {total} transitions matched");
}

/// `free_space_scatter` recovers the sensor's wrench noise from the recognised
/// free-space segment: on `contact_loss` with 1 N and 0.1 N·m (and the paper's
/// sensor), within the spread of a robust estimate over ~200 samples (20 %).
#[test]
fn the_free_space_scatter_is_the_sensor_noise() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let cfg = EngineConfig::from_library(&lib);
    let mut checked = 0;
    for (force, torque) in [(1.0, 0.1), (0.1, 0.01)] {
        let noise = Noise {
            force,
            torque,
            ..Noise::default()
        };
        let sim = simulate(&scenario("contact_loss").unwrap().with_noise(noise), 4).unwrap();
        let out = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
        let sc = polyfeat::engine::report::free_space_scatter(&out.model, &sim.samples, 20)
            .expect("a free-space segment");
        assert!(sc.end - sc.start >= 50, "segment {}..{}", sc.start, sc.end);
        assert!(
            (sc.force / force - 1.0).abs() < 0.2,
            "force {} for {force}",
            sc.force
        );
        assert!(
            (sc.torque / torque - 1.0).abs() < 0.2,
            "torque {} for {torque}",
            sc.torque
        );
        checked += 1;
    }
    assert_eq!(checked, 2);
}
