//! `polyfeat run --decide-after-transient rest|never|always`: the binary runs the
//! engine with the chosen `TransientDecision` (checked against the library API on the
//! same file), and the default (`rest`) finds a wall contact gained at rest that the
//! SNIS alone sees only once sliding begins (`tilted_box` seed 105, 25 Hz: measured
//! 28 samples after its transient with `never`; the simulator's truth gives the
//! transition).

mod cli_support;
use cli_support::*;
use polyfeat::compile::load_library;
use polyfeat::engine::{run, EngineConfig, TransientDecision};
use polyfeat::io::read_demonstration;
use polyfeat::library::LoadOptions;
use polyfeat::sim::{scenario, simulate};
use std::path::Path;

#[test]
fn decisions_after_transients_at_rest_are_the_default_and_find_a_gain_at_rest() {
    let dir = tmp();
    let o = polyfeat(
        dir.path(),
        &[
            "simulate",
            "--scenario",
            "tilted_box",
            "--seed",
            "105",
            "--out",
            "demo.csv",
        ],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    let mut models = Vec::new();
    for (mode, out) in [
        (None, "default.json"),
        (Some("rest"), "rest.json"),
        (Some("never"), "never.json"),
    ] {
        let mut args = vec!["run", "demo.csv", "--sensor-noise", "paper", "--out", out];
        if let Some(m) = mode {
            args.extend(["--decide-after-transient", m]);
        }
        let o = polyfeat(dir.path(), &args);
        assert_eq!(o.code, 0, "{mode:?}: {}", o.stderr);
        models.push(segments(&dir.path().join(out)));
    }
    assert_eq!(models[0], models[1], "rest is the default");
    // The same runs through the library API, on the samples of the same file.
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let demo = read_demonstration(&dir.path().join("demo.csv"), 10).unwrap();
    let api = |d: TransientDecision| -> Vec<(u64, u64, String, String)> {
        let cfg = EngineConfig {
            decide_after_transient: d,
            ..EngineConfig::from_library(&lib)
        };
        report_segments(&run(&lib, &cfg, &demo.samples, &mut |_| {}).unwrap().model)
    };
    assert_eq!(
        models[1],
        api(TransientDecision::AtRest),
        "the binary's rest run"
    );
    assert_eq!(
        models[2],
        api(TransientDecision::Never),
        "the binary's never run"
    );
    // The wall contact (the last transition): recognised within 6 samples after its
    // transient by default, later with the SNIS alone.
    let sim = simulate(&scenario("tilted_box").unwrap(), 105).unwrap();
    let t = *sim.truth.transitions().last().expect("a transition");
    let settled = sim.truth.settled(t) as u64;
    let wall = |segs: &[(u64, u64, String, String)]| {
        segs.iter()
            .filter(|s| s.2 == "face_face_vertex")
            .map(|s| s.0)
            .next()
            .expect("the wall formation recognised")
    };
    let (rest, never) = (wall(&models[1]), wall(&models[2]));
    assert!(
        rest <= settled + 6 && never > settled + 6,
        "wall contact at {t}, transient over at {settled}: recognised at {rest} by default, \
         {never} with the SNIS alone"
    );
}
