//! Measures issue 2's SNIS requirement (not yet met, so this is a measurement and not
//! a test): `cargo run --release --example snis_truth`.
//!
//! SNIS (eq. 23, m = 6, boundary 0.5 %) with the TRUE contact model of every segment
//! (automatic segmentation belongs to the pipeline): on `cube_in_corner` (gains only)
//! and `contact_loss` (gains, losses, free space), over 20 seeds,
//! - the model of the previous segment fires within 6 samples after every true
//!   transition (a gain shows in the wrench, a loss in the pose equation), and
//! - the true model never fires inside a contact or free-space segment.
//!
//! The filter runs as the pipeline runs it: the paper's noise (pose × 5, wrench × 50),
//! friction as structured noise, estimates frozen during the transient after a
//! transition, a new EC started from the V-A prior (vertex 0 ± l; a known face from
//! its current estimate, a new face from the direction of the unexplained force),
//! re-linearised on the library's schedule (`relinearise_due`) at the projection onto
//! the true model: the v-f ECs, the faces of vertices on one face tied, and a face
//! touched after the first one perpendicular to it (the paper's H1 for CF4 and CF5).
//!
//! `--moment-matching` processes the sign constraints as probit likelihoods
//! (`SignUpdate::MomentMatching`) instead of the default equality; `--dense N`
//! re-linearises after each of the first `N` updates after a change of the EC set as
//! well (`relinearise_due_dense`).
//!
//! At the end of every segment it compares each vertex of the NMSKF mean (`p = Nᵀ n̂`)
//! with the simulator's, and prints per formation and vertex the median error, the
//! median standard deviation and the seeds inside the 95 % ellipsoid (χ²(3) ≤ 7.81):
//! whether the filter's covariance, which the SNIS relies on, is honest.
//!
//! It also prints, per formation, the RMS of the force residual `w − Ĝ φ̂` (eq. 30)
//! beside the RMS of the simulator's true friction force (the paper's Fig. 7 argument:
//! the reconstruction must leave less than the friction it models).

#[path = "../tests/truth_support/snis.rs"]
mod snis;
use snis::{median, run, Opts, Tally};

/// The command line: `--moment-matching`, `--dense N`, `--verbose`, `--disk`
/// (`FrictionAtRest::Disk` with the load cap).
fn opts() -> Opts {
    let args: Vec<String> = std::env::args().collect();
    Opts {
        moment_matching: args.iter().any(|a| a == "--moment-matching"),
        dense: args
            .iter()
            .position(|a| a == "--dense")
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0),
        verbose: args.iter().any(|a| a == "--verbose"),
        disk: args.iter().any(|a| a == "--disk"),
    }
}

fn check(name: &str) -> bool {
    let mut t = Tally::default();
    let o = opts();
    for seed in 0..20 {
        run(name, seed, &mut t, &o);
    }
    for (seed, at) in &t.missed_at {
        println!("{name} seed {seed}: transition at {at} missed");
    }
    println!("{}", t.summary(name));
    for (k, (res2, fr2, n)) in &t.rms {
        println!(
            "  {name} {k}: force residual RMS {:.2} N, friction RMS {:.2} N",
            (res2 / *n as f64).sqrt(),
            (fr2 / *n as f64).sqrt()
        );
    }
    println!(
        "  {name} vertices at the segment ends (median |error|, median largest σ, seeds \
         inside the 95 % ellipsoid):"
    );
    for ((form, v), l) in &t.vertices {
        println!(
            "  {name} {form} {v}: {:.1} mm, σ {:.1} mm, {}/{}",
            median(l.iter().map(|x| x.0).collect()) * 1e3,
            median(l.iter().map(|x| x.1).collect()) * 1e3,
            l.iter().filter(|x| x.2 <= 7.81).count(),
            l.len()
        );
    }
    t.missed == 0 && t.fires == 0
}

fn main() {
    let ok = ["cube_in_corner", "contact_loss"].map(check);
    std::process::exit(if ok.iter().all(|v| *v) { 0 } else { 1 });
}
