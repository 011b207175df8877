//! A noisier sensor, told to the pipeline (`EngineConfig::sensor_noise`,
//! `polyfeat run --sensor-noise`): the filter adds V-A's model errors to the sensor's
//! own noise instead of scaling it (`NoiseModel::with_model_error`), so the sequence
//! is still recognised. Against the simulator's truth on `cube_in_corner` with ten
//! times the paper's noise (1 N, 0.1 N·m, 1 mm, 5 mrad), seeds 0–4: told, 20 of the 25
//! gains are found within 20 samples after their transients, with no spurious CF
//! change; read off the demonstration (`engine::noise`), 22 and 4; with the paper's
//! sensor assumed, more than a hundred spurious changes. (Before the pose rows'
//! window, `EngineConfig::pose_row_window`: 17 and 6 told, 18 and 2 read off.)

use nalgebra::Matrix6;
use polyfeat::compile::load_library;
use polyfeat::engine::noise::{assumed_noise, estimate_sensor_noise};
use polyfeat::engine::{run, EngineConfig};
use polyfeat::filter::NoiseModel;
use polyfeat::library::LoadOptions;
use polyfeat::sim::{scenario, simulate, Noise};
use std::path::Path;

/// Ten times the paper's sensor noise (1 N, 0.1 N·m, 1 mm, 5 mrad).
const TEN_TIMES: Noise = Noise {
    force: 1.0,
    torque: 0.1,
    position: 1e-3,
    orientation: 5e-3,
};

/// The cube at [`TEN_TIMES`] the noise, seeds 0–4, with the settings `config` gives
/// for each demonstration: (true transitions matched by a recognised change from the
/// SNIS window before them to 20 samples after their transients — at ten times the
/// noise a gain takes longer to show than the 6 samples of the paper's sensor —,
/// recognised changes beyond the truth's count, true transitions).
fn ten_times_the_noise(
    lib: &polyfeat::compile::CompiledLibrary,
    config: impl Fn(&[polyfeat::geometry::Sample]) -> EngineConfig,
) -> (usize, usize, usize) {
    let (mut spurious, mut matched, mut total) = (0, 0, 0);
    for seed in 0..5 {
        let sim = simulate(
            &scenario("cube_in_corner").unwrap().with_noise(TEN_TIMES),
            seed,
        )
        .unwrap();
        let cfg = config(&sim.samples);
        let out = run(lib, &cfg, &sim.samples, &mut |_| {}).unwrap();
        let changes: Vec<usize> = out
            .model
            .decisions
            .iter()
            .filter(|d| d.what == "transition")
            .map(|d| d.sample)
            .collect();
        let truth = sim.truth.transitions();
        spurious += changes.len().saturating_sub(truth.len());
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
    }
    (matched, spurious, total)
}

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
    let (matched, spurious, total) = ten_times_the_noise(&lib, |_| {
        let mut cfg = EngineConfig::from_library(&lib);
        cfg.sensor_noise = TEN_TIMES.model();
        cfg
    });
    assert_eq!(total, 25);
    assert!(spurious <= 3, "{spurious} spurious CF changes over 5 seeds");
    assert!(matched >= 18, "{matched} of {total} transitions matched");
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

/// The fourth-difference estimate (`engine::noise`), closed form: white noise of a
/// known σ on a cubic trend (which the fourth difference removes exactly) reads back
/// σ within the median's spread over 5 000 windows (4 %) on every axis of all four
/// quantities; fewer than 20 windows give no estimate.
#[test]
fn the_fourth_difference_estimate_of_white_noise_on_a_cubic_trend() {
    use nalgebra::{Matrix3, Vector3, Vector6};
    use polyfeat::geometry::{exp_so3, Pose, Sample};
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let want = Noise {
        force: 0.7,
        torque: 0.03,
        position: 2e-4,
        orientation: 1e-3,
    };
    let n = |s: f64| Normal::new(0.0, s).unwrap();
    let cubic = |t: f64, a: f64| a * (0.3 + 0.2 * t - 0.05 * t * t + 0.004 * t * t * t);
    let samples: Vec<Sample> = (0..5004)
        .map(|k| {
            let t = k as f64 * 0.01;
            let mut g = |s: f64| n(s).sample(&mut rng);
            let r0: Matrix3<f64> = exp_so3(&Vector3::new(cubic(t, 0.5), cubic(t, -0.3), 0.2));
            let dr = Vector3::new(
                g(want.orientation),
                g(want.orientation),
                g(want.orientation),
            );
            Sample {
                t,
                pose: Pose {
                    r: r0 * exp_so3(&dr),
                    t: Vector3::new(
                        cubic(t, 0.4) + g(want.position),
                        cubic(t, -0.2) + g(want.position),
                        cubic(t, 0.1) + g(want.position),
                    ),
                },
                wrench: Vector6::new(
                    cubic(t, 20.0) + g(want.force),
                    cubic(t, -5.0) + g(want.force),
                    g(want.force),
                    cubic(t, 1.0) + g(want.torque),
                    g(want.torque),
                    cubic(t, -2.0) + g(want.torque),
                ),
            }
        })
        .collect();
    let e = estimate_sensor_noise(&samples).expect("an estimate");
    assert_eq!(e.windows, 5000);
    for (got, truth, what) in [
        (e.noise.force, want.force, "force"),
        (e.noise.torque, want.torque, "torque"),
        (e.noise.position, want.position, "position"),
        (e.noise.orientation, want.orientation, "orientation"),
    ] {
        assert!(
            (got / truth - 1.0).abs() < 0.04,
            "{what}: {got} for {truth}"
        );
    }
    assert!(estimate_sensor_noise(&samples[..23]).is_none());
    assert!(estimate_sensor_noise(&samples[..24]).is_some());
}

/// The estimate on the simulator's demonstrations, whose motion and forces are those
/// of a demonstration (contacts, friction, impacts): every scenario at 5, 10 and 25 Hz
/// and one and ten times the paper's noise reads the pose noise back within
/// [0.95, 1.25] of the truth and the wrench noise within [0.95, 2] (motion adds to the
/// noise, and more so at a lower rate: `tilted_box` at 5 Hz reads 1.9 times the force
/// noise, which the filter's fifty-fold wrench model error dwarfs); `assumed_noise`
/// then keeps the paper's sensor at one times and takes the estimate at ten times.
#[test]
fn the_sensor_noise_is_read_off_simulated_demonstrations() {
    let mut checked = 0;
    for name in polyfeat::sim::scenario_names() {
        for rate in [5.0, 10.0, 25.0] {
            for k in [1.0, 10.0] {
                let truth = Noise {
                    force: 0.1 * k,
                    torque: 0.01 * k,
                    position: 1e-4 * k,
                    orientation: 5e-4 * k,
                };
                let sc = scenario(name)
                    .unwrap()
                    .with_noise(truth)
                    .at_rate(rate)
                    .unwrap();
                let sim = simulate(&sc, 3).unwrap();
                let e = estimate_sensor_noise(&sim.samples)
                    .expect("an estimate")
                    .noise;
                let ratios = [
                    (e.position / truth.position, 1.25),
                    (e.orientation / truth.orientation, 1.25),
                    (e.force / truth.force, 2.0),
                    (e.torque / truth.torque, 2.0),
                ];
                for (r, hi) in ratios {
                    assert!(
                        (0.95..=hi).contains(&r),
                        "{name} at {rate} Hz, {k}× the noise: ratio {r}"
                    );
                }
                let (used, taken) = assumed_noise(&e, &Noise::default(), 2.0);
                if k == 1.0 {
                    assert_eq!(used, Noise::default(), "{name} {rate} Hz");
                    assert_eq!(taken, [false; 4]);
                } else {
                    assert_eq!(used, e, "{name} {rate} Hz");
                    assert_eq!(taken, [true; 4]);
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 18, "{checked} cases");
}

/// Untold, the pipeline reads a noisier sensor off the demonstration: on the cube at
/// ten times the paper's noise (seeds 0–4, as above) it recognises the sequence as
/// well as when told (measured: 22 and 20 of 25 gains within 20 samples after their
/// transients, 4 and 0 spurious CF changes), where the paper's sensor assumed gives
/// more than a hundred spurious changes.
#[test]
fn a_noisier_sensor_read_off_the_demonstration_keeps_the_sequence() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let (matched, spurious, total) = ten_times_the_noise(&lib, |samples| {
        let e = estimate_sensor_noise(samples).expect("an estimate");
        let (used, _) = assumed_noise(&e.noise, &Noise::default(), 2.0);
        let mut cfg = EngineConfig::from_library(&lib);
        cfg.sensor_noise = used.model();
        cfg
    });
    assert_eq!(total, 25);
    assert!(spurious <= 5, "{spurious} spurious CF changes over 5 seeds");
    assert!(matched >= 18, "{matched} of {total} transitions matched");
}
