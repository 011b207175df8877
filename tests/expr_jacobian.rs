//! Compiled constraints: residuals against closed forms (nalgebra) and Jacobians against
//! central finite differences at random points.

mod expr_support;

use expr_support::{offsets, scope, N, NX};
use nalgebra::Vector3;
use polyfeat::expr::{compile, CompiledConstraint};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Table I-like constraints (II-F, IV), incl. edge- and face-derived members.
const EXPRS: &[&str] = &[
    "v2.p == v1.p",
    "f2 == f1",
    "v2 == v1",
    "f2 == f1 && v2.z == v1.z",
    "dot(v3.p - v1.p, ez) == 0",
    "cross(v2.p - v1.p, ex) == 0",
    "dot(f2.n, f1.n) == 0",
    "cross(e1.dir, ey) == 0",
    "parallel(e1.dir, axis)",
    "on_line(v3.p, e1.a.p, e1.b.p)",
    "in_plane(v3.p, v1.p, ez) && f3 == f1",
    "in_plane(v4.p, e1.p, cross(e1.dir, ey))",
    "dot(v4.p - g1.p, g1.n) == 0",
    "dot(g1.n, v5.p) == g1.d",
    "perpendicular(e1.dir, e2.dir)",
    "norm(v2.p - v1.p) == l",
    "f1.a * f1.a + f1.b * f1.b + f1.c * f1.c == 1",
    "(v2.x - v1.x) / (v2.y * v2.y + 2) == -0.5 * f1.d",
    "-dot(f1.n, f2.n) * 2 + f3.d / 4 == sqrt(f4.d * f4.d + 1)",
    "e1 == e2",
    "coincide(f5, f4) && v5.p - v4.p == 2 * (v3.p - v2.p) / 3",
];

const POINTS: usize = 20;

fn random_x(rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..NX).map(|_| rng.random_range(-1.0..1.0)).collect()
}

fn residuals(c: &CompiledConstraint, x: &[f64]) -> Vec<f64> {
    let mut ws = c.workspace();
    let mut r = vec![0.0; c.n_residuals()];
    c.eval_residuals(x, &offsets(), &mut ws, &mut r).unwrap();
    r
}

#[test]
fn jacobians_match_central_differences() {
    let sc = scope();
    let off = offsets();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut checked = 0;
    for src in EXPRS {
        let c = compile(src, &sc).unwrap_or_else(|e| panic!("{src}: {e:?}"));
        assert!(c.n_residuals() > 0, "{src}");
        let m = c.n_residuals();
        let mut ws = c.workspace();
        let mut res = vec![0.0; m];
        let mut jac = vec![0.0; m * NX];
        for _ in 0..POINTS {
            let x = random_x(&mut rng);
            c.eval(&x, &off, &mut ws, &mut res, &mut jac).unwrap();
            assert_eq!(res, residuals(&c, &x), "{src}: eval vs eval_residuals");
            let h = 1e-6;
            for j in 0..NX {
                let mut xp = x.clone();
                let mut xm = x.clone();
                xp[j] += h;
                xm[j] -= h;
                let (rp, rm) = (residuals(&c, &xp), residuals(&c, &xm));
                for i in 0..m {
                    let fd = (rp[i] - rm[i]) / (2.0 * h);
                    let an = jac[i * NX + j];
                    assert!(
                        (fd - an).abs() <= 1e-6 * (1.0 + an.abs()),
                        "{src}: d r{i} / d x{j}: analytic {an}, finite difference {fd}"
                    );
                }
            }
            checked += 1;
        }
    }
    assert_eq!(checked, EXPRS.len() * POINTS);
    println!("checked {checked} Jacobians ({} expressions)", EXPRS.len());
}

fn p(x: &[f64], i: usize) -> Vector3<f64> {
    let o = 7 * (i - 1);
    Vector3::new(x[o], x[o + 1], x[o + 2])
}
fn n(x: &[f64], i: usize) -> Vector3<f64> {
    let o = 7 * (i - 1) + 3;
    Vector3::new(x[o], x[o + 1], x[o + 2])
}
fn d(x: &[f64], i: usize) -> f64 {
    x[7 * (i - 1) + 6]
}

/// Residual values against closed forms written independently with nalgebra.
#[test]
fn residuals_match_closed_forms() {
    let sc = scope();
    type F = fn(&[f64]) -> Vec<f64>;
    let cases: Vec<(&str, F)> = vec![
        ("v2.p == v1.p", |x| (p(x, 2) - p(x, 1)).as_slice().to_vec()),
        ("f2 == f1", |x| {
            let mut v = (n(x, 2) - n(x, 1)).as_slice().to_vec();
            v.push(d(x, 2) - d(x, 1));
            v
        }),
        ("dot(v3.p - v1.p, ez) == 0", |x| {
            vec![(p(x, 3) - p(x, 1)).dot(&Vector3::z())]
        }),
        ("cross(v2.p - v1.p, ex) == 0", |x| {
            (p(x, 2) - p(x, 1)).cross(&Vector3::x()).as_slice().to_vec()
        }),
        ("cross(e1.dir, ey) == 0", |x| {
            (p(x, 2) - p(x, 1)).cross(&Vector3::y()).as_slice().to_vec()
        }),
        ("on_line(v3.p, e1.a.p, e1.b.p)", |x| {
            (p(x, 3) - p(x, 1))
                .cross(&(p(x, 2) - p(x, 1)))
                .as_slice()
                .to_vec()
        }),
        ("dot(v4.p - g1.p, g1.n) == 0", |x| {
            let nn = (p(x, 2) - p(x, 1)).cross(&(p(x, 3) - p(x, 1)));
            vec![(p(x, 4) - p(x, 1)).dot(&nn)]
        }),
        ("norm(v2.p - v1.p) == l", |x| {
            vec![(p(x, 2) - p(x, 1)).norm() - 0.25]
        }),
        ("e1 == e2", |x| {
            let mut v = (p(x, 1) - p(x, 2)).as_slice().to_vec();
            v.extend((p(x, 2) - p(x, 3)).as_slice());
            v
        }),
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut checked = 0;
    for (src, f) in &cases {
        let c = compile(src, &sc).unwrap();
        for _ in 0..POINTS {
            let x = random_x(&mut rng);
            let got = residuals(&c, &x);
            let want = f(&x);
            assert_eq!(got.len(), want.len(), "{src}");
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() < 1e-12, "{src}: {g} vs {w}");
            }
            checked += 1;
        }
    }
    assert_eq!(checked, cases.len() * POINTS);
}

/// `norm` at the zero vector: value 0, Jacobian finite (the guarded sqrt), no NaN.
#[test]
fn norm_at_zero_is_finite() {
    let sc = scope();
    let c = compile("norm(v2.p - v1.p) == 0", &sc).unwrap();
    let mut x: Vec<f64> = (0..NX).map(|i| i as f64 * 0.1).collect();
    x.copy_within(0..3, 7); // v2 = v1
    let mut ws = c.workspace();
    let mut res = vec![0.0; 1];
    let mut jac = vec![f64::NAN; NX];
    c.eval(&x, &offsets(), &mut ws, &mut res, &mut jac).unwrap();
    assert_eq!(res[0], 0.0);
    assert!(jac.iter().all(|j| j.is_finite()), "{jac:?}");
    // ... which is exactly why `cross(..) == 0` is preferred: the norm form has a
    // zero (rank-0) Jacobian at its solution while the cross form keeps rank 2.
    assert!(jac.iter().all(|&j| j == 0.0));
    let c2 = compile("cross(v2.p - v1.p, ex) == 0", &sc).unwrap();
    let mut ws2 = c2.workspace();
    let mut res2 = vec![0.0; 3];
    let mut jac2 = vec![0.0; 3 * NX];
    c2.eval(&x, &offsets(), &mut ws2, &mut res2, &mut jac2)
        .unwrap();
    let m = nalgebra::DMatrix::from_row_slice(3, NX, &jac2);
    assert_eq!(m.rank(1e-9), 2);
}

/// Whole-feature equalities are recorded as merges with their slots.
#[test]
fn merges_and_slots_are_recorded() {
    let sc = scope();
    let c = compile("f2 == f1 && v3 == v1 && e1 == e2", &sc).unwrap();
    let m: Vec<(String, usize, String, usize)> = c
        .merges()
        .iter()
        .map(|m| (m.left.clone(), m.left_slot, m.right.clone(), m.right_slot))
        .collect();
    assert_eq!(
        m,
        vec![
            ("f2".into(), 3, "f1".into(), 1),
            ("v3".into(), 4, "v1".into(), 0),
            ("e1.a".into(), 0, "e2.a".into(), 2),
            ("e1.b".into(), 2, "e2.b".into(), 4),
        ]
    );
    assert_eq!(c.n_residuals(), 4 + 3 + 6);
    let eqs: Vec<(usize, usize)> = c
        .equations()
        .iter()
        .map(|e| (e.first_residual, e.n_residuals))
        .collect();
    assert_eq!(eqs, vec![(0, 4), (4, 3), (7, 6)]);
    let slots: Vec<(usize, &str)> = c
        .slots()
        .iter()
        .map(|s| (s.slot, s.kind.as_str()))
        .collect();
    assert_eq!(
        slots,
        vec![
            (3, "face"),
            (1, "face"),
            (4, "vertex"),
            (0, "vertex"),
            (2, "vertex")
        ]
    );
    assert_eq!(c.n_slots(), 5);
    let _ = N;
}

/// Bad buffer sizes are errors, not panics.
#[test]
fn eval_rejects_bad_shapes() {
    let sc = scope();
    let c = compile("v2.p == v1.p", &sc).unwrap();
    let mut ws = c.workspace();
    let x = vec![0.0; NX];
    let mut res = vec![0.0; 3];
    let mut jac = vec![0.0; 3 * NX];
    assert!(c.eval(&x, &offsets(), &mut ws, &mut res, &mut jac).is_ok());
    assert!(c
        .eval(&x[..8], &offsets(), &mut ws, &mut res, &mut jac)
        .is_err());
    assert!(c.eval(&x, &[0], &mut ws, &mut res, &mut jac).is_err());
    assert!(c
        .eval(&x, &offsets(), &mut ws, &mut res[..2], &mut jac)
        .is_err());
    assert!(c
        .eval(&x, &offsets(), &mut ws, &mut res, &mut jac[..5])
        .is_err());
    let mut small = polyfeat::expr::Workspace::with_capacity(1);
    assert!(c
        .eval(&x, &offsets(), &mut small, &mut res, &mut jac)
        .is_err());
    let huge = [usize::MAX, usize::MAX, usize::MAX];
    assert!(c.eval(&x, &huge, &mut ws, &mut res, &mut jac).is_err());
}

/// `join` stacks residuals and Jacobian rows of its parts exactly.
#[test]
fn join_stacks_parts() {
    let sc = scope();
    let a = compile("f2 == f1 && v2.z == v1.z", &sc).unwrap();
    let b = compile("cross(e1.dir, ey) == 0", &sc).unwrap();
    let j = CompiledConstraint::join(&[&a, &b]);
    assert_eq!(j.n_residuals(), a.n_residuals() + b.n_residuals());
    assert_eq!(
        j.pretty(),
        "f2 == f1 && v2.z == v1.z && cross(e1.dir, ey) == 0"
    );
    assert_eq!(j.equations().len(), 3);
    assert_eq!(j.equations()[2].first_residual, 5);
    assert_eq!(j.merges().len(), 1);
    let again = compile(j.pretty(), &sc).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let off = offsets();
    for _ in 0..POINTS {
        let x = random_x(&mut rng);
        let mut out = Vec::new();
        for c in [&a, &b, &j, &again] {
            let mut ws = c.workspace();
            let mut r = vec![0.0; c.n_residuals()];
            let mut jac = vec![0.0; c.n_residuals() * NX];
            c.eval(&x, &off, &mut ws, &mut r, &mut jac).unwrap();
            out.push((r, jac));
        }
        let stacked_r: Vec<f64> = [out[0].0.clone(), out[1].0.clone()].concat();
        let stacked_j: Vec<f64> = [out[0].1.clone(), out[1].1.clone()].concat();
        assert_eq!(out[2].0, stacked_r);
        assert_eq!(out[2].1, stacked_j);
        assert_eq!(out[3].0, stacked_r);
        assert_eq!(out[3].1, stacked_j);
    }
}
