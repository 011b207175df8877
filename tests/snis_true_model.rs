//! Issue 2's SNIS requirement inside the segments, with the TRUE contact model of every
//! segment given (the automatic segmentation is the pipeline's): on `cube_in_corner`
//! (gains only) and `contact_loss` (gains, losses, free space), over 20 seeds each,
//! SNIS (eq. 23, m = 6, boundary 0.5 %) never fires inside a contact or free-space
//! segment. The filter runs as `examples/snis_truth.rs` runs it (the paper's noise ×
//! 5 / × 50, friction, frozen transients, the V-A prior for each new EC, the true
//! model's projection as linearisation point), with the sign constraints moment
//! matched and re-linearised after each of the first 60 updates of every formation.
//!
//! With the default equality for the sign constraints, the same run fires on 99 of the
//! cube's 85 180 in-segment samples (confident, wrong in-face vertex positions); with
//! moment matching on the default schedule, on 35 (one seed whose new vertex is thrown
//! to the wrong side early in e-f). The other half of the requirement, every gain
//! detected within 6 samples after its transient, is not met: the measured misses are
//! printed (13 of the 20 CF4 → CF5 gains, which come with the cube at rest).

// The example prints the residual and vertex tables, which this test does not read.
#[allow(dead_code)]
#[path = "truth_support/snis.rs"]
mod snis;
use snis::{run, Opts, Tally};

#[test]
fn snis_never_fires_inside_a_segment_with_the_true_model() {
    let opts = Opts {
        moment_matching: true,
        dense: 60,
        verbose: false,
        disk: false,
    };
    for name in ["cube_in_corner", "contact_loss"] {
        let mut t = Tally::default();
        for seed in 0..20 {
            run(name, seed, &mut t, &opts);
        }
        println!(
            "{}; missed (seed, sample): {:?}",
            t.summary(name),
            t.missed_at
        );
        // Enough samples were tested: every contact and free-space sample of 20 runs.
        assert!(
            t.tested > 40_000,
            "{name}: only {} samples tested",
            t.tested
        );
        assert!(
            t.transitions >= 100,
            "{name}: {} transitions",
            t.transitions
        );
        assert_eq!(t.fires, 0, "{name}: SNIS fired inside segments");
    }
}

/// `FrictionAtRest::Disk` (with `friction_load_cap`), the static friction of a contact
/// at rest anywhere in `|f| ≤ μ φ̂` instead of on that circle: with the true model, SNIS
/// still never fires inside a segment, and the cube's gains are detected sooner (5 of
/// 100 later than 6 samples after their transient, against 17 with the circle).
#[test]
fn static_friction_in_the_disk_detects_gains_sooner_without_false_alarms() {
    let late = |disk: bool| {
        let opts = Opts {
            moment_matching: true,
            dense: 60,
            verbose: false,
            disk,
        };
        let mut t = Tally::default();
        for seed in 0..20 {
            run("cube_in_corner", seed, &mut t, &opts);
        }
        assert!(t.tested > 40_000 && t.transitions >= 100);
        assert_eq!(t.fires, 0, "disk {disk}: SNIS fired inside segments");
        t.missed
    };
    let (circle, disk) = (late(false), late(true));
    assert!(
        disk <= 8 && circle >= 12,
        "gains late: {disk} with the disk, {circle} with the circle"
    );
}
