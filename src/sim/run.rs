//! The simulation itself: legs (one per script step), their trajectories, forces, noise.

use super::kinematics::{ominus, oplus, Geometry, Link};
use super::*;
use crate::geometry::{Plane, Pose, Sample};
use nalgebra::{Matrix6, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::collections::HashMap;
use std::f64::consts::PI;

/// Final (or initial) speed of a transfer, in units of its displacement per window.
const LAMBDA: f64 = 1.0;
/// Fraction of a step used for the transfer into its base after a loss.
const ENTRY: f64 = 0.12;
/// Fraction of a step used for the transfer to the next contact before a gain.
const EXIT: f64 = 0.10;
/// Fraction of a step over which the excitation envelope ramps up or down.
const RAMP: f64 = 0.06;
/// Fraction of a free step over which its rotation completes.
const FREE_ROT: f64 = 0.75;
/// Penetration tolerance (m).
const PENETRATION_TOL: f64 = 1e-10;
/// Step (s) of the finite difference giving contact point velocities.
const VEL_H: f64 = 1e-4;
/// Decay time (s) and ringing frequency (Hz) of an impact.
const IMPACT_TAU: f64 = 0.25;
const IMPACT_HZ: f64 = 1.5;

/// Quintic smoothstep on [0, 1], clamped: C² with zero end slopes.
fn smooth(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (x * (6.0 * x - 15.0) + 10.0)
}

/// Cubic Hermite from 0 to 1 on [0, 1] with end slopes `m0`, `m1`, clamped outside.
fn hermite(x: f64, m0: f64, m1: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let x2 = x * x;
    let x3 = x2 * x;
    (3.0 * x2 - 2.0 * x3) + m0 * (x3 - 2.0 * x2 + x) + m1 * (x3 - x2)
}

struct ExcMode {
    dir: Vector6<f64>,
    k: [f64; 2],
    ph: [f64; 2],
}

struct Impact {
    /// (vertex, face, peak force, tangential direction angle)
    points: Vec<(usize, usize, f64, f64)>,
}

struct Leg {
    step: usize,
    free: bool,
    links: Vec<Link>,
    start: usize,
    transient: usize,
    end: usize, // exclusive
    t0: f64,
    t1: f64,
    base: Pose,
    pivot: Vector3<f64>,
    xi_s: Vector6<f64>,
    xi_e: Vector6<f64>,
    depart: bool,
    approach: bool,
    bump: Vector3<f64>,
    a_in: f64,
    b_out: f64,
    modes: Vec<ExcMode>,
    /// Links gained at the start (ramp their force over the transient).
    gained: Vec<usize>,
    /// Links lost at the end (unload their force over the exit).
    unload: Vec<usize>,
    impact: Option<Impact>,
}

impl Leg {
    fn tau(&self, t: f64) -> f64 {
        (t - self.t0) / (self.t1 - self.t0)
    }

    /// Pose at time `t` (noiseless), projected onto the leg's contacts.
    fn pose(&self, geo: &Geometry, t: f64) -> Result<Pose, f64> {
        let tau = self.tau(t);
        if self.free {
            let s_t = hermite(
                tau,
                if self.depart { LAMBDA } else { 0.0 },
                if self.approach { LAMBDA } else { 0.0 },
            );
            let s_r = hermite(tau / FREE_ROT, if self.depart { LAMBDA } else { 0.0 }, 0.0);
            let b = (PI * tau.clamp(0.0, 1.0)).sin();
            let mut xi = Vector6::zeros();
            for k in 0..3 {
                xi[k] = s_t * self.xi_e[k] + b * self.bump[k];
                xi[3 + k] = s_r * self.xi_e[3 + k];
            }
            return Ok(oplus(&self.base, &self.pivot, &xi));
        }
        let s_in = if self.a_in > 0.0 {
            hermite(tau / self.a_in, if self.depart { LAMBDA } else { 0.0 }, 0.0)
        } else {
            1.0
        };
        let s_out = hermite(
            (tau - (1.0 - self.b_out)) / self.b_out,
            0.0,
            if self.approach { LAMBDA } else { 0.0 },
        );
        let w = smooth((tau - self.a_in) / RAMP) * smooth((1.0 - self.b_out - tau) / RAMP);
        let mut xi = self.xi_s * (1.0 - s_in) + self.xi_e * s_out;
        if w > 0.0 {
            let te = (tau - self.a_in) / (1.0 - self.a_in - self.b_out);
            for m in &self.modes {
                let u = 0.85 * (2.0 * PI * m.k[0] * te + m.ph[0]).sin()
                    + 0.15 * (2.0 * PI * m.k[1] * te + m.ph[1]).sin();
                xi += m.dir * (w * u);
            }
        }
        geo.project(&oplus(&self.base, &self.pivot, &xi), &self.links)
    }
}

struct ForceKey {
    mean: f64,
    period: [f64; 2],
    ph: [f64; 2],
}

impl ForceKey {
    fn phi(&self, swing: f64, t: f64) -> f64 {
        self.mean
            + swing
                * (0.8 * (2.0 * PI * t / self.period[0] + self.ph[0]).sin()
                    + 0.2 * (2.0 * PI * t / self.period[1] + self.ph[1]).sin())
    }
}

fn unit(a: [f64; 3]) -> Option<Vector3<f64>> {
    let v = Vector3::from(a);
    let n = v.norm();
    (n.is_finite() && n > 0.0).then(|| v / n)
}

fn validate(s: &Scenario) -> Result<(), SimError> {
    if !(s.rate_hz.is_finite() && s.rate_hz > 0.0) {
        return Err(SimError::InvalidRate { rate_hz: s.rate_hz });
    }
    if s.script.is_empty() {
        return Err(SimError::EmptyScript {
            scenario: s.name.clone(),
        });
    }
    for (field, value) in [
        ("force", s.noise.force),
        ("torque", s.noise.torque),
        ("position", s.noise.position),
        ("orientation", s.noise.orientation),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(SimError::InvalidNoise { field, value });
        }
    }
    if !(s.friction.is_finite()
        && s.friction >= 0.0
        && s.friction_velocity.is_finite()
        && s.friction_velocity > 0.0)
    {
        return Err(SimError::InvalidFriction {
            mu: s.friction,
            v0: s.friction_velocity,
        });
    }
    let f = s.force;
    if !(f.mean.is_finite()
        && f.swing.is_finite()
        && f.swing >= 0.0
        && 0.9 * f.mean > f.swing
        && f.period.is_finite()
        && f.period > 0.0)
    {
        return Err(SimError::InvalidForce {
            mean: f.mean,
            swing: f.swing,
            period: f.period,
        });
    }
    if s.object.vertices.is_empty()
        || s.object
            .vertices
            .iter()
            .any(|v| v.position.iter().any(|x| !x.is_finite()))
    {
        return Err(SimError::DegenerateObject {
            object: s.object.name.clone(),
        });
    }
    Ok(())
}

/// Simulate scenario `s` with `seed`: the noisy samples and the ground truth.
///
/// Contacts hold exactly through the pose equation (2); the noiseless wrench is
/// `Σ_i G_i φ_i` (eqs. 3, 9) plus friction and impact disturbances; the measurement
/// noise follows the crate's conventions. Deterministic in `(s, seed)`.
pub fn simulate(s: &Scenario, seed: u64) -> Result<Simulation, SimError> {
    validate(s)?;
    let dt = 1.0 / s.rate_hz;
    let vid: HashMap<&str, usize> = s
        .object
        .vertices
        .iter()
        .enumerate()
        .map(|(i, v)| (v.id.as_str(), i))
        .collect();
    let fid: HashMap<&str, usize> = s
        .faces
        .iter()
        .enumerate()
        .map(|(i, f)| (f.id.as_str(), i))
        .collect();
    let mut faces = Vec::with_capacity(s.faces.len());
    for f in &s.faces {
        let n = Vector3::from(f.normal);
        let len = n.norm();
        if !(len.is_finite() && len > 0.0 && f.offset.is_finite()) {
            return Err(SimError::DegenerateFace { face: f.id.clone() });
        }
        faces.push(Plane {
            n: n / len,
            d: f.offset / len,
        });
    }
    let vertices: Vec<Vector3<f64>> = s
        .object
        .vertices
        .iter()
        .map(|v| Vector3::from(v.position))
        .collect();
    let centroid = vertices.iter().sum::<Vector3<f64>>() / vertices.len() as f64;
    let scale = vertices
        .iter()
        .map(|v| (v - centroid).norm())
        .fold(0.0, f64::max)
        .max(1e-3);
    let geo = Geometry {
        vertices,
        faces,
        scale,
    };

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut noise_rng = ChaCha8Rng::seed_from_u64(seed);
    noise_rng.set_stream(1);

    // Resolve contacts, force keys (in order of first appearance), projected bases.
    let mut step_links: Vec<Vec<Link>> = Vec::with_capacity(s.script.len());
    let mut keys: Vec<Link> = Vec::new();
    for (i, st) in s.script.iter().enumerate() {
        if st.samples() == 0 {
            return Err(SimError::EmptyStep { step: i });
        }
        let mut links = Vec::new();
        for c in st.contacts() {
            let v = *vid.get(c.vertex.as_str()).ok_or(SimError::UnknownVertex {
                step: i,
                vertex: c.vertex.clone(),
            })?;
            let f = *fid.get(c.face.as_str()).ok_or(SimError::UnknownFace {
                step: i,
                face: c.face.clone(),
            })?;
            let l = Link { v, f };
            if !links.contains(&l) {
                links.push(l);
            }
            if !keys.contains(&l) {
                keys.push(l);
            }
        }
        step_links.push(links);
    }
    let fkeys: Vec<ForceKey> = keys
        .iter()
        .map(|_| {
            let mean = s.force.mean * (1.0 + 0.1 * (2.0 * rng.random::<f64>() - 1.0));
            let p0 = s.force.period * (1.0 + 0.2 * (2.0 * rng.random::<f64>() - 1.0));
            ForceKey {
                mean,
                period: [p0, 0.41 * p0],
                ph: [
                    rng.random::<f64>() * 2.0 * PI,
                    rng.random::<f64>() * 2.0 * PI,
                ],
            }
        })
        .collect();
    let key_of = |l: &Link| keys.iter().position(|k| k == l).unwrap_or(0);

    let mut bases: Vec<Option<Pose>> = Vec::with_capacity(s.script.len());
    for (i, st) in s.script.iter().enumerate() {
        match st {
            Step::Free { .. } => bases.push(None),
            Step::Contact { base, .. } => {
                let b = geo
                    .project(&base.pose(), &step_links[i])
                    .map_err(|residual| SimError::Unreachable { step: i, residual })?;
                bases.push(Some(b));
            }
        }
    }

    // Build the legs.
    let n_steps = s.script.len();
    let mut legs: Vec<Leg> = Vec::with_capacity(n_steps);
    let mut cursor = 0usize;
    let mut prev_end: Option<Pose> = None;
    for (i, st) in s.script.iter().enumerate() {
        let start = cursor;
        let end = start + st.transient() + st.samples();
        cursor = end;
        let t0 = start as f64 * dt;
        let t1 = end as f64 * dt;
        let links = step_links[i].clone();
        let prev_links: &[Link] = if i > 0 { &step_links[i - 1] } else { &[] };
        let next_links: Option<&[Link]> = step_links.get(i + 1).map(|v| v.as_slice());
        let gained: Vec<usize> = (0..links.len())
            .filter(|&k| i > 0 && !prev_links.contains(&links[k]))
            .collect();
        let lost_at_start: Vec<Link> = prev_links
            .iter()
            .filter(|l| !links.contains(l))
            .copied()
            .collect();
        let (gain_next, lose_next) = match next_links {
            Some(nl) => (
                nl.iter().any(|l| !links.contains(l)),
                links.iter().any(|l| !nl.contains(l)),
            ),
            None => (false, false),
        };
        let unload: Vec<usize> = match next_links {
            Some(nl) => (0..links.len())
                .filter(|&k| !nl.contains(&links[k]))
                .collect(),
            None => Vec::new(),
        };
        // End pose of this leg = start pose of the next.
        let end_pose = |start_pose: Option<&Pose>| -> Result<Option<Pose>, SimError> {
            let Some(nl) = next_links else {
                return Ok(None);
            };
            match (&s.script[i + 1], bases[i + 1]) {
                (Step::Contact { .. }, Some(nb)) => {
                    if !lose_next {
                        Ok(Some(nb))
                    } else if !gain_next {
                        Ok(bases[i].or(start_pose.copied()))
                    } else {
                        let mut all = links.clone();
                        all.extend(nl.iter().filter(|l| !links.contains(l)));
                        geo.project(&nb, &all)
                            .map(Some)
                            .map_err(|residual| SimError::Unreachable {
                                step: i + 1,
                                residual,
                            })
                    }
                }
                _ => Ok(bases[i].or(start_pose.copied())),
            }
        };
        let duration = t1 - t0;
        let tr_time = st.transient() as f64 * dt;
        let leg = match st {
            Step::Free {
                lift, turn, impact, ..
            } => {
                let lift = Vector3::from(*lift);
                let (start_pose, end_p, bump) = match prev_end {
                    None => {
                        let e = end_pose(None)?.unwrap_or_else(Pose::identity);
                        let c = geo.pivot(&e, &[]);
                        let xi = Vector6::new(lift[0], lift[1], lift[2], turn[0], turn[1], turn[2]);
                        (oplus(&e, &c, &xi), e, Vector3::zeros())
                    }
                    Some(sp) => match end_pose(Some(&sp))? {
                        Some(e) if next_links.is_some_and(|nl| !nl.is_empty()) => (sp, e, lift),
                        _ => {
                            let c = geo.pivot(&sp, &[]);
                            let xi = Vector6::new(lift[0], lift[1], lift[2], 0.0, 0.0, 0.0);
                            (sp, oplus(&sp, &c, &xi), Vector3::zeros())
                        }
                    },
                };
                let pivot = geo.pivot(&start_pose, &[]);
                let impact = make_impact(&mut rng, *impact, st.transient(), &[], &lost_at_start);
                prev_end = Some(end_p);
                Leg {
                    step: i,
                    free: true,
                    links,
                    start,
                    transient: st.transient(),
                    end,
                    t0,
                    t1,
                    base: start_pose,
                    pivot,
                    xi_s: Vector6::zeros(),
                    xi_e: ominus(&start_pose, &end_p, &pivot),
                    depart: !lost_at_start.is_empty(),
                    approach: gain_next,
                    bump,
                    a_in: 0.0,
                    b_out: 1.0,
                    modes: Vec::new(),
                    gained: Vec::new(),
                    unload: Vec::new(),
                    impact,
                }
            }
            Step::Contact {
                excitation, impact, ..
            } => {
                let base = bases[i].unwrap_or_else(Pose::identity);
                let start_pose = prev_end.unwrap_or(base);
                let end_p = end_pose(Some(&start_pose))?.unwrap_or(base);
                let pivot = geo.pivot(&base, &links);
                let xi_s = ominus(&base, &start_pose, &pivot);
                let xi_e = ominus(&base, &end_p, &pivot);
                let a_in = if xi_s.norm() < 1e-12 {
                    (tr_time + 0.5) / duration
                } else {
                    ENTRY + tr_time / duration
                };
                let b_out = if gain_next { EXIT } else { 0.02 };
                if a_in + b_out + 2.0 * RAMP > 0.9 {
                    return Err(SimError::StepTooShort {
                        step: i,
                        seconds: duration,
                    });
                }
                let proj: Matrix6<f64> = geo.tangent_projector(&base, &links, &pivot);
                let exc_seconds = duration * (1.0 - a_in - b_out);
                let kmax = (exc_seconds / 4.0).max(1.0);
                let mut modes = Vec::with_capacity(excitation.len());
                for (j, m) in excitation.iter().enumerate() {
                    let axis = unit(m.axis).filter(|_| m.amplitude.is_finite());
                    let Some(axis) = axis else {
                        return Err(SimError::InvalidMode { step: i, mode: j });
                    };
                    let mut dir = Vector6::zeros();
                    let off = if m.kind == ModeKind::Rotation { 3 } else { 0 };
                    for k in 0..3 {
                        dir[off + k] = axis[k] * m.amplitude;
                    }
                    let jf = j as f64;
                    modes.push(ExcMode {
                        dir: proj * dir,
                        k: [(2.0 + 1.5 * jf).min(kmax), (5.1 + 2.3 * jf).min(kmax)],
                        ph: [
                            rng.random::<f64>() * 2.0 * PI,
                            rng.random::<f64>() * 2.0 * PI,
                        ],
                    });
                }
                let gained_links: Vec<Link> = gained.iter().map(|&k| links[k]).collect();
                let impact = make_impact(
                    &mut rng,
                    *impact,
                    st.transient(),
                    &gained_links,
                    &lost_at_start,
                );
                prev_end = Some(end_p);
                Leg {
                    step: i,
                    free: false,
                    links,
                    start,
                    transient: st.transient(),
                    end,
                    t0,
                    t1,
                    base,
                    pivot,
                    xi_s,
                    xi_e,
                    depart: !lost_at_start.is_empty(),
                    approach: gain_next,
                    bump: Vector3::zeros(),
                    a_in,
                    b_out,
                    modes,
                    gained,
                    unload,
                    impact,
                }
            }
        };
        legs.push(leg);
    }

    // Sample every leg.
    let n = cursor;
    let mut samples = Vec::with_capacity(n);
    let mut poses = Vec::with_capacity(n);
    let mut wrenches = Vec::with_capacity(n);
    let mut normal_forces = Vec::with_capacity(n);
    let mut friction_forces = Vec::with_capacity(n);
    let mut disturbances = Vec::with_capacity(n);
    let mut segments = Vec::new();
    let mu = s.friction;
    let v0 = s.friction_velocity;
    for leg in &legs {
        let formation = s.script[leg.step].formation().to_string();
        let contacts: Vec<TruthContact> = leg
            .links
            .iter()
            .map(|l| TruthContact {
                vertex: s.object.vertices[l.v].id.clone(),
                face: s.faces[l.f].id.clone(),
            })
            .collect();
        if leg.transient > 0 {
            segments.push(TruthSegment {
                start: leg.start,
                end: leg.start + leg.transient - 1,
                kind: SegmentKind::Transient,
                formation: formation.clone(),
                contacts: contacts.clone(),
                step: leg.step,
            });
        }
        segments.push(TruthSegment {
            start: leg.start + leg.transient,
            end: leg.end - 1,
            kind: if leg.free {
                SegmentKind::Free
            } else {
                SegmentKind::Contact
            },
            formation,
            contacts,
            step: leg.step,
        });
        let tr_time = leg.transient as f64 * dt;
        for idx in leg.start..leg.end {
            let t = idx as f64 * dt;
            let fail = |residual| SimError::ProjectionFailed {
                step: leg.step,
                sample: idx,
                residual,
            };
            let p = leg.pose(&geo, t).map_err(fail)?;
            let ph = leg.pose(&geo, t + VEL_H).map_err(fail)?;
            // Non-penetration of every vertex into every face.
            for (vi, v) in geo.vertices.iter().enumerate() {
                let x = p.transform(v);
                for (fi, f) in geo.faces.iter().enumerate() {
                    let dist = f.signed_distance(&x);
                    if dist < -PENETRATION_TOL {
                        return Err(SimError::Penetration {
                            step: leg.step,
                            sample: idx,
                            vertex: s.object.vertices[vi].id.clone(),
                            face: s.faces[fi].id.clone(),
                            depth: -dist,
                        });
                    }
                }
            }
            let tau = leg.tau(t);
            let mut w = Vector6::zeros();
            let mut phis = Vec::with_capacity(leg.links.len());
            let mut fric = Vec::with_capacity(leg.links.len());
            for (k, l) in leg.links.iter().enumerate() {
                let key = &fkeys[key_of(l)];
                let mut phi = key.phi(s.force.swing, t);
                if leg.gained.contains(&k) && leg.transient > 0 {
                    phi *= smooth((t - leg.t0) / tr_time);
                }
                if leg.unload.contains(&k) {
                    let u = leg.b_out.max(0.1);
                    phi *= 1.0 - 0.7 * smooth((tau - (1.0 - u)) / u);
                }
                let n = geo.faces[l.f].n;
                let x0 = p.transform(&geo.vertices[l.v]);
                let x1 = ph.transform(&geo.vertices[l.v]);
                let vel = (x1 - x0) / VEL_H;
                let vt = vel - n * n.dot(&vel);
                let speed = vt.norm();
                let ft = if speed > 0.0 {
                    -vt * (mu * phi * (speed / v0).tanh() / speed)
                } else {
                    Vector3::zeros()
                };
                let fw = n * phi + ft;
                w += wrench_at(&p, &geo.vertices[l.v], &fw);
                phis.push(phi);
                fric.push([ft[0], ft[1], ft[2]]);
            }
            let mut dist_w = Vector6::zeros();
            if let Some(imp) = &leg.impact {
                let tl = t - leg.t0;
                if idx < leg.start + leg.transient {
                    let g = (-tl / IMPACT_TAU).exp()
                        * (2.0 * PI * IMPACT_HZ * tl).cos()
                        * (1.0 - smooth(tl / tr_time));
                    for &(v, f, amp, ang) in &imp.points {
                        let n = geo.faces[f].n;
                        let e1 = crate::geometry::any_perp(&n);
                        let e2 = n.cross(&e1);
                        let dir = n + (e1 * ang.cos() + e2 * ang.sin()) * 0.3;
                        dist_w += wrench_at(&p, &geo.vertices[v], &(dir * (amp * g)));
                    }
                }
            }
            w += dist_w;
            // Measurement noise.
            let mut wn = w;
            for k in 0..6 {
                let sd = if k < 3 { s.noise.force } else { s.noise.torque };
                let z: f64 = noise_rng.sample(StandardNormal);
                wn[k] += sd * z;
            }
            let mut dz = Vector6::zeros();
            for k in 0..6 {
                let sd = if k < 3 {
                    s.noise.position
                } else {
                    s.noise.orientation
                };
                let z: f64 = noise_rng.sample(StandardNormal);
                dz[k] = sd * z;
            }
            samples.push(Sample {
                t,
                pose: p.perturbed(&dz),
                wrench: wn,
            });
            poses.push(p);
            wrenches.push([w[0], w[1], w[2], w[3], w[4], w[5]]);
            normal_forces.push(phis);
            friction_forces.push(fric);
            disturbances.push([
                dist_w[0], dist_w[1], dist_w[2], dist_w[3], dist_w[4], dist_w[5],
            ]);
        }
    }

    let truth = Truth {
        scenario: s.name.clone(),
        seed,
        rate_hz: s.rate_hz,
        friction: s.friction,
        friction_velocity: s.friction_velocity,
        noise: s.noise,
        faces: s
            .faces
            .iter()
            .zip(&geo.faces)
            .map(|(f, p)| TruthFace {
                id: f.id.clone(),
                normal: [p.n[0], p.n[1], p.n[2]],
                offset: p.d,
            })
            .collect(),
        vertices: s
            .object
            .vertices
            .iter()
            .map(|v| TruthVertex {
                id: v.id.clone(),
                position: v.position,
            })
            .collect(),
        object_faces: object_faces(&s.object, &vid, &geo),
        segments,
        poses,
        wrenches,
        normal_forces,
        friction_forces,
        disturbances,
    };
    Ok(Simulation { samples, truth })
}

/// The wrench in `{g}` about the gripper origin of a force `f_w` (in `{w}`) applied at
/// object point `p_g`: `f_g = Rᵀ f_w`, `m = p × f_g` (the column of eq. 9 times φ).
fn wrench_at(pose: &Pose, p_g: &Vector3<f64>, f_w: &Vector3<f64>) -> Vector6<f64> {
    let fg = pose.r.transpose() * f_w;
    let m = p_g.cross(&fg);
    Vector6::new(fg[0], fg[1], fg[2], m[0], m[1], m[2])
}

fn make_impact(
    rng: &mut ChaCha8Rng,
    peak: f64,
    transient: usize,
    gained: &[Link],
    lost: &[Link],
) -> Option<Impact> {
    let at = if gained.is_empty() { lost } else { gained };
    if transient == 0 || at.is_empty() || !(peak.is_finite() && peak > 0.0) {
        return None;
    }
    let share = peak / at.len() as f64;
    Some(Impact {
        points: at
            .iter()
            .map(|l| {
                let amp = share * (0.75 + 0.5 * rng.random::<f64>());
                (l.v, l.f, amp, rng.random::<f64>() * 2.0 * PI)
            })
            .collect(),
    })
}

fn object_faces(obj: &Object, vid: &HashMap<&str, usize>, geo: &Geometry) -> Vec<TruthObjectFace> {
    let centroid = geo.vertices.iter().sum::<Vector3<f64>>() / geo.vertices.len().max(1) as f64;
    obj.faces
        .iter()
        .filter_map(|f| {
            let pts: Vec<Vector3<f64>> = f
                .vertices
                .iter()
                .filter_map(|id| vid.get(id.as_str()).map(|&i| geo.vertices[i]))
                .collect();
            if pts.len() < 3 {
                return None;
            }
            let c = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
            // Largest cross product among pairs gives a robust normal.
            let mut best = Vector3::zeros();
            for a in &pts {
                for b in &pts {
                    let cr = (a - c).cross(&(b - c));
                    if cr.norm() > best.norm() {
                        best = cr;
                    }
                }
            }
            let mut n = best.try_normalize(1e-15)?;
            if n.dot(&(c - centroid)) < 0.0 {
                n = -n;
            }
            Some(TruthObjectFace {
                id: f.id.clone(),
                vertices: f.vertices.clone(),
                normal: [n[0], n[1], n[2]],
                offset: n.dot(&c),
            })
        })
        .collect()
}
