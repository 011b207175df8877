//! # polyfeat
//!
//! Incremental building of a polyhedral feature model from a force-controlled
//! demonstration, after Slaets, Lefebvre, Bruyninckx and De Schutter (KU Leuven),
//! *Incremental building of a polyhedral feature model for programming by human
//! demonstration of force controlled tasks*. Equation numbers in the docs are the
//! paper's.
//!
//! ## Conventions (stated once, kept everywhere)
//!
//! * **Frames.** `{w}` is the static world (environment) frame, `{g}` the moving
//!   gripper frame. A gripper pose `(R, t)` maps gripper coordinates to world
//!   coordinates: `x_w = R x_g + t`.
//! * **Units.** SI throughout: metres, radians, newtons, newton-metres, seconds.
//! * **Quaternions** are written w-first in every file: `qw, qx, qy, qz`.
//! * **Wrench.** `w = [f; m]` is the wrench *exerted by the environment on the
//!   object*, expressed in `{g}`, with the moment taken about the origin of `{g}`.
//! * **Faces.** A plane is `a x + b y + c z = d`, i.e. `n · x = d` with
//!   `n = (a, b, c)` (eq. 1, the non-minimal parametrisation). Environment faces live
//!   in `{w}`, object faces in `{g}`. After estimation normals are unit and point
//!   *out of the solid into free space*, so that a contact force on the object along
//!   an environment face normal is positive (`φ > 0`, eqs. 5–7).
//! * **Measurement noise.** A measured pose is `(R exp([δθ]×), t + δt)`: position
//!   noise `δt` in `{w}`, orientation noise `δθ` a small rotation vector in `{g}`.
//!   A measured wrench is `w + δw`. The pose perturbation is ordered `[δt; δθ]`.
//!
//! ## Architecture (one paper section, one place)
//!
//! | module | paper | what |
//! |---|---|---|
//! | [`geometry`] | II-A | poses, planes, small rotation helpers |
//! | [`model`] | II-B…II-E | elementary contacts (v-f, f-v, e-e): pose and wrench equations, lifts |
//! | [`filter`] | III, IV-A | implicit Kalman update, NMSKF, IEKF projection, SNIS, transients, Laplace evidence |
//! | [`expr`] | II-F | the constraint expression language (pest grammar in `grammar/`) |
//! | [`library`] | IV, Table I | the declarative hypothesis library (RON schema and loader) |
//! | [`compile`] | II-F, IV | library → transition graph + compiled constraint sets |
//! | [`engine`] | IV-C | the automatic pipeline: hypothesis bank over the graph |
//! | [`sim`] | V | deterministic ground-truth simulator |
//! | [`io`] | — | demonstration CSV, atomic writes |
//! | [`output`] | V-D | model JSON/RON, force decomposition (eq. 30) and trace CSV |
//! | [`compare`] | V, Fig. 5 | estimated vs true features, matched by contacts |
//! | [`cli`] | — | the `polyfeat` command line |
//! | [`diag`] | — | located diagnostics, rustc-like and JSON rendering |

pub mod cli;
pub mod compare;
pub mod compile;
pub mod diag;
pub mod engine;
pub mod expr;
pub mod filter;
pub mod geometry;
pub mod io;
pub mod library;
pub mod model;
pub mod output;
pub mod sim;
