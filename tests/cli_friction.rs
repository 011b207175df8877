//! `polyfeat run --friction-at-rest disk`: the binary runs the engine with
//! `FrictionAtRest::Disk` and the load cap (checked against the library API on the same
//! file), and on `prism_in_corner` the disk finds the wall contact sooner than the
//! default circle (the simulator's truth gives the transition).

mod cli_support;
use cli_support::*;
use polyfeat::compile::load_library;
use polyfeat::engine::{run, EngineConfig};
use polyfeat::filter::nmskf::FrictionAtRest;
use polyfeat::io::read_demonstration;
use polyfeat::library::LoadOptions;
use polyfeat::sim::{scenario, simulate};
use std::path::Path;

/// First sample of the first segment of `formation`.
fn first_with(segs: &[(u64, u64, String, String)], formation: &str) -> u64 {
    segs.iter()
        .find(|s| s.2 == formation)
        .map(|s| s.0)
        .expect("formation recognised")
}

#[test]
fn the_disk_is_the_engine_option_and_finds_the_wall_sooner() {
    let dir = tmp();
    let seed = "2";
    let o = polyfeat(
        dir.path(),
        &[
            "simulate",
            "--scenario",
            "prism_in_corner",
            "--seed",
            seed,
            "--out",
            "demo.csv",
        ],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    let mut models = Vec::new();
    for (mode, out) in [("circle", "circle.json"), ("disk", "disk.json")] {
        let o = polyfeat(
            dir.path(),
            &[
                "run",
                "demo.csv",
                "--sensor-noise",
                "paper",
                "--friction-at-rest",
                mode,
                "--out",
                out,
            ],
        );
        assert_eq!(o.code, 0, "{mode}: {}", o.stderr);
        models.push(segments(&dir.path().join(out)));
    }
    // The same run through the library API, on the samples of the same file.
    let lib = load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads");
    let mut cfg = EngineConfig::from_library(&lib);
    cfg.friction_at_rest = FrictionAtRest::Disk;
    cfg.friction_load_cap = true;
    let demo = read_demonstration(&dir.path().join("demo.csv"), 10).unwrap();
    let api = report_segments(&run(&lib, &cfg, &demo.samples, &mut |_| {}).unwrap().model);
    assert_eq!(models[1], api, "the binary's disk run is the engine's");
    // The wall contact: the simulator's transition and its transient.
    let sim = simulate(&scenario("prism_in_corner").unwrap(), 2).unwrap();
    let gain = *sim.truth.transitions().last().unwrap() as u64;
    let settled = sim.truth.settled(gain as usize) as u64;
    let (circle, disk) = (
        first_with(&models[0], "face_face_vertex"),
        first_with(&models[1], "face_face_vertex"),
    );
    assert!(
        disk + 6 <= circle && disk <= settled + 6,
        "wall contact at {gain} (settled {settled}): circle from {circle}, disk from {disk}"
    );
    let o = polyfeat(
        dir.path(),
        &["run", "demo.csv", "--friction-at-rest", "square"],
    );
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(
        o.stderr.contains("circle") && o.stderr.contains("disk"),
        "{}",
        o.stderr
    );
}
