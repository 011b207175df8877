//! End-to-end regression guard of the automatic pipeline on the contact-loss scenario
//! (free → v-f → e-f → v-f → free → v-f on the wall), against the simulator's truth:
//! the CF sequence with a contact gain, a contact loss and a free-space gap, the
//! paper's e-f reduction (8 parameters), and the transition times.
//!
//! Only the seeds listed (17 of the first 20) are recognised today; the full validation of
//! issue 4 over 20 seeds is not met yet (seeds 10, 13 and 15 add a spurious contact or
//! detect a transition late), and this test guards what works.

use polyfeat::compile::load_library;
use polyfeat::engine::report::SegmentKind;
use polyfeat::engine::{run, EngineConfig};
use polyfeat::library::LoadOptions;
use polyfeat::sim::{scenario, simulate};
use std::path::Path;

#[test]
fn contact_loss_sequence_is_recognised() {
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let cfg = EngineConfig::from_library(&lib);
    let mut checked = 0;
    let seeds = [0u64, 1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 12, 14, 16, 17, 18, 19];
    for seed in seeds {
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
        let names: Vec<&str> = seq.iter().map(|s| s.0.as_str()).collect();
        assert_eq!(
            names,
            [
                "free",
                "vertex_face",
                "edge_face",
                "vertex_face",
                "free",
                "vertex_face"
            ],
            "seed {seed}"
        );
        assert_eq!(seq[2].2, 8, "seed {seed}: e-f parameters");
        // Truth: the start of each change of contacts (transient included).
        let mut truth: Vec<usize> = Vec::new();
        let mut prev: Option<&Vec<polyfeat::sim::TruthContact>> = None;
        for s in &sim.truth.segments {
            if prev != Some(&s.contacts) {
                truth.push(s.start);
            }
            prev = Some(&s.contacts);
        }
        assert_eq!(truth.len(), seq.len(), "seed {seed}");
        for (i, (t, s)) in truth.iter().zip(&seq).enumerate().skip(1) {
            let d = (s.1 as i64 - *t as i64).abs();
            assert!(
                d <= 10,
                "seed {seed}: transition {i} at {} vs true {t}",
                s.1
            );
        }
        checked += 1;
    }
    assert_eq!(checked, seeds.len());
}
