//! Turning off a library assumption (`polyfeat run --without-assumption NAME`,
//! `CompiledLibrary::exclude_assumptions`) on an object that is not a box: the
//! triangular frustum of `prism_in_corner`, whose bottom edges lie along no gripper
//! axis, judged against the simulator's truth.

mod cli_support;
use cli_support::*;
use polyfeat::compare::{mahalanobis2, match_features};
use polyfeat::compile::{load_library, CompiledLibrary};
use polyfeat::engine::report::ModelReport;
use polyfeat::engine::{run, EngineConfig};
use polyfeat::library::LoadOptions;
use polyfeat::sim::{scenario, simulate};
use std::path::Path;

fn shipped() -> CompiledLibrary {
    load_library(Path::new("library/polyhedral.ron"), &LoadOptions::default())
        .expect("shipped library loads")
}

/// Every compiled hypothesis, template reductions and transition proposals alike.
fn all(lib: &CompiledLibrary) -> Vec<(String, Vec<String>, bool)> {
    lib.hypotheses
        .iter()
        .flatten()
        .chain(lib.transitions.iter().flat_map(|t| t.propose.iter()))
        .map(|h| (h.name.clone(), h.assumptions.clone(), h.excluded))
        .collect()
}

#[test]
fn excluding_an_assumption_leaves_out_exactly_the_hypotheses_that_rely_on_it() {
    // Independent count: the declarations in the file that list `box`.
    let text = std::fs::read_to_string("library/polyhedral.ron").unwrap();
    let declared = text
        .lines()
        .filter(|l| l.trim_start().starts_with("assumptions: [") && l.contains("\"box\""))
        .count();
    assert!(
        declared >= 5,
        "the shipped library has {declared} box hypotheses"
    );
    let mut lib = shipped();
    assert!(
        all(&lib).iter().all(|h| !h.2),
        "nothing is excluded by default"
    );
    assert_eq!(lib.exclude_assumptions(&["box".into()]), Ok(declared));
    for (name, assumptions, excluded) in all(&lib) {
        assert_eq!(
            excluded,
            assumptions.iter().any(|a| a == "box"),
            "{name} relies on {assumptions:?}"
        );
    }
    // Unknown names: all of them reported, nothing changed.
    let mut lib = shipped();
    assert_eq!(
        lib.exclude_assumptions(&["bx".into(), "wall".into(), "wal".into()]),
        Err(vec!["bx".to_string(), "wal".to_string()])
    );
    assert!(all(&lib).iter().all(|h| !h.2));
}

/// The contact counts of the recognised contact segments, consecutive repeats folded.
fn sequence(m: &ModelReport) -> Vec<usize> {
    let mut s: Vec<usize> = Vec::new();
    for seg in m.segments.iter().filter(|s| !s.contacts.is_empty()) {
        if s.last() != Some(&seg.contacts.len()) {
            s.push(seg.contacts.len());
        }
    }
    s
}

/// With the shipped library the frustum's models rest on the `box` assumption
/// (its bottom face is perpendicular to `ez`, so some box hypotheses hold); with `box`
/// turned off no segment does, the CF sequence is still recognised (every true
/// transition, in order), and the reported covariances of the floor and of the
/// vertices v1 and v2 cover the truth.
#[test]
fn a_prism_is_modelled_without_the_box_assumption() {
    let lib = shipped();
    let mut no_box = shipped();
    no_box.exclude_assumptions(&["box".into()]).unwrap();
    let cfg = EngineConfig::from_library(&lib);
    let seeds = 0..8u64;
    let (mut with_box, mut covered, mut checked, mut spurious) = (0, 0, 0, 0);
    for seed in seeds.clone() {
        let sim = simulate(&scenario("prism_in_corner").unwrap(), seed).unwrap();
        let default = run(&lib, &cfg, &sim.samples, &mut |_| {}).unwrap().model;
        with_box += usize::from(
            default
                .segments
                .iter()
                .any(|s| s.assumptions.iter().any(|a| a == "box")),
        );
        let m = run(&no_box, &cfg, &sim.samples, &mut |_| {}).unwrap().model;
        for s in &m.segments {
            assert!(
                s.assumptions.is_empty(),
                "seed {seed}: {} at {} rests on {:?}",
                s.hypothesis,
                s.start,
                s.assumptions
            );
        }
        let seq = sequence(&m);
        assert!(
            seq.starts_with(&[1, 2, 3, 4]),
            "seed {seed}: the CF sequence {seq:?}"
        );
        spurious += usize::from(seq.len() > 4);
        let found = match_features(&m, &sim.truth);
        for id in ["v1", "v2"] {
            let Some((_, ev)) = found.vertices.iter().find(|(t, _)| t.as_str() == id) else {
                panic!("seed {seed}: {id} not matched");
            };
            let v = m.object_vertices.iter().find(|v| &v.id == ev).unwrap();
            let t = sim.truth.vertex(id).unwrap();
            let e: Vec<f64> = (0..3).map(|i| v.position[i] - t.position[i]).collect();
            covered += usize::from(mahalanobis2(&e, &v.covariance) <= 7.81);
            checked += 1;
        }
        let Some((_, ef)) = found.faces.iter().find(|(t, _)| t.as_str() == "f1") else {
            panic!("seed {seed}: f1 not matched");
        };
        let f = m.environment_faces.iter().find(|f| &f.id == ef).unwrap();
        let t = sim.truth.face("f1").unwrap();
        let mut e: Vec<f64> = (0..3).map(|i| f.normal[i] - t.normal[i]).collect();
        e.push(f.offset - t.offset);
        covered += usize::from(mahalanobis2(&e, &f.covariance) <= 7.81);
        checked += 1;
    }
    assert_eq!(checked, 24);
    // A known problem, not hidden: late in the f-f + v-f segment a second wall contact
    // is sometimes taken (seeds 0 and 5 here; 4 of seeds 0–19), the friction misfit
    // bought as a contact.
    assert!(spurious <= 2, "a spurious CF5 on {spurious} of 8 seeds");
    // 95 % ellipsoids: a calibrated covariance leaves at most 3 of 24 outside with
    // probability 97 %.
    assert!(covered >= 21, "covered {covered} of {checked}");
    assert!(
        with_box >= 4,
        "the shipped library's box hypotheses win on only {with_box} of 8 seeds: \
         the test no longer shows what turning them off changes"
    );
}

#[test]
fn an_unknown_assumption_is_bad_input_and_writes_nothing() {
    let dir = tmp();
    std::fs::write(
        dir.path().join("demo.csv"),
        csv_text(HEADER, &free_rows(120)),
    )
    .unwrap();
    let o = polyfeat(
        dir.path(),
        &[
            "run",
            "demo.csv",
            "--without-assumption",
            "bx",
            "--out",
            "model.json",
        ],
    );
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(
        o.stderr.contains(
            "library `polyhedral` declares no assumption `bx` (did you mean `box`?); \
             it declares: box, wall"
        ),
        "{}",
        o.stderr
    );
    assert_eq!(listing(dir.path()), ["demo.csv"]);
    let o = polyfeat(
        dir.path(),
        &[
            "run",
            "demo.csv",
            "--without-assumption",
            "box",
            "--without-assumption",
            "wall",
            "--out",
            "model.json",
        ],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert_eq!(listing(dir.path()), ["demo.csv", "model.json"]);
}
