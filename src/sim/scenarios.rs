//! Built-in scenarios: the paper's cube in a corner (V, Fig. 5), a contact-loss variant,
//! and for generality a tilted box, the cube grasped at an angle, and an object that is
//! not a box (a triangular frustum) at another sample rate.

use super::*;
use crate::geometry::{exp_so3, Plane};
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

const NAMES: &[&str] = &[
    "cube_in_corner",
    "contact_loss",
    "tilted_box",
    "cube_rotated_grasp",
    "prism_in_corner",
];

/// Names of the built-in scenarios.
pub fn scenario_names() -> &'static [&'static str] {
    NAMES
}

/// A built-in scenario by name.
pub fn scenario(name: &str) -> Option<Scenario> {
    match name {
        "cube_in_corner" => Some(cube_in_corner()),
        "contact_loss" => Some(contact_loss()),
        "tilted_box" => Some(tilted_box()),
        "cube_rotated_grasp" => Some(cube_rotated_grasp()),
        "prism_in_corner" => Some(prism_in_corner()),
        _ => None,
    }
}

/// `cube_in_corner` with the cube held turned by 0.5 rad (29°) about the gripper's z
/// axis: the same motion, contacts and forces in `{w}`, but the cube's edges are no
/// longer along the gripper's x and y axes (its bottom face stays perpendicular to z).
/// The library's `box` hypotheses that assume edges along `ex` or `ey` are false
/// here; those along `ez` still hold.
fn cube_rotated_grasp() -> Scenario {
    let mut sc = cube_in_corner();
    let q = exp_so3(&Vector3::new(0.0, 0.0, 0.5));
    for v in &mut sc.object.vertices {
        let p = q.transpose() * Vector3::from(v.position);
        v.position = [p[0], p[1], p[2]];
    }
    for st in &mut sc.script {
        if let Step::Contact { base, .. } = st {
            let b = base.pose();
            *base = PoseSpec::from_pose(&crate::geometry::Pose { r: b.r * q, t: b.t });
        }
    }
    sc.name = "cube_rotated_grasp".into();
    sc.description =
        "The paper's cube in a corner, held turned 29° about the gripper's z axis".into();
    sc
}

fn deg(x: f64) -> f64 {
    x.to_radians()
}

/// A box `[min, max]` in `{g}`. Corner naming (signs of x, y, z; `+` is the max side,
/// `+z` is the bottom, away from the gripper): v1 `+++`, v2 `−++`, v3 `−−+`, v4 `++−`,
/// v5 `−+−`, v6 `+−+`, v7 `+−−`, v8 `−−−`. So v1..v5 are the contact vertices of the
/// paper's experiment in order of first contact.
fn box_object(name: &str, min: [f64; 3], max: [f64; 3]) -> Object {
    let signs: [(&str, [i8; 3]); 8] = [
        ("v1", [1, 1, 1]),
        ("v2", [-1, 1, 1]),
        ("v3", [-1, -1, 1]),
        ("v4", [1, 1, -1]),
        ("v5", [-1, 1, -1]),
        ("v6", [1, -1, 1]),
        ("v7", [1, -1, -1]),
        ("v8", [-1, -1, -1]),
    ];
    let pick = |s: [i8; 3]| -> [f64; 3] {
        let mut p = [0.0; 3];
        for k in 0..3 {
            p[k] = if s[k] > 0 { max[k] } else { min[k] };
        }
        p
    };
    let vertices = signs
        .iter()
        .map(|(id, s)| NamedPoint {
            id: id.to_string(),
            position: pick(*s),
        })
        .collect();
    let face = |id: &str, axis: usize, sign: i8| ObjectFace {
        id: id.to_string(),
        vertices: signs
            .iter()
            .filter(|(_, s)| s[axis] == sign)
            .map(|(v, _)| v.to_string())
            .collect(),
    };
    Object {
        name: name.to_string(),
        vertices,
        faces: vec![
            face("bottom", 2, 1),
            face("top", 2, -1),
            face("side_x+", 0, 1),
            face("side_x-", 0, -1),
            face("side_y+", 1, 1),
            face("side_y-", 1, -1),
        ],
    }
}

fn vtx(obj: &Object, id: &str) -> Vector3<f64> {
    obj.vertices
        .iter()
        .find(|v| v.id == id)
        .map(|v| Vector3::from(v.position))
        .unwrap_or_else(Vector3::zeros)
}

fn plane(f: &NamedPlane) -> Plane {
    Plane::from_abcd([f.normal[0], f.normal[1], f.normal[2], f.offset])
}

/// Orthonormal frame `[e1 e2 n]` of a face (columns), `e1` along the projection of `x`.
fn face_frame(n: &Vector3<f64>) -> Matrix3<f64> {
    let x = Vector3::x();
    let e1 = (x - n * n.dot(&x)).normalize();
    let e2 = n.cross(&e1);
    Matrix3::from_columns(&[e1, e2, *n])
}

/// The object flat on a face with frame `f`: `{g}`'s z axis along −n (bottom face down),
/// `{g}`'s y axis along the face's e1 turned by `yaw` about n.
fn flat(f: &Matrix3<f64>, yaw: f64) -> Matrix3<f64> {
    let r5 = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    f * exp_so3(&(Vector3::z() * yaw)) * r5
}

/// Tilt `r` about the axis `n × h` (h: the part of `r h_g` orthogonal to `n`) by `angle`:
/// the side of the object along `h` goes down (toward −n).
fn tilt(
    r: &Matrix3<f64>,
    n: &Vector3<f64>,
    h_g: Vector3<f64>,
    angle: f64,
) -> (Matrix3<f64>, Vector3<f64>, Vector3<f64>) {
    let h = r * h_g;
    let h = (h - n * n.dot(&h)).normalize();
    let u = n.cross(&h);
    (exp_so3(&(u * angle)) * r, u, h)
}

/// Translation that puts each `(p_g, face)` on its face with rotation `r`, closest to
/// `t_guess` (least squares in the translation only).
fn place(r: &Matrix3<f64>, t_guess: Vector3<f64>, on: &[(Vector3<f64>, Plane)]) -> Vector3<f64> {
    let mut a = DMatrix::zeros(on.len(), 3);
    let mut b = DVector::zeros(on.len());
    for (i, (p, f)) in on.iter().enumerate() {
        for k in 0..3 {
            a[(i, k)] = f.n[k];
        }
        b[i] = f.d - f.n.dot(&(r * p)) - f.n.dot(&t_guess);
    }
    match a.svd(true, true).pseudo_inverse(1e-12) {
        Ok(pinv) => {
            let dt = pinv * b;
            t_guess + Vector3::new(dt[0], dt[1], dt[2])
        }
        Err(_) => t_guess,
    }
}

fn spec(r: &Matrix3<f64>, t: &Vector3<f64>) -> PoseSpec {
    PoseSpec::from_pose(&crate::geometry::Pose { r: *r, t: *t })
}

fn rot(axis: Vector3<f64>, amplitude_deg: f64) -> Mode {
    Mode {
        kind: ModeKind::Rotation,
        axis: [axis[0], axis[1], axis[2]],
        amplitude: deg(amplitude_deg),
    }
}

fn trans(axis: Vector3<f64>, amplitude: f64) -> Mode {
    Mode {
        kind: ModeKind::Translation,
        axis: [axis[0], axis[1], axis[2]],
        amplitude,
    }
}

fn vf(v: &str, f: &str) -> ContactSpec {
    ContactSpec {
        vertex: v.to_string(),
        face: f.to_string(),
    }
}

/// Geometry shared by the corner scenarios: floor f1 (n = z, d = 0.68), wall f2
/// (n = −x, d = −1: the plane x = 1 with free space x < 1), the 250 mm cube with
/// v1 = (125, 125, 315) mm in `{g}`.
struct Corner {
    obj: Object,
    faces: Vec<NamedPlane>,
    floor: Plane,
    wall: Plane,
}

fn corner() -> Corner {
    let obj = box_object("cube", [-0.125, -0.125, 0.065], [0.125, 0.125, 0.315]);
    let faces = vec![
        NamedPlane {
            id: "f1".into(),
            normal: [0.0, 0.0, 1.0],
            offset: 0.68,
        },
        NamedPlane {
            id: "f2".into(),
            normal: [-1.0, 0.0, 0.0],
            offset: -1.0,
        },
    ];
    let floor = plane(&faces[0]);
    let wall = plane(&faces[1]);
    Corner {
        obj,
        faces,
        floor,
        wall,
    }
}

/// v-f base: vertex v1 down, its two bottom edges rising equally (`alpha` about the
/// horizontal axis normal to their bisector), v1 at floor point `(x, y)`.
fn corner_down(
    c: &Corner,
    f: &Matrix3<f64>,
    yaw: f64,
    alpha: f64,
    at: Vector3<f64>,
) -> (PoseSpec, Vec<Mode>) {
    corner_down_toward(c, f, yaw, alpha, at, Vector3::new(1.0, 1.0, 0.0))
}

/// [`corner_down`] with the object tilted toward `h_g` (in `{g}`, in its bottom plane):
/// the side along `h_g` goes down, v1 there.
fn corner_down_toward(
    c: &Corner,
    f: &Matrix3<f64>,
    yaw: f64,
    alpha: f64,
    at: Vector3<f64>,
    h_g: Vector3<f64>,
) -> (PoseSpec, Vec<Mode>) {
    let n = c.floor.n;
    let (r, u, h) = tilt(&flat(f, yaw), &n, h_g, alpha);
    let t = place(
        &r,
        at - r * vtx(&c.obj, "v1"),
        &[(vtx(&c.obj, "v1"), c.floor)],
    );
    let e1 = f.column(0).into_owned();
    let e2 = f.column(1).into_owned();
    let modes = vec![
        rot(u, 16.0),
        rot(h, 18.0),
        rot(n, 20.0),
        trans(e1, 0.05),
        trans(e2, 0.05),
    ];
    (spec(&r, &t), modes)
}

/// e-f base: edge v1–v2 on the floor, the object tilted by `beta` about it.
fn edge_down(
    c: &Corner,
    f: &Matrix3<f64>,
    yaw: f64,
    beta: f64,
    at: Vector3<f64>,
) -> (PoseSpec, Vec<Mode>) {
    edge_down_toward(c, f, yaw, beta, at, Vector3::new(0.0, 1.0, 0.0))
}

/// [`edge_down`] with the object tilted toward `h_g` (in `{g}`: the outward normal of
/// the edge v1–v2 in the bottom plane).
fn edge_down_toward(
    c: &Corner,
    f: &Matrix3<f64>,
    yaw: f64,
    beta: f64,
    at: Vector3<f64>,
    h_g: Vector3<f64>,
) -> (PoseSpec, Vec<Mode>) {
    let n = c.floor.n;
    let (r, _, _) = tilt(&flat(f, yaw), &n, h_g, beta);
    let v1 = vtx(&c.obj, "v1");
    let v2 = vtx(&c.obj, "v2");
    let t = place(&r, at - r * v1, &[(v1, c.floor), (v2, c.floor)]);
    let edge = (r * (v2 - v1)).normalize();
    let e1 = f.column(0).into_owned();
    let e2 = f.column(1).into_owned();
    let modes = vec![
        rot(edge, 12.0),
        rot(n, 16.0),
        trans(e1, 0.05),
        trans(e2, 0.05),
    ];
    (spec(&r, &t), modes)
}

/// f-f base: the bottom face flat on the floor, v1 at `at` (roughly).
fn face_down(c: &Corner, f: &Matrix3<f64>, yaw: f64, at: Vector3<f64>) -> (PoseSpec, Vec<Mode>) {
    let n = c.floor.n;
    let r = flat(f, yaw);
    let bottom: Vec<(Vector3<f64>, Plane)> = ["v1", "v2", "v3"]
        .iter()
        .map(|v| (vtx(&c.obj, v), c.floor))
        .collect();
    let t = place(&r, at - r * vtx(&c.obj, "v1"), &bottom);
    let e1 = f.column(0).into_owned();
    let e2 = f.column(1).into_owned();
    let modes = vec![rot(n, 16.0), trans(e1, 0.05), trans(e2, 0.05)];
    (spec(&r, &t), modes)
}

/// Contact step with the scenario's impact.
fn contact(
    formation: &str,
    contacts: Vec<ContactSpec>,
    transient: usize,
    samples: usize,
    base: (PoseSpec, Vec<Mode>),
) -> Step {
    Step::Contact {
        formation: formation.to_string(),
        contacts,
        transient,
        samples,
        base: base.0,
        excitation: base.1,
        impact: 40.0,
    }
}

/// The paper's experiment (V, Fig. 5): free space, then v-f, e-f, f-f, f-f + v-f,
/// f-f + 2 v-f with the paper's segment lengths at 10 Hz.
fn cube_in_corner() -> Scenario {
    let c = corner();
    let f = face_frame(&c.floor.n);
    let yaw = deg(-25.0);
    let z = 0.68;
    let cf1 = corner_down(&c, &f, yaw, deg(48.0), Vector3::new(0.55, 0.02, z));
    let cf2 = edge_down(&c, &f, yaw, deg(22.0), Vector3::new(0.57, 0.03, z));
    let cf3 = face_down(&c, &f, yaw, Vector3::new(0.70, 0.0, z));
    // CF4: flat, v4 (top vertex above v1) on the wall.
    let r4 = flat(&f, yaw);
    let on4: Vec<(Vector3<f64>, Plane)> = vec![
        (vtx(&c.obj, "v1"), c.floor),
        (vtx(&c.obj, "v2"), c.floor),
        (vtx(&c.obj, "v3"), c.floor),
        (vtx(&c.obj, "v4"), c.wall),
    ];
    let t4 = place(
        &r4,
        Vector3::new(1.0, 0.02, z) - r4 * vtx(&c.obj, "v1"),
        &on4,
    );
    let cf4 = (
        spec(&r4, &t4),
        vec![rot(c.floor.n, 14.0), trans(Vector3::y(), 0.05)],
    );
    // CF5: the side face y_g = max flush on the wall: v4 and v5 on f2.
    let r5 = flat(&f, 0.0);
    let mut on5 = on4.clone();
    on5.push((vtx(&c.obj, "v5"), c.wall));
    let t5 = place(&r5, t4, &on5);
    let cf5 = (spec(&r5, &t5), vec![trans(Vector3::y(), 0.06)]);

    let floor3 = vec![vf("v1", "f1"), vf("v2", "f1"), vf("v3", "f1")];
    let mut ff_vf = floor3.clone();
    ff_vf.push(vf("v4", "f2"));
    let mut ff_2vf = ff_vf.clone();
    ff_2vf.push(vf("v5", "f2"));
    Scenario {
        name: "cube_in_corner".into(),
        description: "The paper's experiment: a 250 mm cube into a corner (V, Fig. 5)".into(),
        rate_hz: 10.0,
        object: c.obj.clone(),
        faces: c.faces.clone(),
        script: vec![
            Step::Free {
                transient: 0,
                samples: 200,
                lift: [-0.05, 0.03, 0.15],
                turn: [0.05, -0.04, 0.1],
                impact: 0.0,
            },
            contact("v-f", vec![vf("v1", "f1")], 8, 746, cf1),
            contact("e-f", vec![vf("v1", "f1"), vf("v2", "f1")], 18, 1066, cf2),
            contact("f-f", floor3, 7, 681, cf3),
            contact("f-f+v-f", ff_vf, 17, 1185, cf4),
            contact("f-f+2v-f", ff_2vf, 15, 381, cf5),
        ],
        noise: Noise::default(),
        friction: 0.18,
        friction_velocity: 0.002,
        force: ForceProfile::default(),
    }
}

/// Gains and losses: free → v-f → e-f → v-f (v2 lost) → free (v1 lost) → v-f with v4
/// on the wall f2.
fn contact_loss() -> Scenario {
    let c = corner();
    let f = face_frame(&c.floor.n);
    let z = 0.68;
    let vf1 = corner_down(&c, &f, deg(-25.0), deg(48.0), Vector3::new(0.55, 0.02, z));
    let ef = edge_down(&c, &f, deg(-20.0), deg(22.0), Vector3::new(0.57, 0.0, z));
    let vf2 = corner_down(&c, &f, deg(-10.0), deg(48.0), Vector3::new(0.52, -0.05, z));
    // Wall contact: v4 (top of the +x+y vertical edge) ahead, object clear of the floor.
    let m = -c.wall.n;
    let (rw, _, _) = tilt(
        &flat(&f, deg(-45.0)),
        &c.floor.n,
        Vector3::new(1.0, 1.0, 0.0),
        0.0,
    );
    let up = c.floor.n;
    let rw = exp_so3(&(up.cross(&m) * deg(20.0))) * rw;
    let v4 = vtx(&c.obj, "v4");
    let mut tw = place(&rw, Vector3::new(1.0, 0.0, 1.0) - rw * v4, &[(v4, c.wall)]);
    let low = c
        .obj
        .vertices
        .iter()
        .map(|v| {
            c.floor
                .signed_distance(&(rw * Vector3::from(v.position) + tw))
        })
        .fold(f64::INFINITY, f64::min);
    tw += up * (0.20 - low);
    let wall_modes = vec![
        rot(-c.wall.n, 14.0),
        rot(Vector3::y(), 10.0),
        rot(up, 14.0),
        trans(Vector3::y(), 0.05),
        trans(up, 0.045),
    ];
    Scenario {
        name: "contact_loss".into(),
        description:
            "Contact gains and losses with a free-space gap: v-f, e-f, v-f, free, v-f on the wall"
                .into(),
        rate_hz: 10.0,
        object: c.obj.clone(),
        faces: c.faces.clone(),
        script: vec![
            Step::Free {
                transient: 0,
                samples: 100,
                lift: [0.0, 0.03, 0.12],
                turn: [0.04, -0.05, 0.08],
                impact: 0.0,
            },
            contact("v-f", vec![vf("v1", "f1")], 8, 500, vf1),
            contact("e-f", vec![vf("v1", "f1"), vf("v2", "f1")], 10, 500, ef),
            contact("v-f", vec![vf("v1", "f1")], 10, 500, vf2),
            Step::Free {
                transient: 10,
                samples: 150,
                lift: [0.0, 0.0, 0.15],
                turn: [0.0; 3],
                impact: 15.0,
            },
            contact(
                "v-f",
                vec![vf("v4", "f2")],
                8,
                500,
                (spec(&rw, &tw), wall_modes),
            ),
        ],
        noise: Noise::default(),
        friction: 0.18,
        friction_velocity: 0.002,
        force: ForceProfile::default(),
    }
}

/// Generality: a 0.30 × 0.18 × 0.12 m box held off-centre, a floor tilted 10° from
/// world z with d = 0.42 m, an overhanging wall that is not axis-aligned, 25 Hz.
fn tilted_box() -> Scenario {
    let obj = box_object("box", [-0.10, -0.07, 0.05], [0.20, 0.11, 0.17]);
    let n1 = Vector3::new(
        deg(10.0).sin() * deg(-40.0).cos(),
        deg(10.0).sin() * deg(-40.0).sin(),
        deg(10.0).cos(),
    );
    let d1 = 0.42;
    let f = face_frame(&n1);
    let e1 = f.column(0).into_owned();
    let e2 = f.column(1).into_owned();
    let n2 = (-e1 * deg(20.0).cos() - e2 * deg(20.0).sin() - n1 * 0.12).normalize();
    let wall_point = n1 * d1 + e1 * 0.95 + e2 * 0.35;
    let d2 = n2.dot(&wall_point);
    let faces = vec![
        NamedPlane {
            id: "f1".into(),
            normal: [n1[0], n1[1], n1[2]],
            offset: d1,
        },
        NamedPlane {
            id: "f2".into(),
            normal: [n2[0], n2[1], n2[2]],
            offset: d2,
        },
    ];
    let c = Corner {
        obj,
        faces,
        floor: Plane { n: n1, d: d1 },
        wall: Plane { n: n2, d: d2 },
    };
    let yaw = deg(-39.0);
    let on_floor = |x: f64, y: f64| n1 * d1 + e1 * x + e2 * y;
    let cf1 = corner_down(&c, &f, yaw, deg(48.0), on_floor(0.45, 0.20));
    let cf2 = edge_down(&c, &f, yaw, deg(22.0), on_floor(0.47, 0.20));
    let cf3 = face_down(&c, &f, yaw, on_floor(0.62, 0.26));
    let r4 = flat(&f, yaw);
    let on4: Vec<(Vector3<f64>, Plane)> = vec![
        (vtx(&c.obj, "v1"), c.floor),
        (vtx(&c.obj, "v2"), c.floor),
        (vtx(&c.obj, "v3"), c.floor),
        (vtx(&c.obj, "v4"), c.wall),
    ];
    let t4 = place(&r4, on_floor(0.8, 0.3) - r4 * vtx(&c.obj, "v1"), &on4);
    let along = n1.cross(&n2).normalize();
    let cf4 = (spec(&r4, &t4), vec![rot(n1, 14.0), trans(along, 0.05)]);
    let floor3 = vec![vf("v1", "f1"), vf("v2", "f1"), vf("v3", "f1")];
    let mut ff_vf = floor3.clone();
    ff_vf.push(vf("v4", "f2"));
    Scenario {
        name: "tilted_box".into(),
        description: "An off-centre box on a tilted floor against a skew wall, 25 Hz".into(),
        rate_hz: 25.0,
        object: c.obj.clone(),
        faces: c.faces.clone(),
        script: vec![
            Step::Free {
                transient: 0,
                samples: 150,
                lift: [0.03, -0.02, 0.12],
                turn: [-0.05, 0.05, 0.1],
                impact: 0.0,
            },
            contact("v-f", vec![vf("v1", "f1")], 12, 1000, cf1),
            contact("e-f", vec![vf("v1", "f1"), vf("v2", "f1")], 20, 1000, cf2),
            contact("f-f", floor3, 15, 800, cf3),
            contact("f-f+v-f", ff_vf, 20, 900, cf4),
        ],
        noise: Noise::default(),
        friction: 0.18,
        friction_velocity: 0.002,
        force: ForceProfile::default(),
    }
}

/// Generality beyond boxes: a triangular frustum (bottom triangle 0.23 m across, the
/// top scaled by 1.2 so that it overhangs, 0.22 m high) whose edges are along no
/// gripper axis, held with its bottom 0.30 m below the gripper, into the corner at
/// 20 Hz: v-f, e-f, f-f (the whole triangular bottom), then f-f + v-f with the
/// overhanging top vertex v4 above v1 on the wall. The library's `box` hypotheses that
/// need an edge along `ex`, `ey` or `ez` are false for the bottom edges; the side edge
/// through v1 and v4 is not along `ez` either (the top overhangs).
fn prism_in_corner() -> Scenario {
    let bottom = [[0.11, 0.09], [-0.12, 0.05], [0.01, -0.13]];
    let cx = bottom.iter().map(|p| p[0]).sum::<f64>() / 3.0;
    let cy = bottom.iter().map(|p| p[1]).sum::<f64>() / 3.0;
    let (zb, zt, scale) = (0.30, 0.08, 1.2);
    let mut vertices = Vec::new();
    for (i, p) in bottom.iter().enumerate() {
        vertices.push(NamedPoint {
            id: format!("v{}", i + 1),
            position: [p[0], p[1], zb],
        });
    }
    for (i, p) in bottom.iter().enumerate() {
        vertices.push(NamedPoint {
            id: format!("v{}", i + 4),
            position: [cx + scale * (p[0] - cx), cy + scale * (p[1] - cy), zt],
        });
    }
    let face = |id: &str, vs: &[&str]| ObjectFace {
        id: id.to_string(),
        vertices: vs.iter().map(|v| v.to_string()).collect(),
    };
    let obj = Object {
        name: "prism".into(),
        vertices,
        faces: vec![
            face("bottom", &["v1", "v2", "v3"]),
            face("top", &["v4", "v5", "v6"]),
            face("side_12", &["v1", "v2", "v5", "v4"]),
            face("side_23", &["v2", "v3", "v6", "v5"]),
            face("side_31", &["v3", "v1", "v4", "v6"]),
        ],
    };
    let mut c = corner();
    c.obj = obj;
    let f = face_frame(&c.floor.n);
    let z = 0.68;
    let centre = Vector3::new(cx, cy, zb);
    let v1 = vtx(&c.obj, "v1");
    let v2 = vtx(&c.obj, "v2");
    // Toward v1; and the outward normal of the edge v1–v2 in the bottom plane.
    let to_v1 = v1 - centre;
    let e12 = (v2 - v1).normalize();
    let mut out12 = Vector3::z().cross(&e12);
    if out12.dot(&(v1 - centre)) < 0.0 {
        out12 = -out12;
    }
    let yaw = deg(-25.0);
    let cf1 = corner_down_toward(&c, &f, yaw, deg(40.0), Vector3::new(0.55, 0.02, z), to_v1);
    let cf2 = edge_down_toward(&c, &f, yaw, deg(20.0), Vector3::new(0.57, 0.03, z), out12);
    let cf3 = face_down(&c, &f, yaw, Vector3::new(0.66, 0.0, z));
    // CF4: flat, turned so that the top vertex v4 is the one nearest the wall.
    let v4 = vtx(&c.obj, "v4");
    let yaw4 = (-30..=30)
        .map(|d| deg(f64::from(d) * 3.0))
        .max_by(|&a, &b| {
            let margin = |y: f64| {
                let r = flat(&f, y);
                let x4 = (r * v4)[0];
                c.obj
                    .vertices
                    .iter()
                    .filter(|v| v.id != "v4")
                    .map(|v| x4 - (r * Vector3::from(v.position))[0])
                    .fold(f64::INFINITY, f64::min)
            };
            margin(a).total_cmp(&margin(b))
        })
        .unwrap_or(yaw);
    let r4 = flat(&f, yaw4);
    let on4: Vec<(Vector3<f64>, Plane)> = vec![
        (v1, c.floor),
        (v2, c.floor),
        (vtx(&c.obj, "v3"), c.floor),
        (v4, c.wall),
    ];
    let t4 = place(&r4, Vector3::new(0.9, 0.02, z) - r4 * v1, &on4);
    let cf4 = (
        spec(&r4, &t4),
        vec![rot(c.floor.n, 10.0), trans(Vector3::y(), 0.05)],
    );
    let floor3 = vec![vf("v1", "f1"), vf("v2", "f1"), vf("v3", "f1")];
    let mut ff_vf = floor3.clone();
    ff_vf.push(vf("v4", "f2"));
    Scenario {
        name: "prism_in_corner".into(),
        description: "A triangular frustum (not a box) into the corner, 20 Hz".into(),
        rate_hz: 20.0,
        object: c.obj.clone(),
        faces: c.faces.clone(),
        script: vec![
            Step::Free {
                transient: 0,
                samples: 300,
                lift: [-0.05, 0.03, 0.15],
                turn: [0.05, -0.04, 0.1],
                impact: 0.0,
            },
            contact("v-f", vec![vf("v1", "f1")], 16, 1400, cf1),
            contact("e-f", vec![vf("v1", "f1"), vf("v2", "f1")], 30, 1800, cf2),
            contact("f-f", floor3, 14, 1300, cf3),
            contact("f-f+v-f", ff_vf, 30, 2000, cf4),
        ],
        noise: Noise::default(),
        friction: 0.18,
        friction_velocity: 0.002,
        force: ForceProfile::default(),
    }
}
