//! The automatic incremental model-building procedure (IV-C, steps 1–5), driven by a
//! compiled hypothesis library: a hypothesis bank over the library's transition graph.
//!
//! Per sample:
//! 1. **Transient detection** (eq. 24): during a transient the estimates are frozen.
//! 2. **NMSKF update** of the current CF (eqs. 15–17).
//! 3. **SNIS test** (eq. 23). On a detection the last `m` updates are undone (from a
//!    snapshot and a replay of the updates since it, see `Undo`) and the engine
//!    collects `W` further samples. Every transition the
//!    graph allows from the current template — contact gain, contact loss of each EC,
//!    false alarm — is run from the snapshot over those samples; the consistent candidate
//!    with the fewest contacts changed wins (false alarm, then loss, then gain), so a
//!    spurious detection is resolved as "same CF". A gained contact must carry load
//!    and add a wrench direction the others do not span (a fourth point of a face on
//!    a face is the same CF), and a lost one must not carry load: its wrench
//!    coordinate in the same-CF run over the window must not be clearly positive, and
//!    its own pose equation must show the loss (its standardised innovations over
//!    the window inconsistent: the vertex has left the face). A gain's candidate runs
//!    the window a second time linearised at the first run's IEKF estimate; in a young
//!    CF (`EngineConfig::same_cf_second_pass_age`) so does an inconsistent same CF.
//!    Where the same CF is inconsistent and a loss would win, or nothing is
//!    consistent, the same CF's models are first re-selected on the snapshot (step
//!    5's switch): if they change and the window is consistent under them (or, where
//!    nothing is, less inconsistent than the best candidate), the alarm was the
//!    model's, a false alarm with a switch (a new contact first taken for an existing
//!    vertex, at rest). After each transient the gains are put to the same decision
//!    even where the SNIS is quiet, if the contacts stand still after it
//!    (`EngineConfig::decide_after_transient`: a contact gained at rest is within the
//!    static friction of the others until sliding begins); where the same CF wins
//!    there, nothing changes.
//! 4. **Primitive model** (Table I, TR_i): the hypotheses the library proposes after the
//!    chosen transition ("new vertex contact", "v_new = v_j" …) are compared by their
//!    Laplace evidence (eq. 29) on the IEKF projection of the NMSKF posterior.
//! 5. **Reduced model** (Table I, F_i): the template's reduction hypotheses are compared
//!    the same way, on top of the hypotheses already selected, and re-compared while
//!    the CF lasts (after `reevaluate_every` samples, or once the CF's age has doubled
//!    since the last comparison: ≈ 100, 200, 400, 800 … samples in; a false alarm does
//!    not restart that clock); when another one becomes more plausible the engine
//!    switches and records the switch. Until a constrained primitive model leads the
//!    general one by `EngineConfig::general_linearisation_margin`, the NMSKF is
//!    linearised at the general one's estimate. In a CF
//!    entered by a gain, a model that puts the gained EC on a face whose other
//!    contacts carry every normal force on it is not selected: it is the previous CF
//!    (the same rule as in step 3, on the reduced model's estimate). A primitive model
//!    that puts the gained contact at an existing vertex (`v5 = v2`) is not combined
//!    with reductions of the new vertex's position: there is no new vertex, and they
//!    would reduce old geometry that earlier CFs estimated.
//!
//! The engine never prints; [`run`] returns a [`report::RunOutput`].

pub mod init;
pub mod noise;
pub mod report;

use crate::compile::{CompiledHypothesis, CompiledLibrary};
use crate::compile::{Context, ExistingFeature, Instance, Place, RoleBinding};
use crate::filter::consistency::{Snis, TransientDetector};
use crate::filter::iekf::{
    laplace_covariance, onto_constraints, project, project_with_prior, same_manifold, unlift,
    CfLift, Information, Normalisation, Projection, ProjectionConfig,
};
use crate::filter::nmskf::{
    default_prior_cov, relinearise_due_dense, FrictionAtRest, LiftedPosterior, Nmskf, NmskfConfig,
    SignUpdate, UpdateInfo, FRICTION_AHEAD,
};
use crate::filter::{Constraints, FilterError, NoiseModel, PriorConfig};
use crate::geometry::Sample;
use crate::library::{HypRef, TemplateId, TransitionId, TransitionKind};
use crate::model::EcKind;
use nalgebra::{DMatrix, DVector, Vector3};
use report::*;
use statrs::distribution::{ChiSquared, ContinuousCDF};
use std::collections::{BTreeMap, VecDeque};

/// Standard deviation of a face tie in the NMSKF (normal components and offset, m):
/// tight against every posterior uncertainty here, loose enough to keep `P` invertible.
const FACE_TIE_STD: f64 = 1e-4;

/// When the IEKF projection of a model is also started from the unlifted NMSKF mean
/// ([`EngineConfig::second_start`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SecondStart {
    /// Only when the projection from the CF's last estimate did not converge.
    Unconverged,
    /// Also for every model compared after a detection (not the periodic
    /// re-comparisons while a CF lasts).
    Transitions,
    /// For every model compared.
    Always,
}

impl SecondStart {
    /// Whether a comparison takes both starts: `after_detection` for the one after a
    /// detection, false for the periodic re-comparisons and refreshes.
    fn applies(self, after_detection: bool) -> bool {
        match self {
            SecondStart::Unconverged => false,
            SecondStart::Transitions => after_detection,
            SecondStart::Always => true,
        }
    }
}

/// Settings of the pipeline. [`EngineConfig::from_library`] takes the priors and
/// statistical settings the library declares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EngineConfig {
    /// Sensor noise (covariances of the instrument; default the paper's, V-A). The
    /// filter adds the model errors of `pose_factor` and `wrench_factor` to it
    /// ([`NoiseModel::with_model_error`]).
    pub sensor_noise: NoiseModel,
    /// Factor on the pose standard deviations (V-A: 5).
    pub pose_factor: f64,
    /// Factor on the wrench standard deviations (V-A: 50).
    pub wrench_factor: f64,
    /// Prior of a new contact (V-A).
    pub prior: PriorConfig,
    /// SNIS window `m`.
    pub snis_window: usize,
    /// SNIS tail probability.
    pub snis_alpha: f64,
    /// Transient window `n_c`.
    pub transient_window: usize,
    /// Transient boundary probability.
    pub transient_boundary: f64,
    /// Samples collected after a detection before candidates are compared...
    pub decision_window: usize,
    /// ... and at least this many seconds of them (at the demonstration's median
    /// sampling interval). What tells a new contact's place apart (at an existing
    /// vertex, on an edge, a new vertex) is the motion after it, which a higher rate
    /// samples more densely but not sooner: 20 samples are 2 s at the paper's 10 Hz
    /// and 0.8 s at 25 Hz, where the decision then fell inside the pause after a gain.
    /// On `tilted_box` (25 Hz; `cargo run --release --example pipeline_seeds 40`),
    /// 2 s against 20 samples: 12 spurious CF changes instead of 60, all 160
    /// transitions found (158), 143 within 6 samples after their transient (141), 21
    /// clean runs of 40 (16); no change at 10 Hz.
    pub decision_seconds: f64,
    /// Re-compare the reduced models after this many samples (IV-C step 5)...
    pub reevaluate_every: usize,
    /// ... or after this share of the CF's age, when that is longer.
    pub reevaluate_growth: f64,
    /// At a periodic re-comparison (IV-C step 5), a reduced model that trailed the
    /// selected one by more than this many nats at the last comparison sits this one
    /// out (and takes part in the next): the evidence gap of a wrong model grows with
    /// the data, so a distant model does not overtake within one interval. The
    /// comparison that closes a CF is always complete (its evidences are reported).
    pub reselect_skip_margin: f64,
    /// After a transition the reductions are compared on top of the two most
    /// plausible primitive models (TR tests, then F tests); the second only when it
    /// trails the first by at most this many nats. 20 since session 29 (10 before): a
    /// reduction that pins a vertex's two well-determined coordinates gains about
    /// 11 nats of Occam factor (`ln(l / σ)` each at `l = 0.25 m`, `σ ≈ 1 mm`), so a
    /// general primitive trailing by 14 (`tilted_box` CF4's `TR3-H1` behind
    /// `v4 = v1`) can carry a reduction within [`EngineConfig::selection_margin`] of
    /// the best.
    pub primitive_margin: f64,
    /// Smallest force (N) that defines a new contact's direction.
    pub min_contact_force: f64,
    /// Smallest share of a gained contact's (whitened) wrench column outside the span
    /// of the other contacts' columns: below it the gain adds no wrench direction
    /// (another point of a face already on a face) and is not a new CF.
    pub min_gain_novelty: f64,
    /// Retract a gain that the data later show to add no wrench direction: at each
    /// periodic re-selection of a CF entered by a gain, the gained EC is looked at in
    /// the NMSKF's own estimate (unlifted, without the selected model's constraints);
    /// where its face is its own, parallel to a face in contact with a normal the data
    /// fix but not that face's plane, and its wrench column adds less than
    /// [`EngineConfig::min_gain_novelty`] to the others' (a point of the object on a
    /// plane parallel to the floor at its own height agrees with every pose and wrench
    /// of a flat slide), the CF is put to a decision whose only candidate is that EC's
    /// loss. Without it, `cube_in_corner` at 50 Hz, seed 505, took a spurious fourth
    /// contact in f-f whose wall model, against the NMSKF's parallel face, dragged the
    /// floor's estimate 14 cm away (README, *A gain retracted*; 800 runs at 10 Hz: 3553
    /// transitions within 6 samples instead of 3549, 29 spurious changes instead of
    /// 21, a retraction and its re-gain counted, features covered 96.2 % instead of
    /// 96.1 %).
    pub retract_redundant_gains: bool,
    /// Where the CF without the gain to be retracted does not explain the decision
    /// window, start the contact again instead (`restart_gain`): a fresh fit over the
    /// window, each gain back to the same formation run over it with its second pass,
    /// taken where it is consistent and its estimate in the NMSKF and in the selected
    /// model is a contact of its own (not again a parallel copy, not a vertex counted
    /// twice); otherwise the retraction stands. A true contact whose face the NMSKF
    /// turned parallel to another (the prism's wall, seed 236; a second floor contact,
    /// seeds 39 and 216) is kept and re-estimated instead of being lost and gained
    /// again (README, *A gain restarted*; 800 runs: 21 spurious changes instead of
    /// 29, features covered 4730 instead of 4726 of 4911, 3552 transitions within 6
    /// samples instead of 3553).
    pub restart_refused_retractions: bool,
    /// Coulomb friction coefficient `μ` at each contact: friction opposing the sliding
    /// of a contact point in the wrench base, or noise while the direction is unknown
    /// (see [`NmskfConfig::friction`]).
    pub friction: f64,
    /// Second-order noise of the NMSKF's linearisation in φ (off by default: on the
    /// simulated scenarios it neither removed the spurious SNIS alarms in multi-contact
    /// formations nor helped the recognition).
    pub second_order: bool,
    /// The friction of a contact whose sliding direction is not known
    /// ([`NmskfConfig::friction_at_rest`]; default the circle, see [`FrictionAtRest`]
    /// for the disk's figures).
    pub friction_at_rest: FrictionAtRest,
    /// [`NmskfConfig::friction_load_cap`] (default off).
    pub friction_load_cap: bool,
    /// How the NMSKF processes an active sign constraint ([`NmskfConfig::sign_update`]).
    /// The default equality: with moment matching the NMSKF's vertices are nearer the
    /// truth (`examples/snis_truth`), but the hypothesis selection was built on the
    /// equality and its decisions get worse (over 40 `cube_in_corner` seeds, with
    /// `dense_relinearisation = 60`: clean runs 35 → 22, the paper's counts 36 → 31).
    /// With the pose rows on the contact manifold (see [`EngineConfig::project_pose`]
    /// for its figures) moment matching gives the most honest covariances and the
    /// fewest spurious CF changes at the library's rate, but at 50 Hz and at ten times
    /// the paper's noise it does worse than the equality.
    pub sign_update: SignUpdate,
    /// Re-linearise the selected model after each of the first this many updates of a
    /// CF as well ([`relinearise_due_dense`]); 0 keeps the NMSKF's schedule
    /// ([`relinearise_due`](crate::filter::nmskf::relinearise_due)), the default.
    /// At 60 (6 s at the library's 10 Hz), over 80 seeds of the four built-in
    /// scenarios (`pipeline_seeds`, seeds 0–39 and 100–139) the spurious CF changes
    /// fall from 91 to 65 and the transitions found rise from 1445 to 1464 (224
    /// instead of 225 clean runs), but the cube's wall is reported with a covariance
    /// far too tight on 3 of the fresh seeds, and at ten times the paper's sensor
    /// noise (`tests/sensor_noise.rs`) the spurious changes over 5 seeds rise from 2
    /// to 11; the bench run takes 10–25 % longer. At 30, better on seeds 100–139
    /// (spurious changes 62 → 43) and worse on 200–239 (48 → 58).
    pub dense_relinearisation: usize,
    /// Weight `ρ` of the geometric information that does not come from the pose
    /// equations (see [`Information::discount_wrench`]): the IEKF projections and
    /// their evidence use `Λ_pose + ρ (Λ − Λ_pose)`. The pose equations are exact in
    /// the lift and independent of any force model; what the wrench adds about the
    /// geometry (where along an edge or in a face a contact sits, the tilt of a wall
    /// the motion does not reveal) rests on the friction model, whose misfit is
    /// coherent over seconds and, counted at face value, bought evidence for models
    /// that absorb it (a far vertex as a moment generator, a tilted wall, unreduced
    /// contacts). Over 40 seeds of each built-in scenario (`cargo run --release
    /// --example pipeline_seeds 40`), 0.3 against 1 (with `likelihood_tempering` 0.5,
    /// the previous default): on contact loss every one of the 200 transitions within 6
    /// samples after its transient and no spurious CF change (against 197 and 7), 40
    /// clean runs (39); on the cube the paper's parameter counts at the right
    /// transitions on 37 runs (34), clean runs 31 (31), spurious CF changes 25 (14,
    /// most of them in two derailed runs); the median run is ≈ 15 % slower. 0.2 and
    /// 0.5 gave more spurious cube changes. Checked again with the friction model's
    /// central differences (`friction_lookahead`), which remove part of that misfit:
    /// over 40 seeds of each scenario on seeds 0–39, 100–139 and 200–239, 0.5 gave 99
    /// spurious CF changes against 59 and 357 clean runs of 480 against 373.
    pub wrench_information: f64,
    /// Weight of the wrench's geometric information in the *reported* covariances of
    /// the features ([`Information::reported`], which also corrects the pose
    /// equations' information for the noise of the measured poses); the estimates,
    /// the evidence and every decision are those of `wrench_information`. Default 0:
    /// the reported covariance counts the pose equations (and the prior) only. What
    /// the wrench says about where a contact sits along an edge or in a face, or about
    /// the tilt of a wall the motion does not reveal, rests on the friction model and
    /// the sign constraints; and the pose rows, built from measured poses, lend such
    /// unexcited directions information from the scatter of the measurements alone
    /// (errors in the variables), which the correction removes. Over 20 seeds of each
    /// built-in scenario (`cargo run --release --example pipeline_seeds`), the final
    /// features whose error lies inside the 95 % ellipsoid of their covariance
    /// (Mahalanobis² ≤ 7.81), before → after: the cube's v2 1 → 20, v3 0 → 20, v4
    /// 5 → 18 of 20, its wall 0 → 6 of 20; `tilted_box`'s v2 0 → 19, v3 0 → 20 of 20,
    /// wall 2 → 8 and v4 6 → 9 of 10; the contact-loss v2 3 → 19 of 20; the floors
    /// and v1 unchanged (19–20 of 20, the Fig. 5 rows' mean (error/σ)² unchanged).
    pub covariance_wrench_information: f64,
    /// Power `τ` of the likelihood in the IEKF projections and their evidence (the
    /// power posterior, see [`Information::tempered`]; `1`, the default, is plain
    /// Bayes). A uniform discount of all the data's information: 0.5 against 1 (with
    /// no wrench discount) gave the paper's parameter counts at the right cube
    /// transitions on 33 against 26 of 40 runs; on top of `wrench_information` 0.3 it
    /// added contact-loss spurious changes (12 of 40 runs) and is left at 1.
    pub likelihood_tempering: f64,
    /// Support of the vertex prior, in prior standard deviations: a model whose
    /// estimate puts an object vertex (v-f) farther than this from its prior mean
    /// (Mahalanobis distance under the V-A prior, `σ_p = l`) is listed with its
    /// evidence but not selected. A vertex of the held object 1.75 m from the gripper
    /// when the library declares `l = 0.25 m` is no object of that library but a
    /// moment generator for wrench residuals the contact models leave unexplained
    /// (friction moments in f-f on `cube_in_corner` seed 1: v3 6 m away, selected
    /// over the true model). With the likelihood tempered at 0.5 and no wrench
    /// discount it raised the cube's clean runs from 30 to 31 of 40; with
    /// `wrench_information` 0.3 it changes no decision on the 80 runs of
    /// `pipeline_seeds 40` and stays as a guard.
    pub vertex_prior_support: f64,
    /// Two v-f contacts of a model's estimate whose vertices lie within this
    /// fraction of the prior length scale `l` of each other, on faces whose unit
    /// normals differ by less than it and whose offsets differ by less than it
    /// times `l`, are one contact counted twice; such a model is selected only when
    /// every compared model is one ([`duplicate_contacts`]). The degenerate fit
    /// arises where an NMSKF linearised at a false reduction collapses a second
    /// contact onto the first (e-f on `cube_rotated_grasp`: `v2` 0.1 mm from `v1`
    /// on a copy of the floor, 450 nats above the true model); the CF then
    /// behaves as one contact, and every later moment about the edge raised
    /// alarms and spurious CF changes. Default 0.01 (2.5 mm for `l = 0.25 m`); 0
    /// turns the guard off. Over 800 runs (`pipeline_seeds -- 40 FIRST`, FIRST = 0,
    /// 100, 200, 300) spurious CF changes 38 instead of 106, clean runs 669 instead
    /// of 646; see the README.
    pub duplicate_tolerance: f64,
    /// A contact gained while the CF has one contact, whose fitted normal lies
    /// within the friction cone (`atan(1.5 μ)`, at least 3°) of that contact's face,
    /// starts where its line of action meets that face, when the face is known there
    /// to this fraction of the prior length scale `l` (the standard deviation of
    /// `n · x − d` at that point under the selected model's covariance;
    /// [`init::onto_known_face`]). The batch fit places the new vertex along its
    /// line of action worst (V-B: height and offset separate at second order only);
    /// left near the gripper origin's side, the friction directions of the new
    /// contact were taken at the wrong height, and their moments put the vertex of an
    /// edge on the wrong side of `v1`, where the sign constraint only pushes it
    /// further out (`contact_loss` seed 234: `v2` at +0.28 m, truth −0.125 m; a
    /// spurious third floor contact followed). Default 0.02 (5 mm for `l = 0.25 m`);
    /// 0 turns it off. Over 800 runs (`pipeline_seeds -- 40 FIRST`, FIRST = 0, 100,
    /// 200, 300): every `contact_loss` run clean (155 of 160 without), spurious CF
    /// changes 27 instead of 38; see the README. Applied to gains with two or more
    /// contacts already on the face too, it made f-f worse (38 spurious changes, 650
    /// clean runs instead of 673): a third floor contact started on the floor lets
    /// the unreduced model's copy of the floor wander along the height that yawing on
    /// the floor leaves free (cube seed 5: f-f with 15 parameters instead of 10).
    pub known_face_tolerance: f64,
    /// A reduction that the unreduced model's estimate satisfies (Wald statistic of
    /// its constraints there below this χ² probability's point) but whose projection
    /// ends below the unreduced model's evidence is projected again from the
    /// unreduced estimate (`Engine::restart_consistent_reductions`). Default 0.999;
    /// 0 turns it off.
    pub restart_wald_quantile: f64,
    /// When a model compared is projected also from the unlifted NMSKF mean besides
    /// the CF's last estimate, the better kept (`Engine::evaluate`): the IEKF
    /// projection (eqs. 19–22) on the curved lift has local optima, and after a
    /// detection the last estimate is the previous CF's. Default
    /// [`SecondStart::Transitions`] since session 29: over 800 runs
    /// (`pipeline_seeds -- 40 FIRST`, FIRST = 0, 100, 200, 300) 21 spurious CF changes
    /// instead of 27, 678 clean runs instead of 673, 3550 transitions within 6
    /// samples after the transient instead of 3544, features covered 93.5 % instead
    /// of 93.3 %; [`SecondStart::Always`] 23, 677, 3549 and 93.4 %. The bench run
    /// (`cargo bench --bench pipeline`) takes 0.37 s instead of 0.30 s (0.38 s
    /// always).
    pub second_start: SecondStart,
    /// At the comparison that closes a CF (at the transition out of it, or the end of
    /// the demonstration), of the models whose log evidence lies within this many
    /// nats of the best, the one with the most parameters is selected (0: the best);
    /// while the CF lasts the best one is. A reduction the evidence does not support
    /// strongly (Kass and Raftery's "strong" begins at `ln B = 3`) pins what the
    /// motion left free, and its covariance then holds it as knowledge: on
    /// `tilted_box` `v4 = v1` beat the true "v4 on the edge through v1 along ez" by
    /// 2 nats and put the skew wall 14 mm off where its covariance allowed 1 mm.
    /// Default 3 since session 29, with `primitive_margin` 20: over 800 runs
    /// (`pipeline_seeds -- 40 FIRST`, FIRST = 0, 100, 200, 300) features inside their
    /// 95 % ellipsoid 96.1 % instead of 93.5 % (`tilted_box`'s wall 151 of 160
    /// instead of 36), spurious CF changes 21 and clean runs 677 (21, 678). Applied
    /// at every comparison it raised the spurious changes to 30 (a more general CF4
    /// let a second wall contact in).
    pub selection_margin: f64,
    /// Judge a false alarm also with the same CF's NMSKF linearised at its unreduced
    /// model's estimate, and keep the more consistent of the two runs over the window
    /// (see `decide`). A wrong early reduction makes the wrench equation inconsistent
    /// at its estimate, and a gained contact would absorb the misfit. On
    /// `cube_rotated_grasp` (the cube held turned 29° about `ez`, where an edge "along
    /// `ex`" is false but tied with the true models on the first window of e-f),
    /// seeds 0–7: spurious CF changes on 3 instead of 6 runs, 6 instead of 15 true
    /// transitions missed (`tests/engine_sequence.rs`). On the built-in scenarios over
    /// 40 seeds (`pipeline_seeds 40`): cube 200 instead of 199 transitions found, no
    /// spurious change (1), the wall's median error 13° (15°); `tilted_box` 2
    /// spurious changes (3); contact loss unchanged.
    pub false_alarm_unreduced: bool,
    /// Put the gains to a decision at the first sample after a transient (eq. 24), as
    /// if the SNIS had fired there: the same CF against the library's gains only,
    /// judged on the decision window. A contact gained while the object stands still
    /// pushes within the static friction the old contacts can give, so the SNIS (over
    /// `m` samples) sees it only once sliding begins, often 12–30 samples later; the
    /// longer window sees it at once. Where the same CF wins, the decision is as if it
    /// had not been taken: the CF, the SNIS and the undo history as they were, the
    /// window tracked in order (a loss at that transient then shows in the SNIS as
    /// before; with the losses among its candidates a forced decision lost contacts
    /// early, while the contact carried almost no force but still touched).
    ///
    /// Default [`TransientDecision::AtRest`]: only after the transients at whose end
    /// the contact points stand still (within the pose sensor's noise over
    /// [`REST_SECONDS`]), where the friction's direction is unknown and the SNIS is
    /// blind to a gain; after an onset or a reversal of sliding friction the object
    /// moves and the SNIS sees a gain itself. The same CF is judged there on its
    /// wrench rows ([`EngineConfig::forced_wrench_test`]). Measured in session 23
    /// (`pipeline_seeds -- 40 FIRST --decide-after-transient never|rest|always`, FIRST
    /// = 0, 100, 200; 600 runs of the five scenarios; `always` and `never` as
    /// measured in session 22, on all rows): transitions detected within 6 samples
    /// after their transient 2604 of 2760 at rest (2522 on all rows), 2513 after every
    /// transient, 2324 with the SNIS alone; clean runs 481 (432), 427, 375; spurious
    /// CF changes 90 (89), 104, 94. The pipeline bench's run (seed 1) takes 8–13 %
    /// longer than with the SNIS alone, after every transient about 30 % (best of 7,
    /// alternating). Where it does worse than the SNIS alone: the cube's spurious
    /// changes 15 instead of 10 (with 584 instead of 510 of 600 transitions within 6
    /// samples), contact loss 10 instead of 8.
    /// `tests/engine_sequence.rs` shows the gains it finds on `tilted_box`.
    pub decide_after_transient: TransientDecision,
    /// In a decision after a transient ([`EngineConfig::decide_after_transient`]),
    /// judge the same CF's consistency over the window on its wrench rows alone
    /// (`nis − nis_pose`, [`UpdateInfo::nis_pose`]), where a gained contact shows; the
    /// gains are judged on all their rows, as at an SNIS alarm. On all rows the misfit
    /// of a contact gained at rest (in the two or three wrench directions its push
    /// adds, over the part of the window after its force has built up) is diluted by
    /// the pose rows and by the window's first samples, and the same CF stayed
    /// consistent. Measured in session 23 over 600 runs (`pipeline_seeds -- 40 FIRST`,
    /// FIRST = 0, 100, 200; against all rows): transitions detected within 6 samples
    /// after their transient 2604 of 2760 against 2522 (the prism 388 of 480 against
    /// 348, the cube 584 of 600 against 568, the rotated grasp 559 against 539), clean
    /// runs 481 against 432, spurious CF changes 90 against 89.
    pub forced_wrench_test: bool,
    /// Build the NMSKF's pose rows at the measured pose projected onto the CF's contact
    /// manifold ([`NmskfConfig::project_pose`]), so that the pose noise is not counted
    /// as excitation where the contacts pin the pose. Off by default. Measured in
    /// session 24 over 600 runs (`pipeline_seeds -- 40 FIRST --project-pose true`,
    /// FIRST = 0, 100, 200; the default's figures: 2604 of 2760 transitions within 6
    /// samples after their transients, 481 clean runs, 90 spurious CF changes): 2624,
    /// 481 and 60 (the cube 1 spurious change against 15, the prism 2 against 22, but
    /// the rotated grasp 51 against 41); with the projection's geodesic acceleration
    /// as well (`--acceleration 0`) 2630, 476, 61; with moment-matched sign
    /// constraints ([`EngineConfig::sign_update`], `--sign-update moment`) 2602, 467,
    /// 20; with both 2614, 472, 21. The features matched over seeds 0–39 and 100–139
    /// are covered by their 95 % ellipsoids on 90, 88, 92 and 91 % of the runs (91 %
    /// by default). Why none is the default: the projection alone makes the pipeline
    /// bench's run 40 % slower (0.68 s against 0.48 s, best of 7; the IEKF crawls to
    /// its iteration cap on 25 % of the projections instead of 15 %; the acceleration
    /// brings it to 0.31–0.32 s); the cube's wall, whose tilt no motion of CF4
    /// excites, is no longer held near its start by the scatter of the measured poses
    /// and ends 13–29° off in the median over seeds 0–39 and 100–139 (7–13° by
    /// default); with the acceleration and the equality one cube run (seed 0) ends
    /// with every feature off and confidently so (the floor's Mahalanobis² 253); with
    /// moment matching the paper's counts at 50 Hz (`tests/engine_rate.rs`) come out on
    /// 5–6 of 8 runs. See the README (*The pose rows on the contact manifold*).
    pub project_pose: bool,
    /// Half-width (samples) of the window over which the NMSKF averages its pose rows
    /// ([`NmskfConfig::pose_row_window`]; it needs the samples ahead, so it acts with
    /// [`EngineConfig::friction_lookahead`]): the scatter of the measured poses, which
    /// the rows otherwise count as excitation, is divided by `2h + 1` where the
    /// contacts do not change. Default 2. Measured over seeds 0–39 and 100–139 of the
    /// five built-in scenarios (400 runs, `pipeline_seeds -- 40 FIRST --pose-row-window
    /// H`), against 0 (the rows at each sample's own pose, the default until session
    /// 25): transitions detected within 6 samples after their transient 1738 of 1840
    /// (0: 1736; 5: 1735), spurious CF changes 47 (55; 46), clean runs 324 (319; 318).
    /// At ten times the paper's sensor noise, told to the engine (`--noise-times 10`,
    /// cube seeds 0–19): 97 of 100 transitions found (90), 6 spurious changes (17), the
    /// paper's counts on 16 runs (2), v1 inside its 95 % ellipsoid on 13 (0). See the
    /// README (*Pose rows averaged over a window*).
    pub pose_row_window: usize,
    /// After a transition, while a constrained primitive model (a new contact at an
    /// existing vertex, `v4 = v3`) leads the one that constrains nothing (`TR_i-H1`,
    /// a vertex and a face of its own) by less than this many nats, the NMSKF is
    /// linearised at the general model's estimate, which the data cannot reject; the
    /// selection and everything reported are unchanged. The first comparison rests on
    /// one decision window (2 s): on `cube_in_corner` seed 104 `v4 = v3` won CF4 by 2.6
    /// nats (the wall's moment arm along `ez` absorbed by the floor contacts), the
    /// NMSKF linearised at its estimate was inconsistent, and a spurious CF5 gain
    /// followed. Over 40 seeds of each built-in scenario on three ranges (seeds 0–39,
    /// 100–139 and 200–239, `cargo run --release --example pipeline_seeds -- 40
    /// FIRST`), 5 against 0: 106 spurious CF changes against 130 (rotated grasp 62
    /// against 81, `tilted_box` 2 against 4, contact loss 26 against 29, the cube 16
    /// either way), 353 clean runs of 480 against 347, 2186 of 2280 transitions found
    /// against 2173.
    pub general_linearisation_margin: f64,
    /// Give the same CF at an alarm the second pass over the window that a gain gets
    /// (from the snapshot, linearised at the first pass' IEKF estimate, see `decide`)
    /// while the CF is at most this many updates old; 0 never. While a CF is young its
    /// NMSKF is linearised at the fit of the decision window, and when the motion that
    /// excites a new vertex begins, its estimate moves by centimetres before the next
    /// scheduled re-linearisation: the same CF turns inconsistent and a gained contact
    /// absorbed the misfit, a spurious gain a few dozen samples into the CF that
    /// derails the rest of the run (5 of the 80 contact-loss runs on seeds 100–139 and
    /// 200–239, 30–40 samples into CF1; cube seed 137). Over 40 seeds of each built-in
    /// scenario on seeds 0–39, 100–139 and 200–239 (`pipeline_seeds -- 40 FIRST`), 100
    /// against 0: spurious CF changes 84 against
    /// 106 (contact loss 8 against 26, the cube 13 against 16, rotated grasp 61
    /// against 62, `tilted_box` 2 either way), transitions found 2206 against 2186 of
    /// 2280, clean runs 355 against 353. With no age limit the spurious changes are 85
    /// but the cube's clean runs fall from 98 to 94: in an old CF the second pass also
    /// fits a true gain away (CF5 recognised 120–190 samples late on 4 cube seeds).
    /// The limit is not critical: at 50, 87 spurious changes and 356 clean runs; at
    /// 200, 85 and 355.
    pub same_cf_second_pass_age: usize,
    /// Take the friction model's sliding directions as central differences, over the
    /// poses before and after each sample ([`Nmskf::update_ahead`]), instead of
    /// backward differences over the poses before it. The demonstration is recorded,
    /// so the poses after a sample are there; a backward difference is the velocity
    /// half its lag ago, and where the motion turns the friction it predicts lags the
    /// true one, a misfit coherent over seconds that the evidence rewards models for
    /// absorbing (a separate face for the second contact of an edge, a spurious gain).
    /// Over 40 seeds of each built-in scenario on seeds 0–39, 100–139 and 200–239
    /// (`cargo run --release --example pipeline_seeds -- 40 FIRST`), on against off:
    /// 59 spurious CF changes against 84 (rotated grasp 41 against 61, the cube 8
    /// against 13, contact loss 9 against 8, `tilted_box` 1 against 2), 373 clean runs
    /// of 480 against 355, transitions found 2227 against 2206 of 2280, detected within
    /// 6 samples after their transient 1999 against 1939 (the cube 512 against 483), the
    /// paper's counts on the cube 108 against 104 runs of 120. A central pair taken
    /// only as far apart as a backward one (each pose half `friction_window` away) did
    /// less: 74 spurious changes, 360 clean runs.
    pub friction_lookahead: bool,
    /// Projection settings.
    pub projection: ProjectionConfig,
    /// Sampling rate (Hz) the statistical settings and V-A's noise factors are set
    /// for (the library's `stats.rate_hz`; the paper's 10 Hz). [`run`] folds a faster
    /// demonstration back to it ([`EngineConfig::at_rate`]).
    pub reference_rate_hz: f64,
}

impl Default for EngineConfig {
    fn default() -> Self {
        EngineConfig {
            sensor_noise: NoiseModel::paper_sensor(),
            pose_factor: 5.0,
            wrench_factor: 50.0,
            prior: PriorConfig::default(),
            snis_window: 6,
            snis_alpha: 0.005,
            transient_window: 6,
            transient_boundary: 0.60,
            decision_window: 20,
            decision_seconds: 2.0,
            reevaluate_every: 100,
            min_gain_novelty: 0.05,
            retract_redundant_gains: true,
            restart_refused_retractions: true,
            reevaluate_growth: 0.5,
            reselect_skip_margin: 10.0,
            primitive_margin: 20.0,
            min_contact_force: 1.0,
            friction: 0.2,
            second_order: false,
            sign_update: SignUpdate::Equality,
            friction_at_rest: FrictionAtRest::Circle,
            friction_load_cap: false,
            dense_relinearisation: 0,
            likelihood_tempering: 1.0,
            wrench_information: 0.3,
            covariance_wrench_information: 0.0,
            vertex_prior_support: 7.0,
            duplicate_tolerance: 0.01,
            known_face_tolerance: 0.02,
            restart_wald_quantile: 0.999,
            second_start: SecondStart::Transitions,
            selection_margin: 3.0,
            false_alarm_unreduced: true,
            decide_after_transient: TransientDecision::AtRest,
            forced_wrench_test: true,
            project_pose: false,
            pose_row_window: 2,
            general_linearisation_margin: 5.0,
            same_cf_second_pass_age: 100,
            friction_lookahead: true,
            projection: ProjectionConfig::default(),
            reference_rate_hz: 10.0,
        }
    }
}

impl EngineConfig {
    /// Defaults overridden by the library's priors and statistical settings.
    pub fn from_library(lib: &CompiledLibrary) -> Self {
        let p = &lib.library.priors;
        let s = &lib.library.stats;
        EngineConfig {
            pose_factor: p.pose_std_factor,
            wrench_factor: p.wrench_std_factor,
            prior: PriorConfig {
                length_scale: p.sigma_p(),
                sigma_abc: p.sigma_abc,
            },
            snis_window: s.snis_window,
            snis_alpha: s.snis_boundary,
            transient_window: s.transient_window,
            transient_boundary: s.transient_boundary,
            decision_window: s.evidence_window.max(s.snis_window),
            reference_rate_hz: s.rate_hz,
            ..EngineConfig::default()
        }
    }

    /// The settings for a demonstration sampled at `rate_hz`, when that is faster than
    /// [`EngineConfig::reference_rate_hz`] (`r = reference / rate < 1`); at or below the
    /// reference rate (or for a rate that is not a positive number) they are unchanged.
    /// The model errors V-A's factors stand for (friction, linearisation) are coherent
    /// over seconds, so the samples a faster sensor adds carry no independent evidence
    /// about them. Two settings are therefore kept per second rather than per sample:
    /// - the evidence (eqs. 25–29): the likelihood's power `τ` is multiplied by `r`, so a
    ///   second of data weighs in the Bayes factors what it weighs at the reference rate;
    /// - the SNIS tail probability (eq. 23) is multiplied by `r`: the same false alarms
    ///   per second, where a faster sensor runs more tests.
    ///
    /// The SNIS window `m` and the transient window `n_c` stay in samples (the
    /// per-sample tests of the paper); the decision window is already in seconds
    /// ([`EngineConfig::decision_seconds`]). Measured on `cube_in_corner` resampled to
    /// 50 and 100 Hz (`Scenario::at_rate`; seeds 4–11, impacts as long in time or as
    /// long in samples as at 10 Hz, 32 runs): unchanged settings gave a spurious CF
    /// change on 18 runs and the paper's parameter counts on 17; these on 4 and 28
    /// (6 and 27 with [`EngineConfig::false_alarm_unreduced`], added after). A
    /// transient window as long in time (`n_c / r` samples, or `n_c` wrenches `1 / r`
    /// apart) gave 5 and 4 spurious runs and delayed the detections on `tilted_box`
    /// (25 Hz): 42–50 instead of 71 of 80 within 6 samples after their transient.
    pub fn at_rate(&self, rate_hz: f64) -> EngineConfig {
        let Some(r) = self.fold_ratio(rate_hz) else {
            return *self;
        };
        EngineConfig {
            likelihood_tempering: self.likelihood_tempering * r,
            snis_alpha: self.snis_alpha * r,
            ..*self
        }
    }

    /// `reference / rate` when a demonstration sampled at `rate_hz` is faster than
    /// [`EngineConfig::reference_rate_hz`] and [`EngineConfig::at_rate`] folds it back;
    /// `None` otherwise. A rate within round-off of the reference (a median interval
    /// of 0.1 s read from a file) is the reference.
    pub fn fold_ratio(&self, rate_hz: f64) -> Option<f64> {
        let r = self.reference_rate_hz / rate_hz;
        (r.is_finite() && r > 0.0 && r < 1.0 - 1e-6).then_some(r)
    }

    /// The filter's measurement noise: the sensor's, plus the model errors of V-A's
    /// factors ([`NoiseModel::with_model_error`], set for the paper's sensor).
    fn filter_noise(&self) -> NoiseModel {
        self.sensor_noise.with_model_error(
            &NoiseModel::paper_sensor(),
            self.pose_factor,
            self.wrench_factor,
        )
    }
}

/// Errors of the engine layer.
#[derive(Debug, thiserror::Error)]
pub enum EngineError {
    /// The library has no free-space template.
    #[error("library `{library}` has no free-space template; declare the template with no contacts so a demonstration can start in free space")]
    NoFreeTemplate {
        /// Library name.
        library: String,
    },
    /// A template's state layout is not the EC blocks the filters use.
    #[error("template `{template}` of library `{library}`: contact {contact} does not lay its features out as one EC block (vertex, then face); give every contact its own roles in the EC type's order")]
    Layout {
        /// Library name.
        library: String,
        /// Template name.
        template: String,
        /// Contact index.
        contact: usize,
    },
    /// The demonstration is empty.
    #[error("the demonstration has no samples")]
    Empty,
    /// SNIS fired with no state before the updates it undoes (an internal invariant).
    #[error("sample {sample}: the consistency test fired with no earlier state to return to; this is a bug in polyfeat, please report it with the demonstration")]
    NothingToUndo {
        /// The sample at which SNIS fired.
        sample: usize,
    },
    /// A numerical failure in the filters.
    #[error(transparent)]
    Filter(#[from] FilterError),
}

/// Where a hypothesis is declared.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum HypSource {
    Template(HypRef),
    Transition(TransitionId, usize),
}

/// A selected hypothesis instance, bound to CF role indices.
#[derive(Clone, Debug)]
struct Selected {
    source: HypSource,
    instance: String,
    /// For each role of the hypothesis' template, the current CF role it is bound to.
    roles: Vec<usize>,
}

/// A derived feature created by a selected hypothesis.
#[derive(Clone, Debug, PartialEq)]
struct Created {
    kind: String,
    id: String,
    parts: Vec<String>,
}

/// The current contact formation.
#[derive(Clone)]
struct Cf {
    template: TemplateId,
    /// Stable binding key of every template role (its feature id when created).
    keys: Vec<String>,
    /// Merges in force from earlier decisions and the primitive model: (from, into).
    base_merges: Vec<(String, String)>,
    /// Hypotheses in force from earlier decisions.
    base: Vec<Selected>,
    base_created: Vec<Created>,
    /// The primitive model chosen after the transition into this CF.
    primitive: Option<(Selected, String)>,
    /// The current reduced model of this CF (None = no extra hypothesis).
    reduction: Option<(Selected, String)>,
    nmskf: Nmskf,
    /// Each compared model's log evidence at the last comparison that included it
    /// (a periodic re-comparison leaves distant models out, and the reductions of a
    /// primitive model that trails by more than `primitive_margin` are not compared:
    /// their entries are older, over fewer samples).
    evidence: BTreeMap<String, f64>,
    /// The models of the last comparison: the entries of `evidence` over the same
    /// data, which are reported.
    compared: std::collections::BTreeSet<String>,
    n_params: usize,
    last: Option<Projection>,
    /// Each compared model's last projection (by its evidence key): the start of its
    /// next projection, a few iterations away when the data have moved little.
    starts: std::sync::Arc<BTreeMap<String, DVector<f64>>>,
    /// Each compared model's prior normaliser, with a fingerprint of the prior it
    /// was computed under ([`Projection::prior_normaliser`]).
    priors: std::sync::Arc<BTreeMap<String, (u64, f64)>>,
    /// Evidence key of the selected model (its entry in `starts` and `priors`).
    selected_key: Option<String>,
    /// The transition that led into this CF (its proposals are the primitive models).
    origin: Option<TransitionId>,
    /// True once the first selection was made.
    decided: bool,
    /// Reduced models left out of the last re-comparison (by evidence key).
    skipped: std::collections::BTreeSet<String>,
}

impl Cf {
    /// A CF of `template` with this filter, before any decision.
    fn new(template: TemplateId, nmskf: Nmskf) -> Self {
        Cf {
            template,
            keys: vec![],
            base_merges: vec![],
            base: vec![],
            base_created: vec![],
            primitive: None,
            reduction: None,
            nmskf,
            evidence: BTreeMap::new(),
            compared: Default::default(),
            n_params: 0,
            last: None,
            starts: Default::default(),
            priors: Default::default(),
            selected_key: None,
            skipped: Default::default(),
            origin: None,
            decided: false,
        }
    }

    /// The names of the selected primitive and reduced models.
    fn models(&self) -> (Option<String>, Option<String>) {
        (
            self.primitive.as_ref().map(|r| r.1.clone()),
            self.reduction.as_ref().map(|r| r.1.clone()),
        )
    }
}

/// Selection levels, in the order they are applied.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Level {
    Primitive,
    Reduction,
}

/// Per-CF record used to build the segments.
#[derive(Clone, Debug)]
struct CfRecord {
    formation: String,
    free: bool,
    hypothesis: String,
    assumptions: Vec<String>,
    parameters: usize,
    contacts: Vec<ContactReport>,
    log_evidence: BTreeMap<String, f64>,
    features: Option<FeatureSet>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Label {
    Cf(usize),
    Transient,
}

/// Which transients (eq. 24) put the gains to a decision where the SNIS is quiet
/// ([`EngineConfig::decide_after_transient`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum TransientDecision {
    /// None: decisions are the SNIS's alone.
    #[default]
    Never,
    /// Those after which the contact points stand still ([`REST_SECONDS`]): there
    /// the friction direction is unknown and a gain's push is within the static
    /// friction of the old contacts, which hides it from the SNIS until sliding
    /// begins. Where the object moves after a transient (an onset or a reversal of
    /// sliding friction), the friction model already knows the direction and the
    /// SNIS sees a gain.
    AtRest,
    /// Every transient.
    Always,
}

/// How long (s) after a transient the contact points must stay still for
/// [`TransientDecision::AtRest`].
pub const REST_SECONDS: f64 = 0.5;

/// Whether every contact point of `nmskf`'s ECs (at its linearisation point) stays
/// within the pose sensor's noise of where it is at sample `k` over the next `n`
/// samples: its displacement `(R_j − R_k) c + t_j − t_k` below the 99.9 % point of
/// χ²(3) (16.27) for the noise of two measured poses, `2 (σ_t² + |c|² σ_θ²)` per axis
/// (the largest variances of the sensor's position and orientation). With no
/// samples after `k`, not at rest (nothing shows it).
fn contacts_at_rest(
    nmskf: &Nmskf,
    samples: &[Sample],
    k: usize,
    n: usize,
    noise: &NoiseModel,
) -> bool {
    if k + 1 >= samples.len() {
        return false;
    }
    let s0 = &samples[k];
    let var_t = (0..3).map(|i| noise.pose[(i, i)]).fold(0.0, f64::max);
    let var_r = (3..6).map(|i| noise.pose[(i, i)]).fold(0.0, f64::max);
    let points: Vec<Vector3<f64>> = nmskf
        .blocks()
        .iter()
        .map(|b| {
            s0.pose
                .inverse_transform(&b.kind.model().contact_point_world(&b.lin, &s0.pose))
        })
        .collect();
    let end = (k + n).min(samples.len() - 1);
    points.iter().all(|c| {
        let var = 2.0 * (var_t + c.norm_squared() * var_r);
        let x0 = s0.pose.transform(c);
        samples[k + 1..=end]
            .iter()
            .all(|s| (s.pose.transform(c) - x0).norm_squared() <= 16.27 * var)
    })
}

/// How much the last EC of a CF adds to the wrench space of the others: the norm of
/// its wrench base column, whitened by the wrench noise, outside the span of theirs,
/// relative to its norm (0: a wrench the other contacts already explain, such as a
/// fourth point of a face on a face; 1: orthogonal to them), at the linearisation
/// points.
fn new_wrench_direction(nmskf: &Nmskf, pose: &crate::geometry::Pose, noise: &NoiseModel) -> f64 {
    let blocks = nmskf.blocks();
    let kinds: Vec<EcKind> = blocks.iter().map(|b| b.kind).collect();
    let x: Vec<f64> = blocks.iter().flat_map(|b| b.lin.iter().copied()).collect();
    wrench_novelty(&kinds, &x, pose, noise)
}

/// Why a decision was opened ([`decide`]).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Opened {
    /// The SNIS fired: every candidate of the library's transition graph.
    Alarm,
    /// After a transient at rest ([`EngineConfig::decide_after_transient`]): the
    /// gains against the same CF.
    AfterTransient,
    /// To retract the gain of this EC ([`EngineConfig::retract_redundant_gains`]):
    /// its loss alone.
    Retraction(usize),
}

/// Angle (rad) within which [`redundant_gain`] takes a gained vertex's face for
/// parallel to a face already in contact, and distance (m) within which for its plane.
const RETRACT_PLANE: (f64, f64) = (0.05, 0.02);

/// The EC by whose gain the CF was entered, when at the NMSKF's own estimate
/// (unlifted, without the selected model's constraints) its face is its own (not
/// tied), parallel to another EC's face within [`RETRACT_PLANE`]'s angle with a
/// normal fixed to a fifth of it, not that face's plane, and its wrench column adds
/// less than `min_novelty` to the other ECs' wrench space
/// ([`EngineConfig::retract_redundant_gains`]).
fn redundant_gain(
    lib: &CompiledLibrary,
    cf: &Cf,
    pose: &crate::geometry::Pose,
    noise: &NoiseModel,
    min_novelty: f64,
) -> Option<usize> {
    let tr = &lib.transitions[cf.origin?].transition;
    let gained = tr.new_contact.filter(|_| tr.kind == TransitionKind::Gain)?;
    let n = cf.nmskf.n_contacts();
    // Only a contact on a face of its own: a point gained on a face in contact may
    // wander in the NMSKF to where its column is (nearly) the others' (its in-face
    // position is bounded only by the centres of pressure), and is judged by its
    // reduction instead.
    if n < 2 || gained >= n || (0..n).any(|i| i != gained && cf.nmskf.tied(i, gained)) {
        return None;
    }
    let post = cf.nmskf.posterior();
    let kinds = kinds_of(lib, cf.template);
    let x = unlift(&kinds, &post.mu, &post.lin);
    // The blocks (kind, parameters) in order.
    let mut blocks: Vec<(EcKind, &[f64])> = Vec::with_capacity(kinds.len());
    let mut o = 0;
    for k in &kinds {
        let n = k.model().n_params();
        blocks.push((*k, x.as_slice().get(o..o + n)?));
        o += n;
    }
    // Only a face parallel to one in contact but not its plane: another point of a
    // face in contact may lie where its column is nearly the others' (the data may
    // not fix its place in the face), and a face whose normal the data do not fix (a
    // wall's tilt) may wander; a parallel copy at another offset is what a flat slide
    // cannot tell from the contacts it has.
    let faces: Vec<Option<(Vector3<f64>, f64)>> = blocks
        .iter()
        .map(|(k, b)| (*k == EcKind::VertexFace).then(|| (Vector3::new(b[3], b[4], b[5]), b[6])))
        .collect();
    let (ng, dg) = faces[gained]?;
    let (angle, dist) = RETRACT_PLANE;
    // And only a normal the data fix: its standard deviation across itself (in the
    // lift, where the normal is `n` unscaled) within a fifth of that angle.
    let ol: usize = kinds[..gained].iter().map(|k| k.model().n_lift()).sum();
    let (nl, cn) = (
        Vector3::new(post.mu[ol + 9], post.mu[ol + 10], post.mu[ol + 11]),
        post.p.fixed_view::<3, 3>(ol + 9, ol + 9).into_owned(),
    );
    let u = nl.normalize();
    let pr = nalgebra::Matrix3::identity() - u * u.transpose();
    let across = pr * cn * pr;
    let sigma = across.symmetric_eigenvalues().amax().max(0.0).sqrt() / nl.norm();
    if sigma.is_nan() || sigma >= angle / 5.0 {
        return None;
    }
    let parallel = |i: usize| faces[i].is_some_and(|(ni, _)| ni.angle(&ng) < angle);
    let coplanar = |i: usize| parallel(i) && faces[i].is_some_and(|(_, di)| (di - dg).abs() < dist);
    let others = || (0..faces.len()).filter(|&i| i != gained);
    if !others().any(parallel) || others().any(coplanar) {
        return None;
    }
    // The blocks with the gained one last.
    let last = blocks.remove(gained);
    blocks.push(last);
    let ks: Vec<EcKind> = blocks.iter().map(|b| b.0).collect();
    let xs: Vec<f64> = blocks.iter().flat_map(|b| b.1.iter().copied()).collect();
    (wrench_novelty(&ks, &xs, pose, noise) < min_novelty).then_some(gained)
}

/// [`new_wrench_direction`] for ECs of these kinds with parameters `x` (the blocks
/// side by side, as a projection's estimate).
fn wrench_novelty(
    kinds: &[EcKind],
    x: &[f64],
    pose: &crate::geometry::Pose,
    noise: &NoiseModel,
) -> f64 {
    let w = nalgebra::Vector6::from_fn(|i, _| 1.0 / noise.wrench[(i, i)].sqrt().max(1e-300));
    let mut cols = Vec::with_capacity(kinds.len());
    let mut o = 0;
    for k in kinds {
        let m = k.model();
        let n = m.n_params();
        let Some(xb) = x.get(o..o + n) else {
            return 1.0;
        };
        cols.push(m.wrench_base(xb, pose).component_mul(&w));
        o += n;
    }
    let Some((mut r, old)) = cols.split_last().map(|(r, o)| (*r, o)) else {
        return 1.0;
    };
    let norm = r.norm();
    if norm <= 0.0 || !norm.is_finite() {
        return 0.0;
    }
    let mut basis: Vec<nalgebra::Vector6<f64>> = Vec::new();
    for c in old {
        let mut v = *c;
        for _ in 0..2 {
            for e in &basis {
                v -= e * e.dot(&v);
            }
        }
        if v.norm() > 1e-9 * norm {
            basis.push(v.normalize());
        }
    }
    for _ in 0..2 {
        for e in &basis {
            r -= e * e.dot(&r);
        }
    }
    r.norm() / norm
}

/// Whether the last EC of a CF, a v-f contact, adds no wrench direction wherever on its
/// face its vertex lies: its [`wrench_novelty`] is below `threshold` at the estimate
/// and at two points a length `l` away from it in the face. Three contacts on a face
/// carry every normal force on it; two carry those on their line only, so a new point
/// near that line (an early, poorly placed estimate) still counts as new.
fn face_carried(
    kinds: &[EcKind],
    x: &[f64],
    pose: &crate::geometry::Pose,
    noise: &NoiseModel,
    threshold: f64,
    l: f64,
) -> bool {
    let Some(&EcKind::VertexFace) = kinds.last() else {
        return false;
    };
    let o = x
        .len()
        .saturating_sub(EcKind::VertexFace.model().n_params());
    let Some(last) = x.get(o..) else {
        return false;
    };
    // The face's normal in {g} and two directions in the face.
    let n = pose.r.transpose() * nalgebra::Vector3::new(last[3], last[4], last[5]);
    if n.norm() < 1e-12 {
        return false;
    }
    let n = n.normalize();
    let p = crate::geometry::any_perp(&n);
    let (e1, e2) = (n.cross(&p), -p);
    let mut y = x.to_vec();
    [nalgebra::Vector3::zeros(), e1 * l, e2 * l]
        .iter()
        .all(|dp| {
            for c in 0..3 {
                y[o + c] = last[c] + dp[c];
            }
            wrench_novelty(kinds, &y, pose, noise) < threshold
        })
}

/// Whether two v-f ECs of the estimate `x` (the blocks' parameters side by side) are
/// one contact counted twice: their vertices within `frac · l` of each other, their
/// unit normals within `frac` and their offsets within `frac · l`, with `l` the prior
/// length scale ([`EngineConfig::duplicate_tolerance`]). A vertex on two different
/// faces (`v2 = v1` on the wall) or two vertices on one face are not. `frac = 0`
/// finds none.
fn duplicate_contacts(kinds: &[EcKind], x: &[f64], frac: f64, l: f64) -> bool {
    let n = EcKind::VertexFace.model().n_params();
    let mut vf: Vec<(Vector3<f64>, Vector3<f64>, f64)> = Vec::new();
    let mut o = 0;
    for k in kinds {
        if *k == EcKind::VertexFace {
            if let Some(b) = x.get(o..o + n) {
                vf.push((
                    Vector3::new(b[0], b[1], b[2]),
                    Vector3::new(b[3], b[4], b[5]),
                    b[6],
                ));
            }
        }
        o += k.model().n_params();
    }
    vf.iter().enumerate().any(|(i, (pa, na, da))| {
        vf[i + 1..].iter().any(|(pb, nb, db)| {
            (pa - pb).norm() < frac * l && (na - nb).norm() < frac && (da - db).abs() < frac * l
        })
    })
}

/// A fingerprint of the IEKF prior (mean and covariance, bit for bit): a cached prior
/// normaliser is reused only under the prior it was computed for.
fn prior_fingerprint(info: &Information) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    info.prior_x.len().hash(&mut h);
    for v in info.prior_x.iter().chain(info.prior_px.iter()) {
        v.to_bits().hash(&mut h);
    }
    h.finish()
}

/// Name of the "no extra hypothesis" option compared with every reduction set.
pub const NO_REDUCTION: &str = "no extra hypothesis";

#[derive(Clone)]
struct Engine<'a> {
    lib: &'a CompiledLibrary,
    cfg: EngineConfig,
    counters: BTreeMap<String, usize>,
    decisions: Vec<DecisionReport>,
    model_vertices: BTreeMap<String, VertexReport>,
    model_faces: BTreeMap<String, FaceReport>,
    model_created: Vec<Created>,
    /// Set while the comparison that closes a CF runs ([`EngineConfig::selection_margin`]).
    closing: bool,
}

/// The data information of a CF's posterior as the engine's projections weigh it:
/// the wrench's geometric information at [`EngineConfig::wrench_information`], the
/// likelihood's power [`EngineConfig::likelihood_tempering`].
fn weighted_information(
    cfg: &EngineConfig,
    post: &crate::filter::nmskf::LiftedPosterior,
) -> Result<Information, FilterError> {
    Information::from_posterior(post)?
        .discount_wrench(post, cfg.wrench_information)?
        .tempered(cfg.likelihood_tempering)
}

/// The state columns of the vertex of the CF's last EC when the CF was entered by a
/// gain (the gained contact is the last block) and that EC is vertex-face.
fn new_vertex_columns(lib: &CompiledLibrary, cf: &Cf) -> Option<std::ops::Range<usize>> {
    let tid = cf.origin?;
    if lib.transitions[tid].transition.kind != TransitionKind::Gain {
        return None;
    }
    let kinds = kinds_of(lib, cf.template);
    let last = *kinds.last()?;
    if last != EcKind::VertexFace {
        return None;
    }
    let o: usize = kinds[..kinds.len() - 1]
        .iter()
        .map(|k| k.model().n_params())
        .sum();
    Some(o..o + 3)
}

/// Whether a constraint set's Jacobian at `x` has a non-zero entry in `cols`.
fn touches(c: &dyn Constraints, cols: &std::ops::Range<usize>, x: &DVector<f64>) -> bool {
    let (m, n) = (c.len(), x.len());
    if m == 0 || cols.end > n {
        return false;
    }
    let mut res = vec![0.0; m];
    let mut jac = vec![0.0; m * n];
    c.eval(x.as_slice(), &mut res, &mut jac);
    (0..m).any(|r| cols.clone().any(|j| jac[r * n + j] != 0.0))
}

/// Whether every object vertex of the model (the vertex of each v-f EC) lies within
/// `k` prior standard deviations of its prior mean (Mahalanobis distance under the
/// primitive prior); see [`EngineConfig::vertex_prior_support`].
fn vertices_within_prior(kinds: &[EcKind], x: &DVector<f64>, info: &Information, k: f64) -> bool {
    let mut o = 0;
    for kind in kinds {
        let np = kind.model().n_params();
        if *kind == EcKind::VertexFace && o + 3 <= x.len() && o + 3 <= info.prior_x.len() {
            let d = x.rows(o, 3) - info.prior_x.rows(o, 3);
            let p = info.prior_px.view((o, o), (3, 3)).into_owned();
            if let Some(c) = p.cholesky() {
                if d.dot(&c.solve(&d)) > k * k {
                    return false;
                }
            }
        }
        o += np;
    }
    true
}

fn kinds_of(lib: &CompiledLibrary, t: TemplateId) -> Vec<EcKind> {
    lib.library.templates[t]
        .contacts
        .iter()
        .map(|c| c.ec)
        .collect()
}

fn check_layout(lib: &CompiledLibrary) -> Result<(), EngineError> {
    for t in &lib.library.templates {
        let mut off = 0;
        for (ci, c) in t.contacts.iter().enumerate() {
            let mut o = c.offset;
            let ok_start = c.offset == off;
            let mut ok = ok_start;
            for &r in &c.roles {
                let role = &t.roles[r];
                ok &= role.offset == o && role.contact == ci;
                o += lib.library.kinds[role.kind].n_params();
            }
            ok &= o - c.offset == c.ec.model().n_params();
            if !ok {
                return Err(EngineError::Layout {
                    library: lib.library.name.clone(),
                    template: t.name.clone(),
                    contact: ci,
                });
            }
            off = o;
        }
    }
    Ok(())
}

impl<'a> Engine<'a> {
    fn hyp(&self, s: HypSource) -> &'a CompiledHypothesis {
        match s {
            HypSource::Template(r) => self.lib.hypothesis(r),
            HypSource::Transition(t, i) => &self.lib.transitions[t].propose[i],
        }
    }

    fn kind_name(&self, t: TemplateId, role: usize) -> &'a str {
        let k = self.lib.library.templates[t].roles[role].kind;
        &self.lib.library.kinds[k].def.name
    }

    fn fresh_id(&mut self, kind: &str) -> String {
        let prefix: String = kind
            .chars()
            .next()
            .map(|c| c.to_string())
            .unwrap_or_default();
        let c = self.counters.entry(prefix.clone()).or_insert(0);
        *c += 1;
        format!("{prefix}{c}")
    }

    /// Merges and created features of the selections in force: the base, then the
    /// primitive model, then (optionally) the reduction.
    fn overlay(&self, cf: &Cf, upto: Level) -> (Vec<(String, String)>, Vec<Created>) {
        let mut merges = cf.base_merges.clone();
        let mut created = cf.base_created.clone();
        let mut levels = Vec::new();
        if upto >= Level::Primitive {
            levels.extend(cf.primitive.as_ref().map(|p| &p.0));
        }
        if upto >= Level::Reduction {
            levels.extend(cf.reduction.as_ref().map(|r| &r.0));
        }
        for sel in levels {
            self.reinstantiate(cf, sel, &mut merges, &mut created);
        }
        (merges, created)
    }

    /// Instantiate a selection again after the merges and created features before it,
    /// and add its own merges and created features to them.
    fn reinstantiate(
        &self,
        cf: &Cf,
        sel: &Selected,
        merges: &mut Vec<(String, String)>,
        created: &mut Vec<Created>,
    ) -> Option<Instance> {
        let ctx = self.context_with(cf, &sel.roles, merges, created);
        let inst = self
            .hyp(sel.source)
            .instantiate(&ctx)
            .into_iter()
            .find(|i| i.name == sel.instance)?;
        merges.extend(inst.merges.iter().map(|m| (m.from.clone(), m.into.clone())));
        created.extend(creates_of(&inst));
        Some(inst)
    }

    /// Feature id of every role: its key with the merges in force applied.
    fn ids(&self, cf: &Cf) -> Vec<String> {
        let (merges, _) = self.overlay(cf, Level::Reduction);
        resolve_ids(&cf.keys, &merges)
    }

    fn created(&self, cf: &Cf) -> Vec<Created> {
        self.overlay(cf, Level::Reduction).1
    }

    /// The instantiation context of a hypothesis bound to CF roles, after the given
    /// merges and created features.
    ///
    /// Roles are bound by their stable keys; the existing features are the distinct
    /// features after the merges, each named by the key of its first role.
    fn context_with(
        &self,
        cf: &Cf,
        roles: &[usize],
        merges: &[(String, String)],
        created: &[Created],
    ) -> Context {
        let tpl = &self.lib.library.templates[cf.template];
        let ids = resolve_ids(&cf.keys, merges);
        let mut existing: Vec<ExistingFeature> = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        for (r, id) in ids.iter().enumerate() {
            if seen.insert(id.clone()) {
                existing.push(ExistingFeature::block(
                    cf.keys[r].clone(),
                    self.kind_name(cf.template, r).to_string(),
                    tpl.roles[r].offset,
                ));
            }
        }
        for c in created {
            let parts: Option<Vec<ExistingFeature>> = c
                .parts
                .iter()
                .map(|p| existing.iter().find(|e| &e.id == p).cloned())
                .collect();
            if let Some(parts) = parts {
                existing.push(ExistingFeature {
                    id: c.id.clone(),
                    kind: c.kind.clone(),
                    place: Place::Parts(parts),
                });
            }
        }
        Context {
            roles: roles
                .iter()
                .map(|&r| RoleBinding {
                    id: cf.keys[r].clone(),
                    offset: tpl.roles[r].offset,
                })
                .collect(),
            existing,
            n_state: tpl.n_params,
        }
    }

    /// True when, after `merges`, two ECs of the CF have the same features.
    fn duplicates_ec(&self, cf: &Cf, merges: &[(String, String)]) -> bool {
        let ids = resolve_ids(&cf.keys, merges);
        let tpl = &self.lib.library.templates[cf.template];
        let pairs: Vec<Vec<&String>> = tpl
            .contacts
            .iter()
            .map(|c| c.roles.iter().map(|&r| &ids[r]).collect())
            .collect();
        (0..pairs.len()).any(|i| (0..i).any(|j| pairs[i] == pairs[j]))
    }

    fn identity(&self, cf: &Cf) -> Vec<usize> {
        (0..self.lib.library.templates[cf.template].roles.len()).collect()
    }

    /// Instances of the base selections (hypotheses in force from earlier CFs).
    /// The hypotheses in force from earlier decisions, with the merges and created
    /// features they leave (those of the CF's own record included).
    fn base_overlay(&self, cf: &Cf) -> (Vec<Instance>, Vec<(String, String)>, Vec<Created>) {
        let base = self.base_instances(cf);
        let mut merges = cf.base_merges.clone();
        let mut created = cf.base_created.clone();
        for i in &base {
            merges.extend(i.merges.iter().map(|x| (x.from.clone(), x.into.clone())));
            created.extend(creates_of(i));
        }
        (base, merges, created)
    }

    fn base_instances(&self, cf: &Cf) -> Vec<Instance> {
        let mut merges: Vec<(String, String)> = Vec::new();
        let mut created: Vec<Created> = Vec::new();
        cf.base
            .iter()
            .filter_map(|sel| self.reinstantiate(cf, sel, &mut merges, &mut created))
            .collect()
    }

    fn evaluate(
        &self,
        cf: &Cf,
        post_lin: &LiftedPosterior,
        info: &Information,
        cons: &[&Instance],
        key: Option<&str>,
        both_starts: bool,
    ) -> Result<Projection, FilterError> {
        let kinds = kinds_of(self.lib, cf.template);
        let project = |x0: &DVector<f64>| self.project_from(cf, info, cons, key, x0);
        // This model's own last projection first.
        if let Some(x0) = key.and_then(|k| cf.starts.get(k)) {
            if x0.len() == post_lin.lin.len() {
                if let Ok(p) = project(x0) {
                    if p.converged {
                        return Ok(p);
                    }
                }
            }
        }
        // Start from the last projection, else from the linearisation points (the old
        // blocks' last estimates and a new block's fitted initial estimate).
        let x_init = match &cf.last {
            Some(p) if p.x.len() == post_lin.lin.len() => p.x.clone(),
            _ => post_lin.lin.clone(),
        };
        let first = project(&x_init);
        // A second start from the unlifted NMSKF mean guards against a stale start.
        let alt = unlift(&kinds, &post_lin.mu, &post_lin.lin);
        match first {
            Ok(p) if p.converged && !both_starts => Ok(p),
            _ => {
                let second = project(&alt);
                match (first, second) {
                    (Ok(a), Ok(b)) => Ok(if b.log_evidence > a.log_evidence {
                        b
                    } else {
                        a
                    }),
                    (Ok(a), Err(_)) => Ok(a),
                    (Err(_), Ok(b)) => Ok(b),
                    (Err(e), Err(_)) => Err(e),
                }
            }
        }
    }

    /// The IEKF projection (eqs. 19–22) of one model from the start `x0`.
    fn project_from(
        &self,
        cf: &Cf,
        info: &Information,
        cons: &[&Instance],
        key: Option<&str>,
        x0: &DVector<f64>,
    ) -> Result<Projection, FilterError> {
        let kinds = kinds_of(self.lib, cf.template);
        let lift = CfLift::new(&kinds);
        let norm = Normalisation::new(&kinds);
        let refs: Vec<&dyn Constraints> = cons.iter().map(|c| *c as &dyn Constraints).collect();
        // The prior normaliser depends on the prior and the constraints only.
        let fp = prior_fingerprint(info);
        let pn = key
            .and_then(|k| cf.priors.get(k))
            .and_then(|&(f, v)| (f == fp).then_some(v));
        project_with_prior(info, &lift, &norm, &refs, x0, &self.cfg.projection, pn)
    }

    /// A reduction whose constraints the unreduced model's estimate satisfies within
    /// its uncertainty (the Wald statistic `cᵀ(J P Jᵀ)⁺c` of the reduction's own
    /// constraints at that estimate below [`EngineConfig::restart_wald_quantile`]'s
    /// χ² point) should gain evidence over it (II-F: the Occam factor of the
    /// parameters it removes). If its projection came out below the unreduced
    /// model's, it converged to another local optimum of the curved lift, and it is
    /// projected again from the unreduced estimate; the better of the two is kept.
    /// (`cube_in_corner` seed 3: "v4 on the edge through v1 along ez" 110 nats below
    /// the unreduced model whose estimate satisfies it.) `jobs[j].1`'s last instance
    /// is the reduction (see `select_models`); `reduced[j]` is, for a reduced job,
    /// the job of the same primitive without a reduction.
    fn restart_consistent_reductions(
        &self,
        cf: &Cf,
        info: &Information,
        jobs: &[(Option<String>, Vec<&Instance>)],
        reduced: &[Option<usize>],
        results: &mut [Result<Projection, FilterError>],
    ) {
        let q = self.cfg.restart_wald_quantile;
        if q.is_nan() || q <= 0.0 {
            return;
        }
        for j in 0..jobs.len() {
            let Some(u) = reduced[j] else {
                continue;
            };
            let Ok(pu) = &results[u] else {
                continue;
            };
            let below = match &results[j] {
                Ok(p) => p.log_evidence < pu.log_evidence,
                Err(_) => true,
            };
            let Some(red) = jobs[j].1.last() else {
                continue;
            };
            if !below || !wald_consistent(*red as &dyn Constraints, &pu.x, &pu.cov, q) {
                continue;
            }
            let Ok(p) = self.project_from(cf, info, &jobs[j].1, jobs[j].0.as_deref(), &pu.x) else {
                continue;
            };
            let better = match &results[j] {
                Ok(old) => p.log_evidence > old.log_evidence,
                Err(_) => true,
            };
            if better {
                results[j] = Ok(p);
            }
        }
    }

    /// [`Engine::evaluate_all`], projecting once per distinct manifold: reductions on
    /// one primitive model that constrain the same manifold (a vertex in the plane
    /// through v1, v2 or v3 perpendicular to ez, once the three lie in that plane) get
    /// the first one's projection ([`same_manifold`], tested on a point of the first's
    /// manifold near the start). `meta` holds each job's primitive index.
    fn evaluate_distinct(
        &self,
        cf: &Cf,
        post: &LiftedPosterior,
        info: &Information,
        jobs: &[(Option<String>, Vec<&Instance>)],
        meta: &[(usize, Option<usize>)],
        both_starts: bool,
    ) -> Vec<Result<Projection, FilterError>> {
        let kinds = kinds_of(self.lib, cf.template);
        let norm = Normalisation::new(&kinds);
        let x0 = match &cf.last {
            Some(p) if p.x.len() == post.lin.len() => p.x.clone(),
            _ => post.lin.clone(),
        };
        let tol = self.cfg.projection.rank_tol;
        let sets = |j: usize| -> Vec<&dyn Constraints> {
            jobs[j].1.iter().map(|c| *c as &dyn Constraints).collect()
        };
        // The distinct jobs (with a point of each one's manifold), and for every job
        // the slot of the first earlier one on the same primitive and manifold, else
        // its own.
        // Each distinct job's projection starts as soon as it is found distinct, and
        // runs beside the search for the next ones.
        let mut distinct: Vec<(usize, DVector<f64>)> = Vec::new();
        let mut slot: Vec<usize> = Vec::with_capacity(jobs.len());
        let cells: Vec<std::sync::OnceLock<Result<Projection, FilterError>>> = (0..jobs.len())
            .map(|_| std::sync::OnceLock::new())
            .collect();
        rayon::scope(|scope| {
            for j in 0..jobs.len() {
                let found = distinct.iter().position(|(i, point)| {
                    meta[*i].0 == meta[j].0 && same_manifold(&norm, &sets(*i), &sets(j), point, tol)
                });
                slot.push(found.unwrap_or_else(|| {
                    distinct.push((j, onto_constraints(&norm, &sets(j), &x0, tol)));
                    let cell = &cells[distinct.len() - 1];
                    let job = &jobs[j];
                    scope.spawn(move |_| {
                        let _ = cell.set(self.evaluate(
                            cf,
                            post,
                            info,
                            &job.1,
                            job.0.as_deref(),
                            both_starts,
                        ));
                    });
                    distinct.len() - 1
                }));
            }
        });
        // (Every spawned projection has run when the scope ends: a cell is empty only
        // if its projection panicked, which the scope propagates.)
        slot.iter()
            .map(|&k| {
                cells[k]
                    .get()
                    .cloned()
                    .unwrap_or(Err(FilterError::NonFinite {
                        what: "IEKF projection (not run)",
                    }))
            })
            .collect()
    }

    /// [`Engine::evaluate`] of each (start key, constraint set), in parallel; the
    /// results in the order of `jobs`.
    fn evaluate_all(
        &self,
        cf: &Cf,
        post: &LiftedPosterior,
        info: &Information,
        jobs: &[(Option<String>, Vec<&Instance>)],
        both_starts: bool,
    ) -> Vec<Result<Projection, FilterError>> {
        use rayon::prelude::*;
        jobs.par_iter()
            .map(|(key, cons)| self.evaluate(cf, post, info, cons, key.as_deref(), both_starts))
            .collect()
    }

    /// The comparison that closes a CF (at the transition out of it, or the end of the
    /// demonstration): [`Engine::select_models`] with
    /// [`EngineConfig::selection_margin`] in force.
    fn close_models(&mut self, cf: &mut Cf, at: usize) -> Result<(), FilterError> {
        self.closing = true;
        let r = self.select_models(cf, at, false);
        self.closing = false;
        r
    }

    /// Steps 4–5: compare the primitive models proposed after the transition into this
    /// CF (Table I, TR_i) and, on top of each, the template's reduction hypotheses
    /// (F_i, plus "no extra hypothesis"); keep the most plausible pair and record a
    /// switch when it changes while the CF lasts (IV-C step 5). `periodic` marks the
    /// re-comparisons while the CF lasts, which may leave distant models out
    /// ([`EngineConfig::reselect_skip_margin`]).
    fn select_models(&mut self, cf: &mut Cf, at: usize, periodic: bool) -> Result<(), FilterError> {
        let both_starts = self.cfg.second_start.applies(!periodic);
        if cf.nmskf.n_contacts() == 0 {
            return Ok(());
        }
        let post = cf.nmskf.posterior();
        let info = weighted_information(&self.cfg, &post)?;
        let (base, bm, bc) = self.base_overlay(cf);
        let identity = self.identity(cf);
        let t = cf.template;
        // Primitive options.
        let mut prims: Vec<Option<(Selected, Instance)>> = Vec::new();
        if let Some(tid) = cf.origin {
            let ctx = self.context_with(cf, &identity, &bm, &bc);
            for (i, h) in self.lib.transitions[tid].propose.iter().enumerate() {
                if h.excluded {
                    continue;
                }
                for inst in h.instantiate(&ctx) {
                    let sel = Selected {
                        source: HypSource::Transition(tid, i),
                        instance: inst.name.clone(),
                        roles: identity.clone(),
                    };
                    prims.push(Some((sel, inst)));
                }
            }
        }
        // No proposal (or every one relies on an assumption turned off): the
        // primitive model is the CF's own contacts.
        if prims.is_empty() {
            prims.push(None);
        }
        let mut evidence = BTreeMap::new();
        let mut starts: Vec<(String, DVector<f64>, f64)> = Vec::new();
        type Choice = (Option<(Selected, String)>, Option<(Selected, String)>);
        let mut best: Vec<(f64, Choice, Projection, String)> = Vec::new();
        let mut best_dup: Vec<(f64, Choice, Projection, String)> = Vec::new();
        // Keep the two most plausible primitive models (without reduction), the second
        // only within `primitive_margin` of the first, and compare the reductions on
        // top of those only.
        // The primitive model that constrains nothing (TR_i-H1: a new contact of its
        // own), where the transition proposes one.
        let general = prims.iter().find_map(|p| {
            p.as_ref()
                .filter(|(_, inst)| inst.is_empty())
                .map(|(_, inst)| inst.name.clone())
        });
        if prims.len() > 2 {
            let mut scored: Vec<(f64, usize)> = Vec::new();
            let jobs: Vec<(Option<String>, Vec<&Instance>)> = prims
                .iter()
                .map(|prim| {
                    let mut cons: Vec<&Instance> = base.iter().collect();
                    if let Some((_, inst)) = prim {
                        cons.push(inst);
                    }
                    (prim.as_ref().map(|(_, inst)| inst.name.clone()), cons)
                })
                .collect();
            let results = self.evaluate_all(cf, &post, &info, &jobs, both_starts);
            for (j, ((key, _), res)) in jobs.into_iter().zip(results).enumerate() {
                if let Ok(p) = res {
                    if let Some(k) = key {
                        evidence.insert(k.clone(), p.log_evidence);
                        starts.push((k, p.x.clone(), p.prior_normaliser));
                    }
                    scored.push((p.log_evidence, j));
                }
            }
            scored.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap_or(std::cmp::Ordering::Equal));
            let top = scored.first().map_or(0.0, |s| s.0);
            let keep: Vec<usize> = scored
                .iter()
                .take(2)
                .filter(|s| s.0 >= top - self.cfg.primitive_margin)
                .map(|s| s.1)
                .collect();
            let mut j = 0;
            prims.retain(|_| {
                let k = keep.contains(&j);
                j += 1;
                k
            });
        }
        // Every (primitive, reduction) pair to compare, in a fixed order; their
        // projections are independent and run in parallel, and are consumed in this
        // order, so the outcome does not depend on the thread count.
        let mut jobs: Vec<(Option<String>, Vec<&Instance>)> = Vec::new();
        let mut meta: Vec<(usize, Option<usize>)> = Vec::new();
        let mut red_sets: Vec<Vec<Option<(Selected, Instance)>>> = Vec::new();
        for prim in &prims {
            let mut m = bm.clone();
            let mut c = bc.clone();
            if let Some((_, inst)) = prim {
                m.extend(inst.merges.iter().map(|x| (x.from.clone(), x.into.clone())));
                c.extend(creates_of(inst));
            }
            let ctx = self.context_with(cf, &identity, &m, &c);
            let mut reds: Vec<Option<(Selected, Instance)>> = vec![None];
            let mut has_empty = false;
            for (i, h) in self.lib.hypotheses[t].iter().enumerate() {
                if h.excluded {
                    continue;
                }
                for inst in h.instantiate(&ctx) {
                    if inst.is_empty() {
                        has_empty = true;
                    }
                    let sel = Selected {
                        source: HypSource::Template(HypRef {
                            template: t,
                            index: i,
                        }),
                        instance: inst.name.clone(),
                        roles: identity.clone(),
                    };
                    reds.push(Some((sel, inst)));
                }
            }
            if has_empty {
                reds.remove(0);
            }
            red_sets.push(reds);
        }
        let trail_limit = cf
            .selected_key
            .as_ref()
            .and_then(|k| cf.evidence.get(k))
            .map_or(f64::NEG_INFINITY, |e| e - self.cfg.reselect_skip_margin);
        let mut skipped = std::collections::BTreeSet::new();
        // The gained contact's vertex columns (see below).
        let new_vertex = new_vertex_columns(self.lib, cf);
        for (pi, (prim, reds)) in prims.iter().zip(&red_sets).enumerate() {
            let mut m = bm.clone();
            let mut cons: Vec<&Instance> = base.iter().collect();
            if let Some((_, inst)) = prim {
                m.extend(inst.merges.iter().map(|x| (x.from.clone(), x.into.clone())));
                cons.push(inst);
            }
            let prim_name = prim.as_ref().map(|p| p.1.name.clone());
            // A primitive model that puts the gained contact at an existing vertex
            // (`v5 = v2`) leaves no new vertex: a reduction of the new vertex's
            // position would then constrain an old one, which earlier CFs estimated
            // and reduced (with `v5 = v2`, "v5 at v4's height" moves v4 to v2's
            // height: onto v1 and the floor's corner line, where the wall's tilt is
            // free). Such reductions are not compared. (Tested on the Jacobians: a
            // primitive and a reduction that both constrain the new vertex's
            // coordinates; the shipped primitives that do are `v_new = v_j`.)
            let pinned = new_vertex.as_ref().filter(|cols| {
                prim.as_ref()
                    .is_some_and(|(_, inst)| touches(inst, cols, &post.lin))
            });
            for (ri, red) in reds.iter().enumerate() {
                if let (Some(cols), Some((_, inst))) = (pinned, red) {
                    if touches(inst, cols, &post.lin) {
                        continue;
                    }
                }
                let mut all = cons.clone();
                let mut mm = m.clone();
                if let Some((_, inst)) = red {
                    all.push(inst);
                    mm.extend(inst.merges.iter().map(|x| (x.from.clone(), x.into.clone())));
                }
                // A model in which two ECs become the same vertex on the same face is
                // not a contact formation of this template.
                if self.duplicates_ec(cf, &mm) {
                    continue;
                }
                let red_name = red
                    .as_ref()
                    .map(|r| r.1.name.clone())
                    .unwrap_or_else(|| NO_REDUCTION.to_string());
                let key = match (&prim_name, red.as_ref().is_some_and(|r| !r.1.is_empty())) {
                    (Some(pn), true) => format!("{pn} + {red_name}"),
                    (Some(pn), false) => pn.clone(),
                    (None, _) => red_name.clone(),
                };
                if periodic
                    && cf.decided
                    && !cf.skipped.contains(&key)
                    && cf.evidence.get(&key).is_some_and(|e| *e < trail_limit)
                {
                    skipped.insert(key);
                    continue;
                }
                jobs.push((Some(key), all));
                meta.push((pi, Some(ri)));
            }
        }
        cf.skipped = skipped;
        let mut results = self.evaluate_distinct(cf, &post, &info, &jobs, &meta, both_starts);
        // Each reduced job's unreduced job on the same primitive.
        let is_reduction = |&(pi, ri): &(usize, Option<usize>)| {
            ri.and_then(|ri| red_sets[pi][ri].as_ref())
                .is_some_and(|(_, inst)| !inst.is_empty())
        };
        let reduced: Vec<Option<usize>> = meta
            .iter()
            .map(|mj| {
                if !is_reduction(mj) {
                    return None;
                }
                meta.iter().position(|mk| mk.0 == mj.0 && !is_reduction(mk))
            })
            .collect();
        self.restart_consistent_reductions(cf, &info, &jobs, &reduced, &mut results);
        let kinds = kinds_of(self.lib, t);
        let gained = cf
            .origin
            .is_some_and(|tid| self.lib.transitions[tid].transition.kind == TransitionKind::Gain);
        let pose = cf.nmskf.last_pose().copied();
        let noise = self.cfg.filter_noise();
        for (((key, _), (pi, ri)), res) in jobs.into_iter().zip(meta).zip(results) {
            let Ok(p) = res else {
                continue;
            };
            let key = key.unwrap_or_default();
            let prim = &prims[pi];
            let red = ri.and_then(|ri| red_sets[pi][ri].as_ref());
            starts.push((key.clone(), p.x.clone(), p.prior_normaliser));
            evidence.insert(key.clone(), p.log_evidence);
            let supported =
                vertices_within_prior(&kinds, &p.x, &info, self.cfg.vertex_prior_support);
            // In a CF entered by a gain, a model that puts the gained EC on a face where
            // the others already carry every normal force (a fourth point of a face on a
            // face: a floor contact under f-f) is the previous CF, not a new one.
            let novel = !gained
                || pose.as_ref().is_none_or(|ps| {
                    !face_carried(
                        &kinds,
                        p.x.as_slice(),
                        ps,
                        &noise,
                        self.cfg.min_gain_novelty,
                        self.cfg.prior.length_scale,
                    )
                });
            // A model whose estimate makes two of its contacts one contact twice is
            // a degenerate fit, taken only when no other model is left.
            let distinct = !duplicate_contacts(
                &kinds,
                p.x.as_slice(),
                self.cfg.duplicate_tolerance,
                self.cfg.prior.length_scale,
            );
            let pool = if distinct { &mut best } else { &mut best_dup };
            if supported && novel {
                let choice: Choice = (
                    prim.as_ref().map(|(s, i)| (s.clone(), i.name.clone())),
                    red.map(|(s, i)| (s.clone(), i.name.clone())),
                );
                pool.push((p.log_evidence, choice, p, key));
            }
        }
        if best.is_empty() {
            best = best_dup;
        }
        let margin = if self.closing {
            self.cfg.selection_margin
        } else {
            0.0
        };
        let best = most_general_within(best, margin, |c| (c.0, c.2.n_params));
        let fp = prior_fingerprint(&info);
        let (st, pr) = (
            std::sync::Arc::make_mut(&mut cf.starts),
            std::sync::Arc::make_mut(&mut cf.priors),
        );
        for (k, x, pn) in starts {
            pr.insert(k.clone(), (fp, pn));
            st.insert(k, x);
        }
        if let Some((_, _, _, key)) = &best {
            cf.selected_key = Some(key.clone());
        }
        if let Some((_, (prim, red), proj, _)) = best {
            let old = cf.models();
            let new = (
                prim.as_ref().map(|r| r.1.clone()),
                red.as_ref().map(|r| r.1.clone()),
            );
            let tname = &self.lib.library.templates[t].name;
            if old.0 != new.0 && new.0.is_some() {
                self.decisions.push(DecisionReport {
                    sample: at,
                    what: if cf.decided { "switch" } else { "primitive" }.into(),
                    detail: format!("{tname}: {}", new.0.clone().unwrap_or_default()),
                });
            }
            if old.1 != new.1 || !cf.decided {
                self.decisions.push(DecisionReport {
                    sample: at,
                    what: if cf.decided { "switch" } else { "reduction" }.into(),
                    detail: format!(
                        "{tname}: {} ({} parameters)",
                        new.1.clone().unwrap_or_else(|| NO_REDUCTION.into()),
                        proj.n_params
                    ),
                });
            }
            cf.decided = true;
            cf.primitive = prim;
            cf.reduction = red;
            cf.n_params = proj.n_params;
            for (k, v) in &evidence {
                cf.evidence.insert(k.clone(), *v);
            }
            cf.compared = evidence.keys().cloned().collect();
            self.tie_shared_faces(cf)?;
            // Linearise the NMSKF at a constrained primitive model's estimate (a new
            // contact at an existing vertex) only once the evidence prefers it to the
            // general one decisively; until then at the general one's, which the data
            // cannot reject.
            let hedge = general.as_ref().filter(|g| {
                cf.primitive.as_ref().is_some_and(|(_, n)| n != *g)
                    && evidence.get(*g).is_some_and(|e| {
                        cf.selected_key
                            .as_ref()
                            .and_then(|k| cf.evidence.get(k))
                            .is_some_and(|b| b - e < self.cfg.general_linearisation_margin)
                    })
            });
            let general_x = hedge
                .and_then(|g| cf.starts.get(g).cloned())
                .filter(|x| x.len() == proj.x.len());
            self.relinearise(cf, general_x.as_ref().unwrap_or(&proj.x));
            cf.last = Some(proj);
        }
        Ok(())
    }

    /// Tie, in the NMSKF, the faces of v-f ECs that the selected models merged into
    /// one (II-F; see [`Nmskf::tie_faces`]): the estimate and its linearisation follow
    /// the model in force, the data information (and so every Bayes factor) does not
    /// change. A tie stays when a later switch un-merges the faces.
    fn tie_shared_faces(&self, cf: &mut Cf) -> Result<(), FilterError> {
        let ids = self.ids(cf);
        let t = &self.lib.library.templates[cf.template];
        let face = |c: &crate::library::Contact| -> Option<&String> {
            (c.ec == EcKind::VertexFace)
                .then(|| c.roles.get(1).and_then(|&r| ids.get(r)))
                .flatten()
        };
        for (j, cj) in t.contacts.iter().enumerate() {
            let Some(fj) = face(cj) else { continue };
            let first = t.contacts[..j].iter().position(|ci| face(ci) == Some(fj));
            if let Some(i) = first {
                if !cf.nmskf.tied(i, j) {
                    cf.nmskf.tie_faces(i, j, FACE_TIE_STD, FACE_TIE_STD)?;
                }
            }
        }
        Ok(())
    }

    /// Re-project the selected model (no comparison) and re-linearise the NMSKF at its
    /// estimate: the cheap half of a re-selection, run often while a new CF's
    /// estimates still move ([`relinearise_due`](crate::filter::nmskf::relinearise_due)).
    fn refresh(&self, cf: &mut Cf) -> Result<(), FilterError> {
        if cf.nmskf.n_contacts() == 0 || !cf.decided {
            return Ok(());
        }
        let post = cf.nmskf.posterior();
        let info = weighted_information(&self.cfg, &post)?;
        let selected = self.selected_instances(cf);
        let cons: Vec<&Instance> = selected.iter().collect();
        let key = cf.selected_key.clone();
        let both_starts = self.cfg.second_start.applies(false);
        if let Ok(p) = self.evaluate(cf, &post, &info, &cons, key.as_deref(), both_starts) {
            if let Some(k) = key {
                let fp = prior_fingerprint(&info);
                std::sync::Arc::make_mut(&mut cf.priors)
                    .insert(k.clone(), (fp, p.prior_normaliser));
                std::sync::Arc::make_mut(&mut cf.starts).insert(k, p.x.clone());
            }
            self.relinearise(cf, &p.x);
            cf.last = Some(p);
        }
        Ok(())
    }

    /// Re-linearise the NMSKF at the projection of the CF's models without its
    /// reduction (the earlier CFs' hypotheses and the primitive model only); no change
    /// before the CF's first selection.
    fn relinearise_unreduced(&self, cf: &mut Cf) -> Result<(), FilterError> {
        if cf.nmskf.n_contacts() == 0 || !cf.decided {
            return Ok(());
        }
        let post = cf.nmskf.posterior();
        let info = weighted_information(&self.cfg, &post)?;
        let unreduced = self.model_instances(cf, false);
        let cons: Vec<&Instance> = unreduced.iter().collect();
        let both_starts = self.cfg.second_start.applies(false);
        if let Ok(p) = self.evaluate(cf, &post, &info, &cons, None, both_starts) {
            self.relinearise(cf, &p.x);
        }
        Ok(())
    }

    /// The constraint sets of the selected models: the base (earlier CFs), then the
    /// primitive model and the reduction in force.
    fn selected_instances(&self, cf: &Cf) -> Vec<Instance> {
        self.model_instances(cf, true)
    }

    /// The base's constraint sets, the primitive model's and, with `reduction`, the
    /// reduction's in force.
    fn model_instances(&self, cf: &Cf, reduction: bool) -> Vec<Instance> {
        let (mut all, mut merges, mut created) = self.base_overlay(cf);
        for sel in [
            cf.primitive.as_ref(),
            cf.reduction.as_ref().filter(|_| reduction),
        ]
        .into_iter()
        .flatten()
        {
            if let Some(inst) = self.reinstantiate(cf, &sel.0, &mut merges, &mut created) {
                all.push(inst);
            }
        }
        all
    }

    /// The reported covariance of the selected model at its estimate: the Laplace
    /// covariance under [`Information::reported`] (the pose equations' information
    /// corrected for the pose noise, the wrench's at
    /// [`EngineConfig::covariance_wrench_information`]), at the likelihood's power
    /// [`EngineConfig::likelihood_tempering`]: for a demonstration faster than the
    /// library's reference rate, [`EngineConfig::at_rate`] counts a second of data as
    /// at that rate in the evidence, and the reported uncertainty does not shrink with
    /// the rate either (the model errors are coherent over seconds). `None` where it
    /// fails, and the projection's own covariance is reported.
    fn reported_covariance(&self, cf: &Cf, p: &Projection) -> Option<nalgebra::DMatrix<f64>> {
        let post = cf.nmskf.posterior();
        let info = Information::reported(&post, self.cfg.covariance_wrench_information)
            .and_then(|i| i.tempered(self.cfg.likelihood_tempering))
            .ok()?;
        let kinds = kinds_of(self.lib, cf.template);
        let selected = self.selected_instances(cf);
        let refs: Vec<&dyn Constraints> = selected.iter().map(|c| c as &dyn Constraints).collect();
        laplace_covariance(
            &info,
            &CfLift::new(&kinds),
            &Normalisation::new(&kinds),
            &refs,
            &p.x,
            &self.cfg.projection,
        )
        .ok()
    }

    /// The IEKF estimate (eqs. 19–22) of the CF's NMSKF posterior under no constraint
    /// (its ECs' own parameters only), at which a candidate's second pass over an
    /// alarm's window is linearised; `None` without contacts or if it fails.
    fn unconstrained_projection(&self, cf: &Cf) -> Option<Projection> {
        let kinds = kinds_of(self.lib, cf.template);
        if kinds.is_empty() {
            return None;
        }
        let post = cf.nmskf.posterior();
        let info = weighted_information(&self.cfg, &post).ok()?;
        project(
            &info,
            &CfLift::new(&kinds),
            &Normalisation::new(&kinds),
            &[],
            &post.lin,
            &self.cfg.projection,
        )
        .ok()
    }

    /// Re-linearises each EC of the CF's NMSKF at its parameters in `x` (a projection's
    /// estimate, the ECs' parameters in order).
    fn relinearise(&self, cf: &mut Cf, x: &DVector<f64>) {
        let kinds = kinds_of(self.lib, cf.template);
        let mut o = 0;
        for (i, k) in kinds.iter().enumerate() {
            let n = k.model().n_params();
            cf.nmskf.set_linearisation(i, &x.as_slice()[o..o + n]);
            o += n;
        }
    }

    /// Feature estimates of the CF at its current projection.
    fn features(&mut self, cf: &Cf) -> Option<FeatureSet> {
        let p = cf.last.as_ref()?;
        let reported = self.reported_covariance(cf, p);
        let pcov = reported.as_ref().unwrap_or(&p.cov);
        let ids = self.ids(cf);
        let tpl = &self.lib.library.templates[cf.template];
        let mut set = FeatureSet::default();
        let mut seen = std::collections::BTreeSet::new();
        for (r, id) in ids.iter().enumerate() {
            if !seen.insert(id.clone()) {
                continue;
            }
            let o = tpl.roles[r].offset;
            let kind = self.kind_name(cf.template, r);
            let n = self.lib.library.kinds[tpl.roles[r].kind].n_params();
            let cov: Vec<Vec<f64>> = (0..n)
                .map(|i| (0..n).map(|j| pcov[(o + i, o + j)]).collect())
                .collect();
            if n == 3 && kind == "vertex" {
                let v = VertexReport {
                    id: id.clone(),
                    position: [p.x[o], p.x[o + 1], p.x[o + 2]],
                    covariance: cov,
                };
                self.model_vertices.insert(id.clone(), v.clone());
                set.object_vertices.push(v);
            } else if n == 4 {
                let f = FaceReport {
                    id: id.clone(),
                    normal: [p.x[o], p.x[o + 1], p.x[o + 2]],
                    offset: p.x[o + 3],
                    covariance: cov,
                };
                if self.lib.library.kinds[tpl.roles[r].kind].side
                    == crate::library::Side::Environment
                {
                    self.model_faces.insert(id.clone(), f.clone());
                    set.environment_faces.push(f);
                }
            }
        }
        for c in self.created(cf) {
            if !self.model_created.contains(&c) {
                self.model_created.push(c);
            }
        }
        Some(set)
    }

    fn record(&mut self, cf: &Cf) -> CfRecord {
        let tpl = &self.lib.library.templates[cf.template];
        let ids = self.ids(cf);
        let contacts = tpl
            .contacts
            .iter()
            .map(|c| ContactReport {
                ty: c.ec.name().to_string(),
                vertex: c.roles.first().map(|&r| ids[r].clone()).unwrap_or_default(),
                face: c.roles.get(1).map(|&r| ids[r].clone()).unwrap_or_default(),
            })
            .collect();
        let hypothesis = match (&cf.primitive, &cf.reduction) {
            (_, Some((_, r))) => r.clone(),
            (Some((_, p)), None) => p.clone(),
            (None, None) => {
                if tpl.contacts.is_empty() {
                    "free space".into()
                } else {
                    NO_REDUCTION.into()
                }
            }
        };
        let features = if tpl.contacts.is_empty() {
            None
        } else {
            self.features(cf)
        };
        // What the model rests on: the assumptions of every hypothesis in force.
        let mut assumptions: Vec<String> = cf
            .base
            .iter()
            .chain(cf.primitive.iter().map(|p| &p.0))
            .chain(cf.reduction.iter().map(|r| &r.0))
            .flat_map(|sel| self.hyp(sel.source).assumptions.iter().cloned())
            .collect();
        assumptions.sort();
        assumptions.dedup();
        CfRecord {
            formation: tpl.name.clone(),
            free: tpl.contacts.is_empty(),
            hypothesis,
            assumptions,
            parameters: cf.n_params,
            contacts,
            // Only the last comparison's: older entries are over fewer samples, and
            // log evidences over different data are not comparable.
            log_evidence: cf
                .evidence
                .iter()
                .filter(|(k, _)| cf.compared.contains(*k))
                .map(|(k, v)| (k.clone(), *v))
                .collect(),
            features,
        }
    }
}

/// How many samples of `samples` span `seconds`, at their median sampling interval
/// (0 when the interval is not positive or there are fewer than two samples).
fn samples_in(seconds: f64, samples: &[Sample]) -> usize {
    if seconds.is_nan() || seconds <= 0.0 {
        return 0;
    }
    match median_rate(samples) {
        Some(rate) => (seconds * rate).round().min(1e9) as usize,
        None => 0,
    }
}

/// The demonstration's sampling rate (Hz): one over its median sampling interval;
/// `None` for fewer than two samples or intervals that are not positive.
pub fn median_rate(samples: &[Sample]) -> Option<f64> {
    let mut dt: Vec<f64> = samples.windows(2).map(|w| w[1].t - w[0].t).collect();
    if dt.is_empty() {
        return None;
    }
    dt.sort_by(f64::total_cmp);
    let med = dt[dt.len() / 2];
    (med > 0.0 && med.is_finite()).then(|| 1.0 / med)
}

/// Feature ids of roles: keys mapped through the merges (transitively).
fn resolve_ids(keys: &[String], merges: &[(String, String)]) -> Vec<String> {
    keys.iter()
        .map(|k| {
            let mut id = k.clone();
            for _ in 0..=merges.len() {
                match merges.iter().find(|m| m.0 == id) {
                    Some(m) if m.1 != id => id = m.1.clone(),
                    _ => break,
                }
            }
            id
        })
        .collect()
}

fn creates_of(inst: &Instance) -> Vec<Created> {
    inst.creates
        .iter()
        .map(|c| {
            let mut parts = Vec::new();
            if let Place::Parts(ps) = &c.feature.place {
                parts = ps.iter().map(|p| p.id.clone()).collect();
            }
            Created {
                kind: c.kind.clone(),
                id: c.feature.id.clone(),
                parts,
            }
        })
        .collect()
}

/// A candidate structural change after a detection.
#[derive(Clone)]
struct Candidate {
    transition: Option<TransitionId>,
    rank: usize,
    cf: Cf,
    stat: f64,
    dof: usize,
    infos: Vec<crate::filter::nmskf::UpdateInfo>,
    /// The feature-id counters once this candidate's new features are named: every
    /// candidate names them from the same counters, and only the chosen one's
    /// names are spent (ids stay consecutive: the fourth vertex touched is `v4`).
    counters: BTreeMap<String, usize>,
    /// The same CF with its gained contact started again from a fit over the window
    /// (a retraction refused, [`restart_gain`]).
    restart: bool,
}

impl Candidate {
    /// The false alarm: `cf` itself, not yet run over the window.
    fn same_cf(cf: Cf, counters: BTreeMap<String, usize>) -> Self {
        Candidate {
            transition: None,
            rank: 0,
            cf,
            stat: 0.0,
            dof: 0,
            infos: vec![],
            counters,
            restart: false,
        }
    }

    /// The window's χ² and its degrees of freedom over the wrench rows alone
    /// (`nis − nis_pose` per sample, `n_h` less one pose equation per EC): where a
    /// gained contact shows.
    fn wrench_stat(&self) -> (f64, usize) {
        self.infos.iter().fold((0.0, 0), |(s, d), i| {
            (
                s + (i.nis - i.nis_pose).max(0.0),
                d + i.n_h.saturating_sub(i.pose_z.len()),
            )
        })
    }

    /// The standardised χ² excess of the window, `(stat − dof) / √(2 dof)`: how
    /// inconsistent the candidate is, where none is consistent.
    fn excess(&self) -> f64 {
        (self.stat - self.dof as f64) / (2.0 * self.dof.max(1) as f64).sqrt()
    }
}

fn p_value(stat: f64, dof: usize) -> f64 {
    if dof == 0 {
        return 1.0;
    }
    match ChiSquared::new(dof as f64) {
        Ok(d) => 1.0 - d.cdf(stat.max(0.0)),
        Err(_) => 0.0,
    }
}

/// The states from which the last `m` updates are undone (III-C): a few snapshots of
/// the CF and the samples tracked since the oldest. The state before any of the last
/// `m` updates is the newest snapshot before it with the plain NMSKF updates of the
/// samples in between replayed (updates are deterministic, so it is the same state to
/// the bit). A snapshot is taken at most every `m` updates, and before the first update
/// after the CF changed otherwise (a re-linearisation, a re-selection), instead of a
/// copy of the whole CF before every update.
#[derive(Clone)]
struct Undo {
    m: usize,
    /// Replay with the samples ahead ([`EngineConfig::friction_lookahead`]).
    lookahead: bool,
    /// `(sample, CF before its update)`, oldest first.
    snaps: VecDeque<(usize, Cf)>,
    /// The samples updated since the oldest snapshot, in order.
    tracked: VecDeque<usize>,
    /// The CF changed other than by an update since the newest snapshot.
    touched: bool,
}

impl Undo {
    fn new(m: usize, lookahead: bool) -> Self {
        Undo {
            m: m.max(1),
            lookahead,
            snaps: VecDeque::new(),
            tracked: VecDeque::new(),
            touched: false,
        }
    }

    fn clear(&mut self) {
        self.snaps.clear();
        self.tracked.clear();
        self.touched = false;
    }

    /// The CF changed other than by an NMSKF update.
    fn touched(&mut self) {
        self.touched = true;
    }

    /// The oldest sample whose update may have to be undone.
    fn oldest_undoable(&self) -> Option<usize> {
        let n = self.tracked.len();
        self.tracked.get(n.saturating_sub(self.m)).copied()
    }

    /// Before the update of sample `k`, with the CF as it is then.
    fn before_update(&mut self, k: usize, cf: &Cf) {
        let since = self.snaps.back().map_or(usize::MAX, |(kb, _)| {
            self.tracked.iter().filter(|&&j| j >= *kb).count()
        });
        if self.touched || since >= self.m {
            self.snaps.push_back((k, cf.clone()));
            self.touched = false;
        }
        self.tracked.push_back(k);
        // Keep the newest snapshot at or before the oldest undoable update, and the rest.
        if let Some(k0) = self.oldest_undoable() {
            while self.snaps.len() > 1 && self.snaps[1].0 <= k0 {
                self.snaps.pop_front();
            }
        }
        if let Some(&(kb, _)) = self.snaps.front() {
            while self.tracked.front().is_some_and(|&j| j < kb) {
                self.tracked.pop_front();
            }
        }
    }

    /// The CF before the oldest of the last `m` updates, and that sample (SNIS fired at
    /// sample `k`).
    fn undo(&self, k: usize, samples: &[Sample]) -> Result<(usize, Cf), EngineError> {
        let missing = EngineError::NothingToUndo { sample: k };
        let Some(k0) = self.oldest_undoable() else {
            return Err(missing);
        };
        let (kb, snap) = self
            .snaps
            .iter()
            .rev()
            .find(|(kb, _)| *kb <= k0)
            .ok_or(missing)?;
        let mut cf = snap.clone();
        for &j in self.tracked.iter().filter(|&&j| j >= *kb && j < k0) {
            update_at(&mut cf.nmskf, samples, j, self.lookahead)?;
        }
        Ok((k0, cf))
    }
}

/// The SNIS fired at sample `k` (or a decision is forced there): the CF before the
/// last `m` updates, undone (III-C), with the undone samples marked as being decided
/// and the undo history cleared for the CF the decision will choose.
fn open_decision(
    undo: &mut Undo,
    labels: &mut [Label],
    k: usize,
    samples: &[Sample],
) -> Result<Cf, EngineError> {
    let (k0, snap) = undo.undo(k, samples)?;
    for l in labels.iter_mut().take(k + 1).skip(k0) {
        if *l != Label::Transient {
            *l = Label::Cf(usize::MAX);
        }
    }
    undo.clear();
    Ok(snap)
}

/// The NMSKF update of sample `k` of the demonstration, with the samples after it for
/// the friction model's sliding directions where `lookahead` is set
/// ([`EngineConfig::friction_lookahead`], [`Nmskf::update_ahead`]).
fn update_at(
    nmskf: &mut Nmskf,
    samples: &[Sample],
    k: usize,
    lookahead: bool,
) -> Result<UpdateInfo, FilterError> {
    let ahead = if lookahead {
        let from = (k + 1).min(samples.len());
        &samples[from..(from + FRICTION_AHEAD).min(samples.len())]
    } else {
        &[]
    };
    nmskf.update_ahead(&samples[k], ahead)
}

/// Run the pipeline over a demonstration.
pub fn run(
    lib: &CompiledLibrary,
    cfg: &EngineConfig,
    samples: &[Sample],
    progress: &mut dyn FnMut(usize),
) -> Result<RunOutput, EngineError> {
    if samples.is_empty() {
        return Err(EngineError::Empty);
    }
    check_layout(lib)?;
    let rate_hz = median_rate(samples);
    let cfg = &match rate_hz {
        Some(rate) => cfg.at_rate(rate),
        None => *cfg,
    };
    let decision_window = cfg
        .decision_window
        .max(samples_in(cfg.decision_seconds, samples));
    let free = lib
        .library
        .free
        .ok_or_else(|| EngineError::NoFreeTemplate {
            library: lib.library.name.clone(),
        })?;
    let mut eng = Engine {
        lib,
        cfg: *cfg,
        counters: BTreeMap::new(),
        decisions: Vec::new(),
        model_vertices: BTreeMap::new(),
        model_faces: BTreeMap::new(),
        model_created: Vec::new(),
        closing: false,
    };
    let noise = cfg.filter_noise();
    let mut ncfg = NmskfConfig::new(noise);
    ncfg.friction = cfg.friction;
    ncfg.second_order = cfg.second_order;
    ncfg.sign_update = cfg.sign_update;
    ncfg.friction_at_rest = cfg.friction_at_rest;
    ncfg.friction_load_cap = cfg.friction_load_cap;
    ncfg.sliding_pose_noise = Some(cfg.sensor_noise.pose);
    ncfg.track_pose_information = cfg.wrench_information < 1.0;
    ncfg.project_pose = cfg.project_pose;
    ncfg.pose_row_window = cfg.pose_row_window;
    let mut cf = Cf::new(free, Nmskf::new(ncfg)?);
    let m = cfg.snis_window.max(1);
    let mut snis = Snis::new(m, cfg.snis_alpha);
    let mut transient =
        TransientDetector::new(cfg.transient_window, &noise.wrench, cfg.transient_boundary).ok_or(
            FilterError::NotPositiveDefinite {
                what: "wrench noise covariance",
                dim: 6,
            },
        )?;
    let mut records: Vec<CfRecord> = Vec::new();
    let mut labels: Vec<Label> = Vec::with_capacity(samples.len());
    let mut trace: Vec<TraceRow> = Vec::with_capacity(samples.len());
    let mut decomposition: Vec<DecompositionRow> = Vec::with_capacity(samples.len());
    // The CF before each of the last m updates, to undo them.
    let mut undo = Undo::new(m, cfg.friction_lookahead);
    let mut deciding: Option<(usize, Cf, Vec<usize>)> = None;
    let mut after_transient = false;
    // A decision forced after a transient: the CF, SNIS and undo history as they were,
    // to go on from if it finds the same CF.
    let mut forced: Option<(Cf, Snis, Undo)> = None;
    // A decision opened to retract a redundant gain (the gained EC's index).
    let mut retracting: Option<usize> = None;
    let mut since_eval = 0usize;
    // Tracking updates since the current contact set began.
    let mut age = 0usize;
    let cf_index = |records: &Vec<CfRecord>| records.len();

    for (k, s) in samples.iter().enumerate() {
        progress(k);
        let tv = transient.push(&s.wrench);
        let t_row = |nis: f64, sv: Option<crate::filter::consistency::SnisValue>| TraceRow {
            t: s.t,
            nis,
            snis: sv.map_or(f64::NAN, |v| v.snis),
            snis_boundary: sv.map_or(f64::NAN, |v| v.boundary),
            transient: tv.statistic,
            transient_boundary: tv.boundary,
        };
        if tv.transient {
            after_transient = true;
            labels.push(Label::Transient);
            trace.push(t_row(f64::NAN, None));
            decomposition.push(DecompositionRow::empty(s.t));
            continue;
        }
        if let Some((det, snap, buf)) = deciding.as_mut() {
            buf.push(k);
            labels.push(Label::Cf(usize::MAX));
            trace.push(t_row(f64::NAN, None));
            decomposition.push(DecompositionRow::empty(s.t));
            if buf.len() < decision_window {
                continue;
            }
            let (det, snap, buf) = (*det, snap.clone(), buf.clone());
            deciding = None;
            after_transient = false;
            let was_forced = forced.take();
            let (chosen, kind_text) = decide(
                &mut eng,
                &snap,
                &buf,
                samples,
                det,
                age,
                match (was_forced.is_some(), retracting.take()) {
                    (true, _) => Opened::AfterTransient,
                    (false, Some(i)) => Opened::Retraction(i),
                    (false, None) => Opened::Alarm,
                },
            )?;
            let same = chosen.transition.is_none();
            let restart = chosen.restart;
            if let (true, false, Some((c0, s0, u0))) = (same, restart, was_forced) {
                // Nothing gained: go on as if no decision had been taken, the window
                // tracked with the CF as it was.
                cf = c0;
                snis = s0;
                undo = u0;
                let idx = cf_index(&records);
                for l in labels.iter_mut() {
                    if *l == Label::Cf(usize::MAX) {
                        *l = Label::Cf(idx);
                    }
                }
                for (j, &ks) in buf.iter().enumerate() {
                    undo.before_update(ks, &cf);
                    let info = update_at(&mut cf.nmskf, samples, ks, cfg.friction_lookahead)?;
                    let sv = snis.push(info.nis, info.n_h);
                    labels[ks] = Label::Cf(idx);
                    trace[ks].nis = info.nis;
                    trace[ks].snis = sv.snis;
                    trace[ks].snis_boundary = sv.boundary;
                    decomposition[ks] = DecompositionRow::from_update(samples[ks].t, idx, &info);
                    since_eval += 1;
                    age += 1;
                    if sv.fired {
                        let snap = open_decision(&mut undo, &mut labels, ks, samples)?;
                        for &kr in &buf[j + 1..] {
                            labels[kr] = Label::Cf(usize::MAX);
                        }
                        deciding = Some((ks, snap, buf[j + 1..].to_vec()));
                        break;
                    }
                }
                continue;
            }
            // Close the old CF's record at its restored state (a false alarm keeps it).
            let mut old = snap.clone();
            if !same {
                eng.close_models(&mut old, det)?;
            }
            let rec = eng.record(&old);
            if restart {
                eng.decisions.push(DecisionReport {
                    sample: det,
                    what: "restart".into(),
                    detail: kind_text,
                });
            } else if same {
                eng.decisions.push(DecisionReport {
                    sample: det,
                    what: "false-alarm".into(),
                    detail: format!("{}: same CF", rec.formation),
                });
            } else {
                eng.decisions.push(DecisionReport {
                    sample: det,
                    what: "transition".into(),
                    detail: kind_text,
                });
            }
            let old_idx = cf_index(&records);
            records.push(rec);
            let new_idx = if same {
                // Same CF: keep one record for it (replace on close).
                records.pop();
                old_idx
            } else {
                cf_index(&records)
            };
            // Relabel the buffered samples and fill their traces.
            for (j, &ks) in buf.iter().enumerate() {
                labels[ks] = Label::Cf(new_idx);
                if let Some(info) = chosen.infos.get(j) {
                    trace[ks].nis = info.nis;
                    decomposition[ks] = DecompositionRow::from_update(samples[ks].t, new_idx, info);
                }
            }
            for l in labels.iter_mut() {
                if *l == Label::Cf(usize::MAX) {
                    *l = Label::Cf(new_idx);
                }
            }
            cf = chosen.cf;
            if same && !restart {
                cf.evidence = old.evidence.clone();
                cf.compared = old.compared.clone();
            } else {
                age = buf.len();
            }
            snis.reset();
            undo.clear();
            if same && !restart {
                // A false alarm keeps the CF and its clocks: restarting the periodic
                // re-comparison here would keep a wrong model that raises an alarm
                // every few dozen samples from ever being re-compared (IV-C step 5).
                since_eval += buf.len();
                age += buf.len();
            } else {
                since_eval = 0;
            }
            continue;
        }
        // Tracking.
        undo.before_update(k, &cf);
        let info = update_at(&mut cf.nmskf, samples, k, cfg.friction_lookahead)?;
        let sv = snis.push(info.nis, info.n_h);
        labels.push(Label::Cf(cf_index(&records)));
        trace.push(t_row(info.nis, Some(sv)));
        decomposition.push(DecompositionRow::from_update(
            s.t,
            cf_index(&records),
            &info,
        ));
        let force = after_transient
            && cf.nmskf.n_contacts() > 0
            && !sv.fired
            && undo.oldest_undoable().is_some()
            && match cfg.decide_after_transient {
                TransientDecision::Never => false,
                TransientDecision::Always => true,
                TransientDecision::AtRest => contacts_at_rest(
                    &cf.nmskf,
                    samples,
                    k,
                    samples_in(REST_SECONDS, samples).max(2),
                    &cfg.sensor_noise,
                ),
            };
        after_transient = false;
        if force {
            forced = Some((cf.clone(), snis.clone(), undo.clone()));
        }
        if sv.fired || force {
            let snap = open_decision(&mut undo, &mut labels, k, samples)?;
            deciding = Some((k, snap, Vec::new()));
            continue;
        }
        since_eval += 1;
        age += 1;
        // Re-linearise at the selected model's projection on the NMSKF's schedule
        // (often while the new contacts' estimates still move); re-select after
        // `reevaluate_every` samples, or a `reevaluate_growth` share of the CF's age
        // when that is longer: the evidence of an old CF moves slowly.
        let interval = cfg
            .reevaluate_every
            .max((cfg.reevaluate_growth * age as f64) as usize);
        if relinearise_due_dense(age, cfg.dense_relinearisation) && since_eval < interval {
            eng.refresh(&mut cf)?;
            undo.touched();
        }
        if cf.nmskf.n_contacts() > 0 && since_eval >= interval {
            since_eval = 0;
            eng.select_models(&mut cf, k, true)?;
            undo.touched();
            // A gain the data no longer support as a contact of its own.
            if cfg.retract_redundant_gains && undo.oldest_undoable().is_some() {
                retracting = redundant_gain(
                    eng.lib,
                    &cf,
                    &s.pose,
                    &cfg.filter_noise(),
                    cfg.min_gain_novelty,
                );
                if retracting.is_some() {
                    let snap = open_decision(&mut undo, &mut labels, k, samples)?;
                    deciding = Some((k, snap, Vec::new()));
                }
            }
        }
    }
    progress(samples.len());
    // Close the last CF (or a pending decision: the window ran out).
    if let Some((det, snap, buf)) = deciding.take() {
        let mut c = snap;
        let idx = cf_index(&records);
        for &ks in &buf {
            let info = update_at(&mut c.nmskf, samples, ks, cfg.friction_lookahead)?;
            trace[ks].nis = info.nis;
            decomposition[ks] = DecompositionRow::from_update(samples[ks].t, idx, &info);
        }
        eng.close_models(&mut c, det)?;
        for l in labels.iter_mut() {
            if *l == Label::Cf(usize::MAX) {
                *l = Label::Cf(idx);
            }
        }
        let rec = eng.record(&c);
        records.push(rec);
    } else {
        eng.close_models(&mut cf, samples.len() - 1)?;
        let rec = eng.record(&cf);
        records.push(rec);
    }
    let segments = build_segments(&labels, &records);
    // Decomposition rows name their segment index in the output.
    let mut seg_of = vec![0usize; samples.len()];
    for (i, sg) in segments.iter().enumerate() {
        for v in seg_of.iter_mut().take(sg.end + 1).skip(sg.start) {
            *v = i;
        }
    }
    for (k, row) in decomposition.iter_mut().enumerate() {
        row.segment = seg_of[k];
    }
    let object_edges = eng
        .model_created
        .iter()
        .filter(|c| c.parts.len() == 2)
        .filter_map(|c| {
            let a = eng.model_vertices.get(&c.parts[0])?;
            let b = eng.model_vertices.get(&c.parts[1])?;
            let d = Vector3::from(b.position) - Vector3::from(a.position);
            let d = if d.norm() > 0.0 { d.normalize() } else { d };
            Some(EdgeReport {
                id: c.id.clone(),
                vertices: [c.parts[0].clone(), c.parts[1].clone()],
                direction: [d[0], d[1], d[2]],
            })
        })
        .collect();
    let object_faces = eng
        .model_created
        .iter()
        .filter(|c| c.parts.len() >= 3)
        .map(|c| {
            let pts: Vec<Vector3<f64>> = c
                .parts
                .iter()
                .filter_map(|p| eng.model_vertices.get(p).map(|v| Vector3::from(v.position)))
                .collect();
            let (normal, offset) = if pts.len() >= 3 {
                let n = (pts[1] - pts[0]).cross(&(pts[2] - pts[0]));
                if n.norm() > 0.0 {
                    let n = n.normalize();
                    (n, n.dot(&pts[0]))
                } else {
                    (Vector3::zeros(), 0.0)
                }
            } else {
                (Vector3::zeros(), 0.0)
            };
            ObjectFaceReport {
                id: c.id.clone(),
                vertices: c.parts.clone(),
                normal: [normal[0], normal[1], normal[2]],
                offset,
            }
        })
        .collect();
    let model = ModelReport {
        library: lib.library.name.clone(),
        samples: samples.len(),
        segments,
        environment_faces: eng.model_faces.values().cloned().collect(),
        object_vertices: eng.model_vertices.values().cloned().collect(),
        object_edges,
        object_faces,
        decisions: eng.decisions,
    };
    Ok(RunOutput {
        model,
        decomposition,
        trace,
        rate_hz,
        settings: *cfg,
    })
}

fn build_segments(labels: &[Label], records: &[CfRecord]) -> Vec<SegmentReport> {
    let mut out: Vec<SegmentReport> = Vec::new();
    let mut start = 0;
    for k in 1..=labels.len() {
        if k < labels.len() && labels[k] == labels[start] {
            continue;
        }
        let seg = match labels[start] {
            Label::Transient => SegmentReport {
                start,
                end: k - 1,
                kind: SegmentKind::Transient,
                formation: "transient".into(),
                hypothesis: String::new(),
                assumptions: vec![],
                parameters: 0,
                contacts: vec![],
                log_evidence: BTreeMap::new(),
                features: None,
            },
            Label::Cf(i) => {
                let r = records.get(i).or(records.last());
                match r {
                    Some(r) => SegmentReport {
                        start,
                        end: k - 1,
                        kind: if r.free {
                            SegmentKind::Free
                        } else {
                            SegmentKind::Contact
                        },
                        formation: r.formation.clone(),
                        hypothesis: r.hypothesis.clone(),
                        assumptions: r.assumptions.clone(),
                        parameters: r.parameters,
                        contacts: r.contacts.clone(),
                        log_evidence: r.log_evidence.clone(),
                        features: r.features.clone(),
                    },
                    None => continue,
                }
            }
        };
        // Merge with the previous segment when it is the same CF record.
        if let Some(last) = out.last_mut() {
            if last.kind == seg.kind
                && last.formation == seg.formation
                && last.end + 1 == seg.start
                && labels[last.start] == labels[start]
            {
                last.end = seg.end;
                start = k;
                continue;
            }
        }
        out.push(seg);
        start = k;
    }
    out
}

/// Steps 3–4: compare the transitions the graph allows from the snapshot's template
/// over the buffered samples, then the primitive models after the chosen one.
fn decide(
    eng: &mut Engine,
    snap: &Cf,
    buf: &[usize],
    samples: &[Sample],
    det: usize,
    age: usize,
    opened: Opened,
) -> Result<(Candidate, String), EngineError> {
    let gains_only = opened == Opened::AfterTransient;
    let retract = match opened {
        Opened::Retraction(i) => Some(i),
        _ => None,
    };
    let lib = eng.lib;
    let from = snap.template;
    let mut cands: Vec<Candidate> = Vec::new();
    let counters = eng.counters.clone();
    // False alarm: the same CF.
    cands.push(Candidate::same_cf(snap.clone(), counters.clone()));
    // Each candidate's CF, built in parallel, each from the same counters (an engine
    // of its own; afterwards the engine's counters are the last one's, as if they had
    // been built in turn).
    let tids: Vec<TransitionId> = lib
        .transitions_from(from)
        .into_iter()
        .filter(|&tid| {
            let tr = &lib.transitions[tid].transition;
            !(tr.kind == TransitionKind::FalseAlarm
                || tr.to == from && tr.kind != TransitionKind::Gain
                || gains_only && tr.kind != TransitionKind::Gain
                || retract.is_some()
                    && (tr.kind != TransitionKind::Loss || tr.lost_contact != retract))
        })
        .collect();
    /// A candidate's transition, its CF and the counters after naming its features.
    type Built = (
        TransitionId,
        Result<Option<Cf>, EngineError>,
        BTreeMap<String, usize>,
    );
    let built: Vec<Built> = {
        use rayon::prelude::*;
        let base: &Engine = eng;
        tids.par_iter()
            .map(|&tid| {
                let mut e = base.clone();
                e.counters = counters.clone();
                let cf = transform(&mut e, snap, tid, buf, samples, None);
                (tid, cf, e.counters)
            })
            .collect()
    };
    for (tid, cf, after) in built {
        eng.counters = after;
        let Some(cf) = cf? else {
            continue;
        };
        let rank = match lib.transitions[tid].transition.kind {
            TransitionKind::Loss => 1,
            _ => 2,
        };
        cands.push(Candidate {
            transition: Some(tid),
            rank,
            cf,
            stat: 0.0,
            dof: 0,
            infos: vec![],
            counters: eng.counters.clone(),
            restart: false,
        });
    }
    let lookahead = eng.cfg.friction_lookahead;
    let run_buffer = |c: &mut Candidate| run_window(c, buf, samples, lookahead);
    // The same CF is judged on its contacts, not on its reduction: its NMSKF is
    // linearised at the selected (reduced) model's estimate, and a wrong early
    // reduction (decided on a window that could not tell them apart, e.g. an edge
    // along the wrong gripper axis) makes the wrench equation inconsistent there,
    // which a gained contact then absorbs. The window also runs linearised at the
    // unreduced model's estimate, and the same CF is the more consistent of the two
    // (where the reduction is right, its estimate is the better point: it pins what
    // the data leave loose, which matters with a noisy sensor); a false alarm then
    // continues from that run. `EngineConfig::false_alarm_unreduced`.
    let alternative = eng.cfg.false_alarm_unreduced;
    if alternative {
        let mut unreduced = Candidate::same_cf(snap.clone(), counters.clone());
        eng.relinearise_unreduced(&mut unreduced.cf)?;
        cands.push(unreduced);
    }
    {
        use rayon::prelude::*;
        cands.par_iter_mut().for_each(run_buffer);
    }
    if alternative {
        if let Some(unreduced) = cands.pop() {
            if unreduced.stat < cands[0].stat {
                cands[0] = unreduced;
            }
        }
    }
    // The same CF gets the gains' second pass too (below) where its first pass is
    // inconsistent: from the snapshot, every linearisation point at the IEKF estimate
    // of the first pass' posterior, the run that is more consistent kept. Early in a
    // CF the linearisation point is the fit of the decision window; when the motion
    // that excites the new vertex begins, its estimate moves by centimetres before the
    // next scheduled re-linearisation, and a contact gained over the window absorbed
    // the misfit that the gain's own second pass then fitted away (cube seed 137: a
    // second floor contact 30 samples into CF1). `EngineConfig::same_cf_second_pass_age`.
    if age <= eng.cfg.same_cf_second_pass_age
        && cands[0].stat.is_finite()
        && p_value(cands[0].stat, cands[0].dof) <= eng.cfg.snis_alpha
    {
        if let Some(pr) = eng.unconstrained_projection(&cands[0].cf) {
            let mut c2 = Candidate::same_cf(snap.clone(), counters.clone());
            eng.relinearise(&mut c2.cf, &pr.x);
            run_buffer(&mut c2);
            if c2.stat < cands[0].stat {
                cands[0] = c2;
            }
        }
    }
    // Gains: a second pass over the window from the snapshot, with the new contact's
    // prior mean and every linearisation point at the first pass' IEKF estimate, so
    // that the wrench equation's early linearisation does not depend on the rough
    // initial fit.
    for c in cands.iter_mut() {
        second_pass(eng, snap, c, buf, samples)?;
    }
    // The unilateral constraint (eqs. 5–7) is not applied here: along an edge or a
    // face the decomposition of the wrench over the ECs is not observable (any two
    // points of the edge span the same wrenches), so a negative φ̂ of one EC does not
    // make the CF inconsistent. It is enforced on the new contact's initial fit.
    // A gained contact must carry load: a new EC whose mean wrench coordinate over
    // the window is below a tenth of the measured force is an artefact (friction, a
    // rank-deficient fit), not a contact.
    let mean_f: f64 = buf
        .iter()
        .map(|&ks| samples[ks].wrench.fixed_rows::<3>(0).norm())
        .sum::<f64>()
        / buf.len().max(1) as f64;
    for c in cands.iter_mut() {
        refuse_unloaded_gain(eng, c, buf, samples, mean_f);
    }
    // Conversely, a contact that still carries load is not lost: in the same-CF run
    // over the window, the EC that a loss removes must not push clearly (mean φ̂ above
    // a tenth of the measured force and three of its standard deviations). Where its
    // share is not observable (σ_φ large) the test does not decide.
    let same_infos = cands[0].infos.clone();
    if retract.is_some() {
        // The gained EC adds no wrench direction: the same CF is not a CF of its own,
        // and the EC's load and pose equation (a parallel copy of a face in contact
        // carries load and stays on its plane) do not tell against its loss.
        cands[0].stat = f64::INFINITY;
    } else if !same_infos.is_empty() {
        for c in cands.iter_mut() {
            let Some(t) = c.transition else { continue };
            let tr = &lib.transitions[t].transition;
            if tr.kind != TransitionKind::Loss {
                continue;
            }
            let lost = tr.lost_contact.unwrap_or(0);
            let n = same_infos.len() as f64;
            let phi = same_infos
                .iter()
                .map(|i| i.phi.get(lost).copied().unwrap_or(0.0))
                .sum::<f64>()
                / n;
            let std = same_infos
                .iter()
                .map(|i| i.phi_std.get(lost).copied().unwrap_or(f64::INFINITY))
                .sum::<f64>()
                / n;
            if phi > (0.1 * mean_f).max(eng.cfg.min_contact_force) && phi > 3.0 * std {
                c.stat = f64::INFINITY;
            }
            // A lost contact shows in its own pose equation (its vertex leaves the
            // face): where that equation stays consistent over the window in the
            // same-CF run, the vertex is still on its face, and the inconsistency lies
            // elsewhere (a wrong model, whose decomposition may leave this contact
            // unloaded).
            let z2: f64 = same_infos
                .iter()
                .filter_map(|i| i.pose_z.get(lost))
                .map(|z| z * z)
                .sum();
            let nz = same_infos.iter().filter(|i| i.pose_z.len() > lost).count();
            if nz > 0 && p_value(z2, nz) > eng.cfg.snis_alpha {
                c.stat = f64::INFINITY;
            }
        }
    }
    let alpha = eng.cfg.snis_alpha;
    let on_wrench = gains_only && eng.cfg.forced_wrench_test;
    let consistent: Vec<usize> = (0..cands.len())
        .filter(|&i| {
            let c = &cands[i];
            if !c.stat.is_finite() {
                return false;
            }
            let (stat, dof) = if on_wrench && c.transition.is_none() {
                c.wrench_stat()
            } else {
                (c.stat, c.dof)
            };
            p_value(stat, dof) > alpha
        })
        .collect();
    // Where the CF without the gained contact does not explain the window, the
    // contact is there and only its estimate is wrong: a true contact whose face the
    // NMSKF has turned parallel to another (in a flat slide a plane at the vertex's
    // own height fits every pose) still carries a force the others cannot. It is then
    // started again from a fit over the window (`restart_gain`), where that explains
    // the window and its estimate is not again a parallel copy; otherwise the
    // retraction stands, and the contact is gained anew when the data show it.
    if let (Some(_), true, true) = (
        retract,
        consistent.is_empty(),
        eng.cfg.restart_refused_retractions,
    ) {
        let loss = cands.iter().find_map(|c| c.transition);
        let n_dec = eng.decisions.len();
        let restarted = match loss {
            Some(l) => restart_gain(eng, snap, l, buf, samples, mean_f)?,
            None => None,
        };
        if let Some(mut c) = restarted.filter(|c| p_value(c.stat, c.dof) > alpha) {
            let kept = eng.counters.clone();
            eng.counters = c.counters.clone();
            eng.select_models(&mut c.cf, det, false)?;
            let (merges, _) = eng.overlay(&c.cf, Level::Reduction);
            let pose = buf.last().map(|&ks| samples[ks].pose);
            let noise = eng.cfg.filter_noise();
            let novelty = eng.cfg.min_gain_novelty;
            let copy = pose.and_then(|p| redundant_gain(lib, &c.cf, &p, &noise, novelty));
            // And in the selected model the contact is one of its own: its wrench column
            // adds a direction (a restart at an existing vertex, on a copy of that
            // vertex's face, is the contact counted twice).
            let own = match (&c.cf.last, pose) {
                (Some(pr), Some(p)) => {
                    wrench_novelty(&kinds_of(lib, c.cf.template), pr.x.as_slice(), &p, &noise)
                        >= novelty
                }
                _ => false,
            };
            if !eng.duplicates_ec(&c.cf, &merges) && own && copy.is_none() {
                c.transition = None;
                let name = &lib.library.templates[snap.template].name;
                return Ok((
                    c,
                    format!(
                        "{name}: the gained contact restarted, its estimate had turned \
                         parallel to a face in contact"
                    ),
                ));
            }
            eng.counters = kept;
            eng.decisions.truncate(n_dec);
        }
    }
    let pick = if consistent.is_empty() {
        // None is consistent: the least inconsistent (standardised χ² excess).
        (0..cands.len())
            .min_by(|&a, &b| {
                cands[a]
                    .excess()
                    .partial_cmp(&cands[b].excess())
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
            .unwrap_or(0)
    } else {
        // Fewest contacts changed, then the most consistent.
        *consistent
            .iter()
            .min_by(|&&a, &&b| {
                (cands[a].rank, -p_value(cands[a].stat, cands[a].dof))
                    .partial_cmp(&(cands[b].rank, -p_value(cands[b].stat, cands[b].dof)))
                    .unwrap_or(std::cmp::Ordering::Equal)
            })
            .unwrap_or(&0)
    };
    // A loss is picked because the same CF is inconsistent, or nothing is consistent;
    // but the CF's model may be what is wrong (IV-C step 5: an early choice that the
    // evidence no longer prefers, e.g. a new contact at an existing vertex), not its
    // contacts. Re-select the same CF's models on the snapshot, and where that changes
    // them and the window is consistent under them (or, where nothing is, less
    // inconsistent than the best candidate), it is a false alarm with a switch.
    let mut pick = pick;
    let loss_picked = cands[pick]
        .transition
        .is_some_and(|t| lib.transitions[t].transition.kind == TransitionKind::Loss);
    if !consistent.contains(&0)
        && (loss_picked || consistent.is_empty())
        && snap.decided
        && retract.is_none()
    {
        let n_dec = eng.decisions.len();
        eng.counters = counters.clone();
        let mut cf = snap.clone();
        let mut adopted = false;
        if eng.select_models(&mut cf, det, false).is_ok() && cf.models() != snap.models() {
            let mut c = Candidate::same_cf(cf, counters.clone());
            run_buffer(&mut c);
            // Consistent: the fewest contacts changed. Where nothing is consistent, the
            // least inconsistent.
            let better = if consistent.is_empty() {
                c.excess() < cands[pick].excess()
            } else {
                p_value(c.stat, c.dof) > alpha
            };
            if c.stat.is_finite() && better {
                cands[0] = c;
                pick = 0;
                adopted = true;
            }
        }
        if !adopted {
            eng.decisions.truncate(n_dec);
        }
    }
    let false_alarm = cands[0].clone();
    let mut chosen = cands.swap_remove(pick);
    eng.counters = chosen.counters.clone();
    if chosen.transition.is_some() {
        eng.select_models(&mut chosen.cf, det, false)?;
        // A gain whose most plausible model makes the new EC a copy of an existing one
        // (same vertex on the same face after the merges) adds no contact: it is a
        // false alarm.
        let gain = chosen
            .transition
            .is_some_and(|t| lib.transitions[t].transition.kind == TransitionKind::Gain);
        if gain {
            let (merges, _) = eng.overlay(&chosen.cf, Level::Reduction);
            if eng.duplicates_ec(&chosen.cf, &merges) || chosen.cf.last.is_none() {
                chosen = false_alarm;
                eng.counters = chosen.counters.clone();
            }
        }
    }
    let text = match chosen.transition {
        None => "same CF".to_string(),
        Some(tid) => {
            let tr = &lib.transitions[tid].transition;
            format!(
                "{} → {} ({})",
                lib.library.templates[tr.from].name,
                lib.library.templates[tr.to].name,
                match tr.kind {
                    TransitionKind::Gain => "contact gain",
                    TransitionKind::Loss if retract.is_some() => {
                        "contact loss: the gain is retracted, its contact adds no wrench direction"
                    }
                    TransitionKind::Loss => "contact loss",
                    TransitionKind::FalseAlarm => "false alarm",
                }
            )
        }
    };
    Ok((chosen, text))
}

/// Run a candidate's NMSKF over the decision window, summing its NIS (eq. 23's terms)
/// and their degrees of freedom; a numerical failure makes it inconsistent.
fn run_window(c: &mut Candidate, buf: &[usize], samples: &[Sample], lookahead: bool) {
    for &ks in buf {
        match update_at(&mut c.cf.nmskf, samples, ks, lookahead) {
            Ok(info) => {
                c.stat += info.nis;
                c.dof += info.n_h;
                c.infos.push(info);
            }
            Err(_) => {
                c.stat = f64::INFINITY;
                break;
            }
        }
    }
}

/// A gain's second pass over the window from `base` (the CF the gain starts from),
/// with the new contact's prior mean and every linearisation point at the first
/// pass' IEKF estimate, so that the wrench equation's early linearisation does not
/// depend on the rough initial fit. It replaces the first pass where it runs through.
fn second_pass(
    eng: &mut Engine,
    base: &Cf,
    c: &mut Candidate,
    buf: &[usize],
    samples: &[Sample],
) -> Result<(), EngineError> {
    let lib = eng.lib;
    let Some(tid) = c.transition else {
        return Ok(());
    };
    if lib.transitions[tid].transition.kind != TransitionKind::Gain || !c.stat.is_finite() {
        return Ok(());
    }
    let Some(pr) = eng.unconstrained_projection(&c.cf) else {
        return Ok(());
    };
    let np_new = kinds_of(lib, c.cf.template)
        .last()
        .map(|k| k.model().n_params())
        .unwrap_or(0);
    let x_new = pr.x.rows(pr.x.len() - np_new, np_new).into_owned();
    let keys = c.cf.keys.clone();
    let Some(mut cf2) = transform(eng, base, tid, buf, samples, Some(&x_new))? else {
        return Ok(());
    };
    cf2.keys = keys;
    eng.relinearise(&mut cf2, &pr.x);
    let mut c2 = Candidate {
        transition: c.transition,
        rank: c.rank,
        cf: cf2,
        stat: 0.0,
        dof: 0,
        infos: vec![],
        counters: c.counters.clone(),
        restart: c.restart,
    };
    run_window(&mut c2, buf, samples, eng.cfg.friction_lookahead);
    if c2.stat.is_finite() {
        *c = c2;
    }
    Ok(())
}

/// A gained contact must carry load: a new EC whose mean wrench coordinate over the
/// window is below a tenth of the mean measured force `mean_f` is an artefact
/// (friction, a rank-deficient fit), not a contact; and it must add a wrench
/// direction the others do not span (a fourth point of a face on a face is the same
/// CF, its load split arbitrary). Either failing makes the candidate inconsistent.
fn refuse_unloaded_gain(
    eng: &Engine,
    c: &mut Candidate,
    buf: &[usize],
    samples: &[Sample],
    mean_f: f64,
) {
    let Some(t) = c.transition else { return };
    if eng.lib.transitions[t].transition.kind != TransitionKind::Gain || c.infos.is_empty() {
        return;
    }
    let k = c.cf.nmskf.n_contacts();
    let mean_new: f64 = c
        .infos
        .iter()
        .map(|i| i.phi.get(k - 1).copied().unwrap_or(0.0))
        .sum::<f64>()
        / c.infos.len() as f64;
    let pose = buf.last().map(|&ks| samples[ks].pose);
    let novelty = pose.map_or(1.0, |p| {
        new_wrench_direction(&c.cf.nmskf, &p, &eng.cfg.filter_noise())
    });
    if novelty < eng.cfg.min_gain_novelty
        || mean_new < (0.1 * mean_f).max(eng.cfg.min_contact_force)
    {
        c.stat = f64::INFINITY;
    }
}

/// A retraction refused: the CF without the gained contact (`loss`) does not explain
/// the window, so the contact is there, and only its estimate is wrong (a face turned
/// parallel to another face in contact, where a flat slide cannot tell them apart).
/// The contact is started again as at a gain from the CF without it (a fresh fit over
/// the window, on a known face where the fit allows), each gain back to the same
/// formation run over the window with its second pass; the most consistent one that
/// carries load, as the same CF marked [`Candidate::restart`].
fn restart_gain(
    eng: &mut Engine,
    snap: &Cf,
    loss: TransitionId,
    buf: &[usize],
    samples: &[Sample],
    mean_f: f64,
) -> Result<Option<Candidate>, EngineError> {
    let lib = eng.lib;
    let counters = eng.counters.clone();
    let Some(lost) = transform(eng, snap, loss, buf, samples, None)? else {
        return Ok(None);
    };
    let mut best: Option<Candidate> = None;
    for tid in lib.transitions_from(lost.template) {
        let tr = &lib.transitions[tid].transition;
        if tr.kind != TransitionKind::Gain || tr.to != snap.template {
            continue;
        }
        eng.counters = counters.clone();
        let Some(cf) = transform(eng, &lost, tid, buf, samples, None)? else {
            continue;
        };
        let mut c = Candidate {
            transition: Some(tid),
            rank: 0,
            cf,
            stat: 0.0,
            dof: 0,
            infos: vec![],
            counters: eng.counters.clone(),
            restart: true,
        };
        run_window(&mut c, buf, samples, eng.cfg.friction_lookahead);
        second_pass(eng, &lost, &mut c, buf, samples)?;
        refuse_unloaded_gain(eng, &mut c, buf, samples, mean_f);
        if c.stat.is_finite() && best.as_ref().is_none_or(|b| c.excess() < b.excess()) {
            best = Some(c);
        }
    }
    eng.counters = counters;
    Ok(best)
}

/// Apply a transition to the snapshot CF: remap roles and hypotheses, add or remove
/// the NMSKF block.
fn transform(
    eng: &mut Engine,
    snap: &Cf,
    tid: TransitionId,
    buf: &[usize],
    samples: &[Sample],
    prior_mean: Option<&DVector<f64>>,
) -> Result<Option<Cf>, EngineError> {
    let lib = eng.lib;
    let tr = &lib.transitions[tid].transition;
    let from_t = &lib.library.templates[tr.from];
    let to_t = &lib.library.templates[tr.to];
    // Block order must be preserved (the new contact last, the others in order).
    let mut prev = None;
    for m in tr.contact_map.iter().flatten() {
        if prev.is_some_and(|p| *m <= p) {
            return Ok(None);
        }
        prev = Some(*m);
    }
    if let Some(nc) = tr.new_contact {
        if nc + 1 != to_t.contacts.len() {
            return Ok(None);
        }
    }
    let (mut merges, _) = eng.overlay(snap, Level::Reduction);
    let mut role_map: Vec<Option<usize>> = vec![None; from_t.roles.len()];
    for (ci, c) in from_t.contacts.iter().enumerate() {
        if let Some(Some(nci)) = tr.contact_map.get(ci) {
            for (q, &r) in c.roles.iter().enumerate() {
                role_map[r] = to_t.contacts[*nci].roles.get(q).copied();
            }
        }
    }
    let mut keys: Vec<String> = vec![String::new(); to_t.roles.len()];
    for (r, m) in role_map.iter().enumerate() {
        if let Some(nr) = m {
            keys[*nr] = snap.keys[r].clone();
        }
    }
    let mut selected: Vec<Selected> = snap.base.clone();
    if let Some(p) = &snap.primitive {
        selected.push(p.0.clone());
    }
    if let Some(r) = &snap.reduction {
        selected.push(r.0.clone());
    }
    let base: Vec<Selected> = selected
        .into_iter()
        .filter_map(|s| {
            let roles: Option<Vec<usize>> = s
                .roles
                .iter()
                .map(|&r| role_map.get(r).copied().flatten())
                .collect();
            roles.map(|roles| Selected { roles, ..s })
        })
        .collect();
    let mut created = eng.created(snap);
    created.retain(|c| c.parts.iter().all(|p| keys.contains(p)));
    merges.retain(|m| keys.contains(&m.0) && keys.contains(&m.1));
    let mut nmskf = snap.nmskf.clone();
    match tr.kind {
        TransitionKind::Gain => {
            let nc = tr.new_contact.unwrap_or(to_t.contacts.len() - 1);
            let contact = &to_t.contacts[nc];
            for &r in &contact.roles {
                let kind = lib.library.kinds[to_t.roles[r].kind].def.name.clone();
                keys[r] = match prior_mean {
                    // A second pass keeps the ids of the first.
                    Some(_) => format!("{kind}#{r}"),
                    None => eng.fresh_id(&kind),
                };
            }
            let prior = match prior_mean {
                Some(x) => (x.clone(), default_prior_cov(contact.ec, &eng.cfg.prior)),
                None => match new_contact_prior(eng, snap, contact.ec, buf, samples) {
                    Some(p) => p,
                    None => return Ok(None),
                },
            };
            nmskf.add_contact(contact.ec, &prior.0, &prior.1)?;
        }
        TransitionKind::Loss => {
            let lost = tr.lost_contact.unwrap_or(0);
            nmskf.remove_contact(lost);
        }
        TransitionKind::FalseAlarm => {}
    }
    Ok(Some(Cf {
        template: tr.to,
        keys,
        base_merges: merges,
        base,
        base_created: created,
        primitive: None,
        reduction: None,
        nmskf,
        evidence: BTreeMap::new(),
        compared: Default::default(),
        n_params: to_t.n_params,
        last: None,
        starts: Default::default(),
        priors: Default::default(),
        selected_key: None,
        skipped: Default::default(),
        origin: Some(tid),
        decided: false,
    }))
}

/// Prior of a new contact: the V-A covariances around the batch fit of the new
/// contact over the first twelve buffered samples at the spacing of the library's
/// reference rate ([`init::fit_vertex_face`]; a faster demonstration is thinned, so
/// the fit sees as much motion as there; `tests/engine_rate.rs`); the normal is
/// oriented so that the new contact pushes (φ > 0, eqs. 5–7).
fn new_contact_prior(
    eng: &Engine,
    snap: &Cf,
    kind: EcKind,
    buf: &[usize],
    samples: &[Sample],
) -> Option<(DVector<f64>, nalgebra::DMatrix<f64>)> {
    let cov = default_prior_cov(kind, &eng.cfg.prior);
    if kind != EcKind::VertexFace {
        let np = kind.model().n_params();
        let mut x = DVector::zeros(np);
        if np >= 7 {
            x[5] = 1.0;
        }
        return Some((x, cov));
    }
    let noise = eng.cfg.filter_noise();
    let whiten = nalgebra::Vector6::from_fn(|i, _| 1.0 / noise.wrench[(i, i)].sqrt());
    let pose_std = noise.pose[(0, 0)].sqrt().max(1e-6) * 3.0;
    let blocks = snap.nmskf.blocks();
    // Twelve samples at the library's reference rate: a faster demonstration is
    // thinned to that spacing, so the fit sees the motion it would see there.
    let stride = match buf {
        [a, .., b] if eng.cfg.reference_rate_hz > 0.0 => {
            let dt = (samples[*b].t - samples[*a].t) / (buf.len() - 1) as f64;
            ((1.0 / eng.cfg.reference_rate_hz) / dt).round().max(1.0) as usize
        }
        _ => 1,
    };
    let fit_samples: Vec<init::FitSample> = buf
        .iter()
        .step_by(stride)
        .take(12)
        .map(|&ks| {
            let s = &samples[ks];
            let mut old = nalgebra::DMatrix::zeros(6, blocks.len());
            for (i, b) in blocks.iter().enumerate() {
                old.column_mut(i)
                    .copy_from(&b.kind.model().wrench_base(&b.lin, &s.pose));
            }
            init::FitSample { sample: s, old }
        })
        .collect();
    let mut starts_n: Vec<Vector3<f64>> = Vec::new();
    let mut starts_p: Vec<Vector3<f64>> = vec![Vector3::zeros()];
    // Existing vertices are not used as starts: a new contact at an existing vertex
    // makes the wrench base rank-deficient, a degenerate fit that explains any
    // moment with large opposite wrench coordinates.
    for b in blocks {
        if b.kind == EcKind::VertexFace {
            starts_n.push(Vector3::new(b.lin[3], b.lin[4], b.lin[5]));
        }
    }
    if let Some(&ks) = buf.first() {
        let s = &samples[ks];
        let r = snap.nmskf.residual_wrench(s);
        if let Some(x) =
            crate::model::init::vertex_face_from_wrench(&r, &s.pose, eng.cfg.min_contact_force)
        {
            starts_n.push(Vector3::new(x[3], x[4], x[5]));
            starts_p.push(Vector3::new(x[0], x[1], x[2]));
        }
    }
    let fit = init::fit_vertex_face(
        &fit_samples,
        &starts_n,
        &starts_p,
        &whiten,
        pose_std,
        eng.cfg.prior.sigma_p(),
    );
    let fit = fit?;
    let s = &samples[buf[0]];
    let (mut p, n) = (fit.p, fit.n);
    if blocks.len() == 1 && eng.cfg.known_face_tolerance > 0.0 {
        let faces = known_faces(snap);
        let max_angle = (1.5 * eng.cfg.friction).atan().max(3f64.to_radians());
        let max_sigma = eng.cfg.known_face_tolerance * eng.cfg.prior.length_scale;
        if let Some(q) = init::onto_known_face(&p, &n, &s.pose, &faces, max_angle, max_sigma) {
            p = q;
        }
    }
    let d = n.dot(&s.pose.transform(&p));
    let x = DVector::from_vec(vec![p[0], p[1], p[2], n[0], n[1], n[2], d]);
    Some((x, cov))
}

/// The candidate to select ([`EngineConfig::selection_margin`]): of those whose log
/// evidence lies within `margin` nats of the best, the one with the most parameters
/// (the best among those); the best for `margin = 0`. `score` gives a candidate's
/// (log evidence, parameter count); non-finite evidences are never selected.
fn most_general_within<T>(
    cands: Vec<T>,
    margin: f64,
    score: impl Fn(&T) -> (f64, usize),
) -> Option<T> {
    let top = cands
        .iter()
        .map(|c| score(c).0)
        .filter(|e| e.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    let floor = top - margin.max(0.0);
    let mut out: Option<T> = None;
    for c in cands {
        let (e, n) = score(&c);
        if !e.is_finite() || e < floor {
            continue;
        }
        let better = out.as_ref().is_none_or(|b| {
            let (be, bn) = score(b);
            n > bn || (n == bn && e > be)
        });
        if better {
            out = Some(c);
        }
    }
    out
}

/// Whether the estimate `x` (covariance `cov`) satisfies `red`'s constraints within
/// its uncertainty: the Wald statistic `cᵀ(J P Jᵀ)⁺c` at most the χ² point of
/// probability `q` with rank(`J P Jᵀ`) degrees of freedom, and no residual beyond
/// 1e-6 where `J P Jᵀ` has none (a constraint on what the estimate holds fixed).
fn wald_consistent(red: &dyn Constraints, x: &DVector<f64>, cov: &DMatrix<f64>, q: f64) -> bool {
    let (m, n) = (red.len(), x.len());
    if m == 0 || cov.nrows() != n || cov.ncols() != n {
        return false;
    }
    let mut res = vec![0.0; m];
    let mut jac = vec![0.0; m * n];
    red.eval(x.as_slice(), &mut res, &mut jac);
    if res.iter().chain(&jac).any(|v| !v.is_finite()) || cov.iter().any(|v| !v.is_finite()) {
        return false;
    }
    let j = DMatrix::from_row_slice(m, n, &jac);
    let s = &j * cov * j.transpose();
    let eig = ((&s + s.transpose()) * 0.5).symmetric_eigen();
    let max = eig.eigenvalues.amax();
    let c = eig.eigenvectors.transpose() * DVector::from_vec(res);
    let (mut stat, mut rank) = (0.0, 0);
    for (lam, v) in eig.eigenvalues.iter().zip(c.iter()) {
        if *lam > 1e-12 * max && *lam > 0.0 {
            stat += v * v / lam;
            rank += 1;
        } else if v.abs() > 1e-6 {
            return false;
        }
    }
    stat <= crate::filter::consistency::chi2_quantile(q, rank)
}

/// The v-f faces of the CF's selected model, with their covariances
/// ([`init::onto_known_face`]); none before a model is selected.
fn known_faces(cf: &Cf) -> Vec<init::KnownFace> {
    let Some(last) = cf.last.as_ref() else {
        return Vec::new();
    };
    let mut out = Vec::new();
    let mut off = 0;
    for b in cf.nmskf.blocks() {
        let o = off;
        off += b.kind.model().n_params();
        if b.kind != EcKind::VertexFace
            || last.x.len() < off
            || last.cov.nrows() < off
            || last.cov.ncols() < off
        {
            continue;
        }
        let nf = Vector3::new(last.x[o + 3], last.x[o + 4], last.x[o + 5]);
        let norm = nf.norm();
        if norm.is_nan() || norm <= 1e-9 {
            continue;
        }
        out.push(init::KnownFace {
            n: nf / norm,
            d: last.x[o + 6] / norm,
            cov: last.cov.fixed_view::<4, 4>(o + 3, o + 3).into_owned(),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose;

    /// [`most_general_within`] against the rule written out: within the margin the
    /// most parameters win, ties by evidence; outside it evidence alone; a NaN never.
    #[test]
    fn the_most_general_model_within_the_margin_is_selected() {
        let c = vec![
            (10.0, 14, "a"),
            (8.0, 15, "b"),
            (6.5, 16, "c"),
            (9.0, 15, "d"),
            (f64::NAN, 30, "n"),
        ];
        let pick = |m: f64| most_general_within(c.clone(), m, |x| (x.0, x.1)).map(|x| x.2);
        assert_eq!(pick(0.0), Some("a"));
        assert_eq!(pick(0.5), Some("a"));
        assert_eq!(pick(1.0), Some("d"));
        assert_eq!(pick(2.5), Some("d"));
        assert_eq!(pick(3.5), Some("c"));
        assert_eq!(pick(-1.0), Some("a"));
        assert_eq!(
            most_general_within(Vec::<(f64, usize)>::new(), 3.0, |x| *x),
            None
        );
    }

    /// The Wald test of a reduction against closed form: `x₀ = x₁` at `x = (1, 1 + δ)`
    /// with covariance diag(σ₀², σ₁²) has the statistic `δ² / (σ₀² + σ₁²)`, one
    /// degree of freedom; a residual where the covariance has no spread is a
    /// violation whatever its size against the rest.
    #[test]
    fn the_wald_test_of_a_reduction_matches_closed_form() {
        let eq = crate::filter::Equalities(vec![(0, 1)]);
        let (s0, s1) = (2e-3, 1e-3);
        let cov = DMatrix::from_diagonal(&DVector::from_vec(vec![s0 * s0, s1 * s1, 1.0]));
        let q = 0.999;
        let limit = crate::filter::consistency::chi2_quantile(q, 1);
        let at = |stat: f64| {
            let delta = (stat * (s0 * s0 + s1 * s1)).sqrt();
            DVector::from_vec(vec![1.0, 1.0 + delta, 0.0])
        };
        let mut checked = 0;
        for f in [0.0, 0.5, 0.95, 0.999] {
            assert!(wald_consistent(&eq, &at(f * limit), &cov, q), "{f}");
            checked += 1;
        }
        for f in [1.001, 1.1, 4.0, 100.0] {
            assert!(!wald_consistent(&eq, &at(f * limit), &cov, q), "{f}");
            checked += 1;
        }
        assert_eq!(checked, 8);
        // No spread along x₀ − x₁: only an exact equality passes.
        let fixed = DMatrix::from_diagonal(&DVector::from_vec(vec![0.0, 0.0, 1.0]));
        let x = |d: f64| DVector::from_vec(vec![1.0, 1.0 + d, 0.0]);
        assert!(wald_consistent(&eq, &x(0.0), &fixed, q));
        assert!(!wald_consistent(&eq, &x(1e-3), &fixed, q));
        // Shapes that do not match are not consistent (never a panic).
        assert!(!wald_consistent(&eq, &x(0.0), &DMatrix::zeros(2, 2), q));
    }

    /// [`Undo`] rebuilds, to the bit, the CF that a copy before every update would
    /// have kept: over CF1 of `cube_in_corner`, with re-linearisations (changes other
    /// than updates) on an irregular schedule, the state it returns at every sample
    /// equals the copy taken before the oldest of the last `m` updates.
    #[test]
    fn undo_returns_the_state_a_copy_per_update_would_have_kept() {
        let sim =
            crate::sim::simulate(&crate::sim::scenario("cube_in_corner").unwrap(), 3).unwrap();
        let seg = sim.truth.contact_segments().next().unwrap().clone();
        let samples = &sim.samples;
        let noise = NoiseModel::paper_sensor().inflated(5.0, 50.0);
        let mut nm = Nmskf::new(crate::filter::nmskf::NmskfConfig::new(noise)).unwrap();
        let s0 = &samples[seg.start];
        let x0 = crate::model::init::vertex_face_from_wrench(&s0.wrench, &s0.pose, 1.0).unwrap();
        let pc =
            crate::filter::nmskf::default_prior_cov(EcKind::VertexFace, &PriorConfig::default());
        nm.add_contact(EcKind::VertexFace, &DVector::from_row_slice(&x0), &pc)
            .unwrap();
        let mut cf = Cf::new(0, nm);
        let m = 6;
        let mut undo = Undo::new(m, true);
        let mut copies: VecDeque<(usize, Cf)> = VecDeque::new();
        let (mut checked, mut touched) = (0, 0);
        for k in seg.start..seg.start + 300 {
            undo.before_update(k, &cf);
            copies.push_back((k, cf.clone()));
            if copies.len() > m {
                copies.pop_front();
            }
            update_at(&mut cf.nmskf, samples, k, true).unwrap();
            if k % 7 == 3 || k % 11 == 0 {
                let lin = cf.nmskf.blocks()[0].lin.clone();
                let moved: Vec<f64> = lin.iter().map(|v| v * (1.0 + 1e-3)).collect();
                cf.nmskf.set_linearisation(0, &moved);
                undo.touched();
                touched += 1;
            }
            if copies.len() == m {
                let (k0, got) = undo.undo(k, samples).unwrap();
                let (k_ref, want) = copies.front().unwrap();
                assert_eq!(k0, *k_ref);
                assert!(got.nmskf.mean() == want.nmskf.mean(), "mean at {k}");
                assert!(
                    got.nmskf.covariance() == want.nmskf.covariance(),
                    "P at {k}"
                );
                checked += 1;
            }
        }
        assert!(
            checked > 250 && touched > 40,
            "{checked} checks, {touched} changes"
        );
        // Fewer snapshots than updates are kept.
        assert!(undo.snaps.len() <= 3, "{} snapshots", undo.snaps.len());
    }

    /// A fourth vertex of a face on a face adds no wrench direction wherever it lies
    /// in the face: three non-collinear contacts carry every normal force on it
    /// (closed form: a vertical force at any point of the floor is a combination of
    /// vertical forces at three non-collinear points). A third vertex next to the line
    /// of two, or a contact on another face, does add one.
    #[test]
    fn a_fourth_point_of_a_face_on_a_face_is_carried_by_the_other_three() {
        let noise = NoiseModel::paper_sensor().inflated(5.0, 50.0);
        let l = PriorConfig::default().length_scale;
        let floor = [0.0, 0.0, 1.0, 0.68];
        let wall = [-1.0, 0.0, 0.0, -1.0];
        let ec = |p: [f64; 3], f: [f64; 4]| [p[0], p[1], p[2], f[0], f[1], f[2], f[3]];
        let pose = Pose {
            r: crate::geometry::exp_so3(&nalgebra::Vector3::new(0.05, -0.03, 0.4)),
            t: nalgebra::Vector3::new(0.7, 0.1, 0.99),
        };
        let carried = |ecs: &[[f64; 7]]| {
            let kinds = vec![EcKind::VertexFace; ecs.len()];
            let x: Vec<f64> = ecs.iter().flatten().copied().collect();
            face_carried(&kinds, &x, &pose, &noise, 0.05, l)
        };
        let (a, b, c) = (
            [0.125, 0.125, 0.3],
            [-0.125, 0.125, 0.3],
            [-0.125, -0.125, 0.3],
        );
        let mut checked = 0;
        for p in [
            [0.125, -0.125, 0.3],
            [0.0, 0.0, 0.3],
            [-0.12, 0.12, 0.3],
            [0.4, -0.3, 0.3],
        ] {
            assert!(
                carried(&[ec(a, floor), ec(b, floor), ec(c, floor), ec(p, floor)]),
                "{p:?}"
            );
            assert!(
                !carried(&[ec(a, floor), ec(b, floor), ec(c, floor), ec(p, wall)]),
                "{p:?}"
            );
            checked += 2;
        }
        // Two on the floor: a third point next to their line (1 mm) is not carried.
        for p in [[0.0, 0.124, 0.3], [0.0, -0.125, 0.3], [0.125, 0.125, 0.3]] {
            assert!(
                !carried(&[ec(a, floor), ec(b, floor), ec(p, floor)]),
                "{p:?}"
            );
            checked += 1;
        }
        assert_eq!(checked, 11);
    }

    /// [`contacts_at_rest`] watches the contact points, not the gripper: a rotation
    /// about the contact point leaves it at rest, the same rotation about the gripper
    /// origin or a translation of 2.5 mm over the window does not, and the pose
    /// sensor's own noise (±1 σ on every axis, alternating) is rest. The threshold for
    /// the paper's sensor at this vertex (0.37 m from the gripper) is
    /// `√(16.27 · 2 (σ_t² + |c|² σ_θ²))` ≈ 1.2 mm.
    #[test]
    fn contacts_at_rest_watches_the_contact_points() {
        use crate::geometry::exp_so3;
        use nalgebra::{Matrix3, Vector6};
        let p = Vector3::new(0.125, 0.125, 0.315);
        let f = cf(&[([p.x, p.y, p.z], [0.0, 0.0, 1.0], 0.68)]);
        let noise = NoiseModel::paper_sensor();
        let c0 = Vector3::new(0.6, 0.0, 0.68);
        let at = |k: usize, r: Matrix3<f64>, t: Vector3<f64>| Sample {
            t: k as f64 * 0.1,
            pose: Pose { r, t },
            wrench: Vector6::zeros(),
        };
        let run = |pose: &dyn Fn(usize) -> (Matrix3<f64>, Vector3<f64>)| {
            let samples: Vec<Sample> = (0..8)
                .map(|k| {
                    let (r, t) = pose(k);
                    at(k, r, t)
                })
                .collect();
            contacts_at_rest(&f, &samples, 1, 5, &noise)
        };
        let still = |_| (Matrix3::identity(), c0 - p);
        assert!(run(&still));
        // 0.5 mm per sample: 2.5 mm over the five samples after the first.
        let sliding = |k: usize| (Matrix3::identity(), c0 - p + Vector3::x() * 5e-4 * k as f64);
        assert!(!run(&sliding));
        // 0.1 mm per sample: 0.5 mm in all, within the noise.
        let creeping = |k: usize| (Matrix3::identity(), c0 - p + Vector3::x() * 1e-4 * k as f64);
        assert!(run(&creeping));
        // 2° per sample about the contact point (the gripper origin moves 13 mm per
        // sample) and about the gripper origin (the contact point moves).
        let axis = Vector3::new(0.0, 0.0, 1.0);
        let about_contact = |k: usize| {
            let r = exp_so3(&(axis * (2.0f64.to_radians() * k as f64)));
            (r, c0 - r * p)
        };
        assert!(run(&about_contact));
        let about_origin = |k: usize| {
            let r = exp_so3(&(axis * (2.0f64.to_radians() * k as f64)));
            (r, c0 - p)
        };
        assert!(!run(&about_origin));
        // The sensor's noise: ±σ on each position axis and about x, alternating.
        let (st, sr) = (1e-4, 5e-4);
        let noisy = |k: usize| {
            let s = if k.is_multiple_of(2) { 1.0 } else { -1.0 };
            let r = exp_so3(&Vector3::new(s * sr, 0.0, 0.0));
            (r, c0 - p + Vector3::new(s * st, -s * st, s * st))
        };
        assert!(run(&noisy));
        // Nothing after the sample: not at rest.
        let one = vec![at(0, Matrix3::identity(), c0 - p)];
        assert!(!contacts_at_rest(&f, &one, 0, 5, &noise));
    }

    /// A CF of v-f contacts `(vertex, face normal, offset)` at their true geometry.
    fn cf(contacts: &[([f64; 3], [f64; 3], f64)]) -> Nmskf {
        let noise = NoiseModel::paper_sensor();
        let mut f = Nmskf::new(NmskfConfig::new(noise)).expect("NMSKF");
        let cov = default_prior_cov(EcKind::VertexFace, &PriorConfig::default());
        for (p, n, d) in contacts {
            let x = DVector::from_row_slice(&[p[0], p[1], p[2], n[0], n[1], n[2], *d]);
            f.add_contact(EcKind::VertexFace, &x, &cov)
                .expect("contact");
        }
        f
    }

    /// The support test is the Mahalanobis distance under the V-A prior (`σ_p = l`,
    /// independent axes): a vertex `k σ_p` from the gripper along any direction is in
    /// the support up to `k = 7`, and a vertex of the second contact counts too.
    #[test]
    fn vertices_beyond_the_prior_support_are_flagged() {
        let l = PriorConfig::default().length_scale;
        let f = cf(&[
            ([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.68),
            ([0.0, 0.0, 0.0], [-1.0, 0.0, 0.0], -1.0),
        ]);
        let info = Information::from_posterior(&f.posterior()).expect("information");
        let kinds = [EcKind::VertexFace, EcKind::VertexFace];
        let mut checked = 0;
        for (dir, k, inside) in [
            ([1.0, 0.0, 0.0], 6.9, true),
            ([0.0, 0.6, 0.8], 6.9, true),
            ([0.0, 0.0, -1.0], 7.1, false),
            ([0.6, -0.8, 0.0], 7.1, false),
        ] {
            for ec in 0..2 {
                let mut x = info.prior_x.clone();
                for j in 0..3 {
                    x[7 * ec + j] += dir[j] * k * l;
                }
                assert_eq!(
                    vertices_within_prior(&kinds, &x, &info, 7.0),
                    inside,
                    "EC {ec}, {k} σ along {dir:?}"
                );
                checked += 1;
            }
        }
        assert_eq!(checked, 8);
    }

    /// Two v-f contacts are one contact twice only when vertex, normal and offset all
    /// agree within the tolerance: moving any one of them by just over it (or a vertex
    /// onto another face, `v2 = v1` on the wall) makes them distinct, just under it
    /// does not, an f-v block in between is skipped by its own parameter count, and
    /// a tolerance of 0 finds nothing.
    #[test]
    fn a_contact_counted_twice_is_found_within_the_tolerance_only() {
        let (frac, l) = (0.01, 0.25);
        let floor = [0.0, 0.0, 1.0, 0.68];
        let block = |p: [f64; 3], f: [f64; 4]| [p[0], p[1], p[2], f[0], f[1], f[2], f[3]];
        let v1 = [0.125, 0.125, -0.315];
        let fv = EcKind::FaceVertex.model().n_params();
        let mut checked = 0;
        // (perturbation of the second contact: vertex, normal, offset; duplicate?)
        let tilt = |t: f64| [t.sin(), 0.0, t.cos(), 0.68];
        let cases: [([f64; 3], [f64; 4], bool); 8] = [
            ([0.0; 3], floor, true),
            ([0.99 * frac * l, 0.0, 0.0], floor, true),
            ([1.01 * frac * l, 0.0, 0.0], floor, false),
            ([0.0, 0.0, 0.0], tilt(0.99 * frac), true),
            ([0.0, 0.0, 0.0], tilt(1.01 * frac), false),
            ([0.0; 3], [0.0, 0.0, 1.0, 0.68 + 0.99 * frac * l], true),
            ([0.0; 3], [0.0, 0.0, 1.0, 0.68 + 1.01 * frac * l], false),
            ([0.0; 3], [-1.0, 0.0, 0.0, -1.0], false),
        ];
        for (dp, face, dup) in cases {
            let p2 = [v1[0] + dp[0], v1[1] + dp[1], v1[2] + dp[2]];
            let mut x: Vec<f64> = block(v1, floor).to_vec();
            x.extend(vec![0.3; fv]);
            x.extend(block(p2, face));
            let kinds = [EcKind::VertexFace, EcKind::FaceVertex, EcKind::VertexFace];
            assert_eq!(
                duplicate_contacts(&kinds, &x, frac, l),
                dup,
                "second contact moved by {dp:?} onto {face:?}"
            );
            assert!(!duplicate_contacts(&kinds, &x, 0.0, l));
            checked += 1;
        }
        assert_eq!(checked, 8);
    }

    /// The decision window in seconds becomes samples at the median interval: 2 s
    /// are 20 samples at 10 Hz and 50 at 25 Hz, a dropout (one long gap) does not
    /// change that, and without a positive interval the seconds give no samples.
    #[test]
    fn seconds_are_counted_at_the_median_sampling_interval() {
        let at = |ts: &[f64]| -> Vec<Sample> {
            ts.iter()
                .map(|&t| Sample {
                    t,
                    pose: Pose::identity(),
                    wrench: nalgebra::Vector6::zeros(),
                })
                .collect()
        };
        let ten: Vec<f64> = (0..100).map(|i| i as f64 * 0.1).collect();
        assert_eq!(samples_in(2.0, &at(&ten)), 20);
        let mut gap = ten.clone();
        for t in gap.iter_mut().skip(50) {
            *t += 3.0;
        }
        assert_eq!(samples_in(2.0, &at(&gap)), 20);
        let fast: Vec<f64> = (0..100).map(|i| i as f64 * 0.04).collect();
        assert_eq!(samples_in(2.0, &at(&fast)), 50);
        assert_eq!(samples_in(2.0, &at(&[0.0])), 0);
        assert_eq!(samples_in(2.0, &at(&[1.0, 1.0, 1.0])), 0);
        assert_eq!(samples_in(0.0, &at(&ten)), 0);
        assert_eq!(samples_in(f64::NAN, &at(&ten)), 0);
    }

    #[test]
    fn a_fourth_point_of_a_face_on_a_face_adds_no_wrench_direction() {
        let noise = NoiseModel::paper_sensor();
        let pose = Pose::identity();
        let floor = [0.0, 0.0, 1.0];
        let wall = [-1.0, 0.0, 0.0];
        let square = [
            [0.125, 0.125, 0.3],
            [-0.125, 0.125, 0.3],
            [-0.125, -0.125, 0.3],
            [0.125, -0.125, 0.3],
        ];
        let on = |p: [f64; 3], n: [f64; 3]| (p, n, n[0] * p[0] + n[1] * p[1] + n[2] * p[2]);
        let three: Vec<_> = square[..3].iter().map(|&p| on(p, floor)).collect();
        // The fourth corner of the face on the floor: in the span of the three.
        let mut four = three.clone();
        four.push(on(square[3], floor));
        let v = new_wrench_direction(&cf(&four), &pose, &noise);
        assert!(v < 1e-9, "fourth coplanar point: {v}");
        // A second point of an edge, a third point off the edge, a wall contact: new.
        let edge = new_wrench_direction(&cf(&three[..2]), &pose, &noise);
        let face = new_wrench_direction(&cf(&three), &pose, &noise);
        let mut wall4 = three.clone();
        wall4.push(on([0.125, 0.125, 0.05], wall));
        let w = new_wrench_direction(&cf(&wall4), &pose, &noise);
        for (what, v) in [("edge", edge), ("face", face), ("wall", w)] {
            assert!(v > 0.2, "{what}: {v}");
        }
        // The first contact is always new.
        assert_eq!(new_wrench_direction(&cf(&three[..1]), &pose, &noise), 1.0);
    }
}
