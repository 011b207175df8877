//! Tests of the ground-truth simulator (`polyfeat::sim`). Every check recomputes its
//! quantity from the ground truth (poses, geometry, forces) with its own code, not the
//! simulator's internals.

use nalgebra::{DMatrix, Matrix3, Rotation3, UnitQuaternion, Vector3, Vector6};
use polyfeat::geometry::Pose;
use polyfeat::sim::*;

const SEEDS: [u64; 4] = [0, 1, 7, 12345];

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::from(a)
}

fn run(name: &str, seed: u64) -> Simulation {
    let s = scenario(name).unwrap_or_else(|| panic!("scenario {name} missing"));
    simulate(&s, seed).unwrap_or_else(|e| panic!("{name} seed {seed}: {e}"))
}

/// Signed distance of a truth vertex to a truth face at a pose, computed here.
fn dist(t: &Truth, pose: &Pose, vertex: &str, face: &str) -> f64 {
    let v = t.vertex(vertex).expect("vertex");
    let f = t.face(face).expect("face");
    let x = pose.r * v3(v.position) + pose.t;
    v3(f.normal).dot(&x) - f.offset
}

/// Rotation vector (robust at any angle below π).
fn rotvec(r: &Matrix3<f64>) -> Vector3<f64> {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*r));
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let s = v.norm();
    if s == 0.0 {
        Vector3::zeros()
    } else {
        v * (2.0 * s.atan2(w) / s)
    }
}

#[test]
fn scenario_list_is_complete() {
    let names = scenario_names();
    assert_eq!(names.len(), 5);
    for n in names {
        let s = scenario(n).expect("listed scenario exists");
        assert_eq!(&s.name, n);
    }
    assert!(scenario("no_such_scenario").is_none());
}

#[test]
fn deterministic_by_seed() {
    for name in scenario_names() {
        let a = run(name, 42);
        let b = run(name, 42);
        assert_eq!(a, b, "{name}: same seed must give identical output");
        let c = run(name, 43);
        assert_eq!(a.samples.len(), c.samples.len());
        let differing = a
            .samples
            .iter()
            .zip(&c.samples)
            .filter(|(x, y)| x.wrench != y.wrench && x.pose.t != y.pose.t)
            .count();
        assert!(
            differing > a.samples.len() * 99 / 100,
            "{name}: another seed must give other noise ({differing} samples differ)"
        );
    }
}

#[test]
fn cube_in_corner_follows_the_paper_script() {
    let s = scenario("cube_in_corner").unwrap();
    assert_eq!(s.rate_hz, 10.0);
    let sim = run("cube_in_corner", 0);
    let t = &sim.truth;
    // Geometry of Fig. 5.
    let f1 = t.face("f1").unwrap();
    assert_eq!((f1.normal, f1.offset), ([0.0, 0.0, 1.0], 0.68));
    let f2 = t.face("f2").unwrap();
    assert_eq!((f2.normal, f2.offset), ([-1.0, 0.0, 0.0], -1.0));
    assert_eq!(t.vertex("v1").unwrap().position, [0.125, 0.125, 0.315]);
    assert_eq!(t.vertex("v2").unwrap().position, [-0.125, 0.125, 0.315]);
    assert_eq!(t.vertex("v4").unwrap().position, [0.125, 0.125, 0.065]);
    assert_eq!(t.vertex("v5").unwrap().position, [-0.125, 0.125, 0.065]);
    // Segments: 200 free samples, then the paper's CFs with their lengths.
    let first = &t.segments[0];
    assert_eq!(
        (first.kind, first.start, first.end),
        (SegmentKind::Free, 0, 199)
    );
    let cfs: Vec<(&str, usize, usize)> = t
        .contact_segments()
        .map(|s| (s.formation.as_str(), s.len(), s.contacts.len()))
        .collect();
    assert_eq!(
        cfs,
        vec![
            ("v-f", 746, 1),
            ("e-f", 1066, 2),
            ("f-f", 681, 3),
            ("f-f+v-f", 1185, 4),
            ("f-f+2v-f", 381, 5)
        ]
    );
    let gaps: Vec<usize> = t
        .segments
        .iter()
        .filter(|s| s.kind == SegmentKind::Transient)
        .map(|s| s.len())
        .collect();
    assert_eq!(gaps[1..], [18, 7, 17, 15]);
    assert!((4200..4400).contains(&sim.samples.len()));
    // v1..v5 in order of first contact.
    let mut order: Vec<String> = Vec::new();
    for seg in t.contact_segments() {
        for c in &seg.contacts {
            if !order.contains(&c.vertex) {
                order.push(c.vertex.clone());
            }
        }
    }
    assert_eq!(order, ["v1", "v2", "v3", "v4", "v5"]);
}

#[test]
fn segments_cover_samples_and_match_the_script() {
    for name in scenario_names() {
        let s = scenario(name).unwrap();
        let sim = run(name, 3);
        let t = &sim.truth;
        assert_eq!(sim.samples.len(), s.total_samples());
        assert_eq!(t.poses.len(), sim.samples.len());
        let mut next = 0;
        for seg in &t.segments {
            assert_eq!(seg.start, next, "{name}: segments must be contiguous");
            next = seg.end + 1;
        }
        assert_eq!(next, sim.samples.len());
        for (i, step) in s.script.iter().enumerate() {
            let segs: Vec<&TruthSegment> = t.segments.iter().filter(|g| g.step == i).collect();
            let main = segs.last().unwrap();
            assert_eq!(main.len(), step.samples(), "{name} step {i}");
            if step.transient() > 0 {
                assert_eq!(segs[0].kind, SegmentKind::Transient);
                assert_eq!(segs[0].len(), step.transient());
            }
            let want: Vec<(String, String)> = step
                .contacts()
                .iter()
                .map(|c| (c.vertex.clone(), c.face.clone()))
                .collect();
            let got: Vec<(String, String)> = main
                .contacts
                .iter()
                .map(|c| (c.vertex.clone(), c.face.clone()))
                .collect();
            assert_eq!(got, want);
        }
        // Sample times follow the rate.
        for (i, smp) in sim.samples.iter().enumerate() {
            assert!((smp.t - i as f64 / s.rate_hz).abs() < 1e-9);
        }
    }
}

#[test]
fn contacts_hold_and_nothing_penetrates() {
    let mut checked = 0usize;
    for name in scenario_names() {
        for seed in SEEDS {
            let sim = run(name, seed);
            let t = &sim.truth;
            for seg in &t.segments {
                for i in seg.range() {
                    let p = &t.poses[i];
                    for c in &seg.contacts {
                        let r = dist(t, p, &c.vertex, &c.face);
                        assert!(r.abs() < 1e-9, "{name}/{seed} sample {i}: residual {r:e}");
                        checked += 1;
                    }
                    for v in &t.vertices {
                        for f in &t.faces {
                            let d = dist(t, p, &v.id, &f.id);
                            assert!(
                                d >= -1e-9,
                                "{name}/{seed} sample {i}: {} in {} by {d:e}",
                                v.id,
                                f.id
                            );
                        }
                    }
                }
            }
        }
    }
    assert!(checked > 50_000, "checked {checked} contact residuals");
}

/// `cube_in_corner`'s CF4 and CF5 touch the wall along more than their contacts: with
/// the cube flat on the floor and the wall perpendicular to it, the whole vertical
/// edge v1–v4 lies on the wall all through CF4, and in CF5 the whole face `y_g = max`
/// (v1, v2, v4, v5) does. The simulated wall force acts at v4 (and v5) only, one of the
/// force distributions of that line (face) contact, so the data cannot tell v4 from any
/// point of the edge through v1 along `ez`, nor v5 from v2. Table I's hypotheses
/// `v4 = v1` (TR3), "v4 on an edge vertical through an existing vertex" (F3-H2) and
/// `v5 = v2` (TR4) are therefore true here, as Table I's H1 is: the engine's Bayes factor
/// decides between true models (see the README's *The cube's wall*).
#[test]
fn the_cubes_wall_contacts_are_an_edge_and_a_face() {
    let mut checked = 0usize;
    for seed in SEEDS {
        let sim = run("cube_in_corner", seed);
        let t = &sim.truth;
        for seg in t.segments.iter().filter(|g| g.kind == SegmentKind::Contact) {
            let on_wall: &[&str] = match seg.formation.as_str() {
                "f-f+v-f" => &["v1", "v4"],
                "f-f+2v-f" => &["v1", "v2", "v4", "v5"],
                _ => continue,
            };
            for i in seg.range() {
                for v in on_wall {
                    let r = dist(t, &t.poses[i], v, "f2");
                    assert!(
                        r.abs() < 1e-9,
                        "seed {seed} sample {i}: {v} off the wall by {r:e}"
                    );
                    checked += 1;
                }
            }
            // The simulated force on the wall acts at the contacts named, v4 (and v5).
            let named: Vec<&str> = seg
                .contacts
                .iter()
                .filter(|c| c.face == "f2")
                .map(|c| c.vertex.as_str())
                .collect();
            assert!(named.contains(&"v4") && !named.contains(&"v1"), "{named:?}");
        }
    }
    assert!(checked > 15_000, "checked {checked} wall distances");
}

#[test]
fn gains_approach_and_losses_depart() {
    let mut gains = 0;
    let mut losses = 0;
    for name in scenario_names() {
        for seed in SEEDS {
            let sim = run(name, seed);
            let t = &sim.truth;
            for w in t.segments.windows(2) {
                let (a, b) = (&w[0], &w[1]);
                let k = b.start;
                for c in b.contacts.iter().filter(|c| !a.contacts.contains(c)) {
                    // Approach: positive, strictly decreasing distance before the gain.
                    let d: Vec<f64> = (k - 4..=k)
                        .map(|i| dist(t, &t.poses[i], &c.vertex, &c.face))
                        .collect();
                    assert!(d[4].abs() < 1e-9, "{name}: gain at {k} not touching");
                    for j in 0..4 {
                        assert!(
                            d[j] > d[j + 1] && d[j] > 0.0,
                            "{name}/{seed}: {} does not approach {} before {k}: {d:?}",
                            c.vertex,
                            c.face
                        );
                    }
                    gains += 1;
                }
                for c in a.contacts.iter().filter(|c| !b.contacts.contains(c)) {
                    let d: Vec<f64> = (k..k + 5)
                        .map(|i| dist(t, &t.poses[i], &c.vertex, &c.face))
                        .collect();
                    assert!(
                        d[0].abs() < 1e-9,
                        "{name}: loss at {k} must start from contact"
                    );
                    for j in 0..4 {
                        assert!(
                            d[j + 1] > d[j],
                            "{name}/{seed}: {} does not leave {} after {k}: {d:?}",
                            c.vertex,
                            c.face
                        );
                    }
                    losses += 1;
                }
            }
        }
    }
    // cube_in_corner, contact_loss, tilted_box, cube_rotated_grasp, prism_in_corner.
    assert_eq!(gains, SEEDS.len() * (5 + 3 + 4 + 5 + 4));
    assert_eq!(losses, SEEDS.len() * 2);
}

/// Wrench of a force `f_w` at object point `p` (in {g}) about the gripper origin, in {g}.
fn point_wrench(pose: &Pose, p: Vector3<f64>, f_w: Vector3<f64>) -> Vector6<f64> {
    let f = pose.r.transpose() * f_w;
    let m = p.cross(&f);
    Vector6::new(f[0], f[1], f[2], m[0], m[1], m[2])
}

#[test]
fn wrench_is_the_sum_of_the_contact_forces() {
    for name in scenario_names() {
        for seed in SEEDS {
            let sim = run(name, seed);
            let t = &sim.truth;
            for seg in &t.segments {
                for i in seg.range() {
                    let p = &t.poses[i];
                    assert_eq!(t.normal_forces[i].len(), seg.contacts.len());
                    let mut w = Vector6::from(t.disturbances[i]);
                    if seg.kind != SegmentKind::Transient {
                        assert_eq!(
                            t.disturbances[i], [0.0; 6],
                            "{name}: disturbance outside a transient"
                        );
                    }
                    for (k, c) in seg.contacts.iter().enumerate() {
                        let n = v3(t.face(&c.face).unwrap().normal);
                        let phi = t.normal_forces[i][k];
                        let fr = v3(t.friction_forces[i][k]);
                        if seg.kind == SegmentKind::Contact {
                            // Bounded by the scenario's force profile (mean within
                            // ±10 %, plus the swing) and strictly positive.
                            let fp = scenario(name).unwrap().force;
                            let hi = 1.1 * fp.mean + fp.swing;
                            assert!(phi > 0.0 && phi <= hi, "{name}: φ = {phi} at {i}");
                        } else {
                            assert!(phi >= 0.0);
                        }
                        w += point_wrench(
                            p,
                            v3(t.vertex(&c.vertex).unwrap().position),
                            n * phi + fr,
                        );
                    }
                    let truth = Vector6::from(t.wrenches[i]);
                    assert!(
                        (truth - w).amax() < 1e-9,
                        "{name}/{seed} sample {i}: {truth} vs {w}"
                    );
                    if seg.kind == SegmentKind::Free {
                        assert_eq!(
                            t.wrenches[i], [0.0; 6],
                            "{name}: free-space wrench must be zero"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn friction_is_bounded_and_opposes_sliding() {
    let mut opposed = 0usize;
    for name in scenario_names() {
        let s = scenario(name).unwrap();
        let sim = run(name, 5);
        let t = &sim.truth;
        let dt = 1.0 / s.rate_hz;
        let mu = s.friction;
        for seg in t.contact_segments() {
            for i in seg.start + 1..seg.end {
                for (k, c) in seg.contacts.iter().enumerate() {
                    let n = v3(t.face(&c.face).unwrap().normal);
                    let phi = t.normal_forces[i][k];
                    let fr = v3(t.friction_forces[i][k]);
                    assert!(
                        fr.norm() <= mu * phi * (1.0 + 1e-12),
                        "{name}: |f_t| > μφ at {i}"
                    );
                    assert!(
                        fr.dot(&n).abs() < 1e-9,
                        "{name}: friction not tangential at {i}"
                    );
                    // Contact point velocity by central differences of the truth poses.
                    let pv = v3(t.vertex(&c.vertex).unwrap().position);
                    let x = |j: usize| t.poses[j].r * pv + t.poses[j].t;
                    let v = (x(i + 1) - x(i - 1)) / (2.0 * dt);
                    let vt = v - n * n.dot(&v);
                    if vt.norm() > 5.0 * s.friction_velocity {
                        let cos = -fr.dot(&vt) / (fr.norm() * vt.norm());
                        assert!(cos > 0.98, "{name} sample {i}: friction at {cos} to -v");
                        assert!(
                            fr.norm() > 0.99 * mu * phi,
                            "{name}: friction not saturated at {i}"
                        );
                        opposed += 1;
                    }
                }
            }
        }
    }
    assert!(opposed > 10_000, "only {opposed} sliding samples checked");
    // With μ = 0 there is no friction at all.
    let s = scenario("cube_in_corner").unwrap().with_friction(0.0);
    let sim = simulate(&s, 5).unwrap();
    assert!(sim
        .truth
        .friction_forces
        .iter()
        .flatten()
        .all(|f| *f == [0.0; 3]));
}

#[test]
fn paper_friction_level() {
    // V-A: about 5 N of friction at a contact force of 28 N.
    let s = scenario("cube_in_corner").unwrap();
    assert!((s.friction * 28.0 - 5.0).abs() < 0.5);
}

/// Weighted spread of the pose over the free directions of a contact segment: the
/// smallest standard deviation along any unit free direction, with translations in
/// units of `unit_t` and rotations in units of `unit_r`. The free directions are the
/// null space of the contact Jacobian at the segment's middle pose (rows
/// `[nᵀ, ((x − c) × n)ᵀ]` for a rotation about the contact centroid `c`).
fn free_spread(t: &Truth, seg: &TruthSegment, unit_t: f64, unit_r: f64) -> (f64, usize) {
    let mid = &t.poses[(seg.start + seg.end) / 2];
    let pts: Vec<(Vector3<f64>, Vector3<f64>)> = seg
        .contacts
        .iter()
        .map(|c| {
            (
                v3(t.vertex(&c.vertex).unwrap().position),
                v3(t.face(&c.face).unwrap().normal),
            )
        })
        .collect();
    let c = pts
        .iter()
        .map(|(p, _)| mid.r * p + mid.t)
        .sum::<Vector3<f64>>()
        / pts.len() as f64;
    let w = [unit_t, unit_t, unit_t, unit_r, unit_r, unit_r];
    let mut a = DMatrix::zeros(pts.len(), 6);
    for (i, (p, n)) in pts.iter().enumerate() {
        let m = (mid.r * p + mid.t - c).cross(n);
        for k in 0..3 {
            a[(i, k)] = n[k] * w[k];
            a[(i, 3 + k)] = m[k] * w[3 + k];
        }
    }
    // Pose offsets from the middle pose, in the same weighted coordinates.
    let ys: Vec<Vector6<f64>> = seg
        .range()
        .map(|i| {
            let p = &t.poses[i];
            let om = rotvec(&(p.r * mid.r.transpose()));
            let e = Rotation3::from_scaled_axis(om);
            let d = p.t - c - (e * (mid.t - c));
            Vector6::new(
                d[0] / w[0],
                d[1] / w[1],
                d[2] / w[2],
                om[0] / w[3],
                om[1] / w[4],
                om[2] / w[5],
            )
        })
        .collect();
    let mean = ys.iter().sum::<Vector6<f64>>() / ys.len() as f64;
    let mut cov = nalgebra::Matrix6::zeros();
    for y in &ys {
        cov += (y - mean) * (y - mean).transpose();
    }
    cov /= ys.len() as f64;
    // Null space of A in weighted coordinates.
    let full = DMatrix::from_fn(6, 6, |i, j| if i < pts.len() { a[(i, j)] } else { 0.0 });
    let svd = full.svd(true, true);
    let vt = svd.v_t.unwrap();
    let mut free = Vec::new();
    for k in 0..6 {
        if svd.singular_values[k] < 1e-9 {
            free.push(vt.row(k).transpose());
        }
    }
    let nf = free.len();
    let nmat = DMatrix::from_fn(6, nf, |i, j| free[j][i]);
    let covd = DMatrix::from_fn(6, 6, |i, j| cov[(i, j)]);
    let sub = nmat.transpose() * covd * &nmat;
    let min_eig = sub.symmetric_eigenvalues().min();
    (min_eig.max(0.0).sqrt(), nf)
}

#[test]
fn every_free_direction_is_excited() {
    for name in scenario_names() {
        for seed in SEEDS {
            let sim = run(name, seed);
            let t = &sim.truth;
            for seg in t.contact_segments() {
                let (spread, nf) = free_spread(t, seg, 0.02, 5f64.to_radians());
                let want = match seg.contacts.len() {
                    1 => 5,
                    2 => 4,
                    3 => 3,
                    4 => 2,
                    5 => 1,
                    _ => unreachable!(),
                };
                assert_eq!(nf, want, "{name} {}: free directions", seg.formation);
                assert!(
                    spread >= 1.0,
                    "{name}/{seed} {} at {}: spread {spread:.2} (units 2 cm, 5°)",
                    seg.formation,
                    seg.start
                );
            }
        }
    }
}

#[test]
fn noise_statistics_match_the_configuration() {
    let s = scenario("cube_in_corner").unwrap();
    let sim = run("cube_in_corner", 9);
    let t = &sim.truth;
    let n = sim.samples.len() as f64;
    let mut sum = [0.0; 12];
    let mut sq = [0.0; 12];
    for (smp, (p, w)) in sim.samples.iter().zip(t.poses.iter().zip(&t.wrenches)) {
        let dw = smp.wrench - Vector6::from(*w);
        let dt = smp.pose.t - p.t;
        let dth = rotvec(&(p.r.transpose() * smp.pose.r)); // in {g}
        let e = [
            dw[0], dw[1], dw[2], dw[3], dw[4], dw[5], dt[0], dt[1], dt[2], dth[0], dth[1], dth[2],
        ];
        for k in 0..12 {
            sum[k] += e[k];
            sq[k] += e[k] * e[k];
        }
    }
    let cfg = s.noise;
    for k in 0..12 {
        let want = match k / 3 {
            0 => cfg.force,
            1 => cfg.torque,
            2 => cfg.position,
            _ => cfg.orientation,
        };
        let mean = sum[k] / n;
        let sd = (sq[k] / n - mean * mean).sqrt();
        assert!(
            (sd / want - 1.0).abs() < 0.05,
            "component {k}: std {sd:e} vs {want:e}"
        );
        assert!(
            mean.abs() < 4.0 * want / n.sqrt(),
            "component {k}: mean {mean:e}"
        );
    }
    // Without noise, the samples are the truth.
    let quiet = simulate(&s.clone().with_noise(Noise::zero()), 9).unwrap();
    for (smp, (p, w)) in quiet.samples.iter().zip(t.poses.iter().zip(&t.wrenches)) {
        assert!((smp.pose.t - p.t).amax() < 1e-15);
        assert!((smp.pose.r - p.r).amax() < 1e-15);
        assert_eq!(smp.wrench, Vector6::from(*w));
    }
}

/// Cramér–Rao bound of the v-f model (eqs. 2, 3) over the truth of CF1, with the paper's
/// inflated measurement noise (pose ×5, wrench ×50) and φ profiled out per sample.
/// Parameters: two tangent directions of the normal, d, and the vertex p (3).
fn cf1_crb(t: &Truth, noise: &Noise) -> nalgebra::Matrix6<f64> {
    let seg = t.contact_segments().next().unwrap();
    let c = &seg.contacts[0];
    let n = v3(t.face(&c.face).unwrap().normal);
    let p = v3(t.vertex(&c.vertex).unwrap().position);
    let ea = n
        .cross(&Vector3::x())
        .try_normalize(1e-9)
        .unwrap_or_else(|| n.cross(&Vector3::y()).normalize());
    let eb = n.cross(&ea);
    let (st, sr) = (5.0 * noise.position, 5.0 * noise.orientation);
    let (sf, sm) = (50.0 * noise.force, 50.0 * noise.torque);
    let sinv = nalgebra::Matrix6::from_diagonal(&Vector6::new(
        sf.powi(-2),
        sf.powi(-2),
        sf.powi(-2),
        sm.powi(-2),
        sm.powi(-2),
        sm.powi(-2),
    ));
    let mut info = nalgebra::Matrix6::zeros();
    for i in seg.range() {
        let pose = &t.poses[i];
        let phi = t.normal_forces[i][0];
        let x = pose.r * p + pose.t;
        let ng = pose.r.transpose() * n;
        // Pose equation h = n·(R p + t) − d.
        let var_h = st * st + sr * sr * p.cross(&ng).norm_squared();
        let rt = pose.r.transpose();
        let jh = Vector6::new(ea.dot(&x), eb.dot(&x), -1.0, ng[0], ng[1], ng[2]);
        info += jh * jh.transpose() / var_h;
        // Wrench equation w = φ [Rᵀn; p × Rᵀn].
        let g = Vector6::new(
            ng[0],
            ng[1],
            ng[2],
            p.cross(&ng)[0],
            p.cross(&ng)[1],
            p.cross(&ng)[2],
        );
        let col = |u: Vector3<f64>| {
            let m = p.cross(&u);
            Vector6::new(u[0], u[1], u[2], m[0], m[1], m[2]) * phi
        };
        let mut j = nalgebra::Matrix6::zeros();
        j.set_column(0, &col(rt * ea));
        j.set_column(1, &col(rt * eb));
        for k in 0..3 {
            let m = Vector3::ith(k, 1.0).cross(&ng) * phi;
            j.set_column(3 + k, &Vector6::new(0.0, 0.0, 0.0, m[0], m[1], m[2]));
        }
        let gsg = (g.transpose() * sinv * g)[0];
        let proj = sinv - sinv * g * g.transpose() * sinv / gsg;
        info += j.transpose() * proj * j;
    }
    info.try_inverse()
        .expect("CF1 information must be full rank")
}

#[test]
fn cf1_excitation_supports_the_papers_accuracy() {
    // Fig. 5: 2σ of d1 6.5 mm; of v1 1.36, 1.16, 6.37 mm.
    let s = scenario("cube_in_corner").unwrap();
    for seed in [0u64, 1, 2] {
        let sim = run("cube_in_corner", seed);
        let cov = cf1_crb(&sim.truth, &s.noise);
        let two_sigma: Vec<f64> = (2..6).map(|k| 2.0 * cov[(k, k)].sqrt() * 1e3).collect();
        println!(
            "seed {seed}: CRB 2σ d1 {:.2} mm, v1 {:.2} {:.2} {:.2} mm",
            two_sigma[0], two_sigma[1], two_sigma[2], two_sigma[3]
        );
        let paper = [6.5211, 1.3551, 1.1649, 6.3659];
        for k in 0..4 {
            assert!(
                two_sigma[k] < paper[k],
                "seed {seed}: CRB 2σ {k} = {:.2} mm exceeds the paper's {}",
                two_sigma[k],
                paper[k]
            );
        }
    }
}

/// Structural equality of JSON values, numbers to 1e-12 relative (serde_json parses
/// floats to within an ulp or two).
fn same_json(a: &serde_json::Value, b: &serde_json::Value) -> bool {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            (x - y).abs() <= 1e-12 * x.abs().max(y.abs()).max(1.0)
        }
        (V::Array(x), V::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same_json(p, q))
        }
        (V::Object(x), V::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| same_json(v, w)))
        }
        _ => a == b,
    }
}

#[test]
fn scenarios_round_trip_through_serde_and_truth_serialises() {
    for name in scenario_names() {
        let s = scenario(name).unwrap();
        let json = serde_json::to_value(&s).unwrap();
        let back: Scenario = serde_json::from_value(json.clone()).unwrap();
        assert!(
            same_json(&serde_json::to_value(&back).unwrap(), &json),
            "{name}: JSON round trip"
        );
        let ron = ron::to_string(&s).unwrap();
        let back: Scenario = ron::from_str(&ron).unwrap();
        assert_eq!(back, s);
    }
    let sim = run("contact_loss", 0);
    let v: serde_json::Value = serde_json::to_value(&sim.truth).unwrap();
    assert_eq!(v["segments"][0]["kind"], "free");
    assert_eq!(v["poses"].as_array().unwrap().len(), sim.samples.len());
    let q = &v["poses"][500]["q"];
    let p = sim.truth.poses[500].wxyz();
    assert!((q[0].as_f64().unwrap() - p[0]).abs() < 1e-12);
}

#[test]
fn bad_scenarios_are_typed_errors() {
    let base = scenario("cube_in_corner").unwrap();
    let mut s = base.clone();
    s.rate_hz = 0.0;
    assert!(matches!(simulate(&s, 0), Err(SimError::InvalidRate { .. })));
    let mut s = base.clone();
    s.noise.force = -1.0;
    assert!(matches!(
        simulate(&s, 0),
        Err(SimError::InvalidNoise { field: "force", .. })
    ));
    let mut s = base.clone();
    if let Step::Contact { contacts, .. } = &mut s.script[1] {
        contacts[0].vertex = "v99".into();
    }
    assert!(matches!(
        simulate(&s, 0),
        Err(SimError::UnknownVertex { step: 1, .. })
    ));
    let mut s = base.clone();
    if let Step::Contact { contacts, .. } = &mut s.script[1] {
        contacts[0].face = "f9".into();
    }
    assert!(matches!(
        simulate(&s, 0),
        Err(SimError::UnknownFace { step: 1, .. })
    ));
    let mut s = base.clone();
    s.script.clear();
    assert!(matches!(simulate(&s, 0), Err(SimError::EmptyScript { .. })));
    let mut s = base.clone();
    s.force.swing = 30.0;
    assert!(matches!(
        simulate(&s, 0),
        Err(SimError::InvalidForce { .. })
    ));
    // Excessive excitation tips the cube into the floor: reported, not panicking.
    let mut s = base.clone();
    if let Step::Contact { excitation, .. } = &mut s.script[1] {
        for m in excitation.iter_mut() {
            m.amplitude *= 4.0;
        }
    }
    match simulate(&s, 0) {
        Err(SimError::Penetration { step: 1, depth, .. }) => assert!(depth > 0.0),
        other => panic!(
            "expected a penetration in step 1, got {:?}",
            other.map(|_| ())
        ),
    }
}

#[test]
fn fifty_seeds_simulate_cleanly() {
    // The estimator tests average over up to 50 seeds: every one must simulate, with no
    // vertex penetrating a face (simulate checks every sample and would report it).
    for name in scenario_names() {
        let s = scenario(name).unwrap();
        for seed in 0..50 {
            if let Err(e) = simulate(&s, seed) {
                panic!("{name} seed {seed}: {e}");
            }
        }
    }
}

/// `Truth::settled`: every sample from a contact change to its settled sample is a
/// transient one, and the settled sample is not; on every built-in scenario.
#[test]
fn settled_is_the_first_sample_after_a_transition_s_transient() {
    let mut checked = 0;
    for name in scenario_names() {
        let sim = run(name, 2);
        let t = &sim.truth;
        for c in t.transitions() {
            let s = t.settled(c);
            assert!(s >= c);
            for k in c..s {
                assert_eq!(t.segment_at(k).unwrap().kind, SegmentKind::Transient);
            }
            assert_ne!(t.segment_at(s).unwrap().kind, SegmentKind::Transient);
            checked += 1;
        }
    }
    assert!(checked >= 12, "{checked} transitions checked");
}
