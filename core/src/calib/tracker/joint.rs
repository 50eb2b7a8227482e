//! The joint least-squares problem of a tracker calibration: the 27 per-limb parameters, the
//! base frame in the tracker's frame, and the probe's offset or the targets' positions, all
//! fitted together ([`Joint`], an [`Lsq`]).
//!
//! Parameter vector: `27` limb parameters (limb by limb, [`PARAM_KEYS`] order, mm and rad),
//! then the base frame `W` (position, then a Cayley vector `g` with `R_W = R_W0 · C(g)`), then
//! the probe `T` in the same form, or the targets' positions on the platform (3 each, mm).
//!
//! - **Inverse residual** (6-DOF probe only): the readings that the IK of the platform pose
//!   `P = W⁻¹ M T⁻¹` predicts, minus the readings. Exact gradients by dual numbers through the
//!   frames and the limb model.
//! - **Forward residual**: the measured quantity that the readings predict (targets at
//!   `W · P · t_j`, or the pose `W · P · T`) minus the measured one, with `P` the platform pose
//!   that tracking forward kinematics finds from the readings (Newton from the last solution).
//!   `dP/dθ` by the implicit function theorem: `-A⁻¹ B` with `A = ∂readings/∂P` and `B =
//!   ∂readings/∂θ`, both by dual numbers.

use super::super::dual::{Dual, Scalar};
use super::super::lm::Lsq;
use super::super::model::{LIMB_PARAMS, LimbModel, PARAM_KEYS, limb_model_grad, nine};
use super::super::param_name;
use super::rot::{M3, apply, apply_t, cayley, lift, mul, mul_t, tmul, vee_error};
use crate::math::wrap_angle;
use faer::Mat;
use nalgebra::{SMatrix, Vector6};
use rayon::prelude::*;
use std::sync::RwLock;

/// The limb parameters' count: `W` starts here.
pub(crate) const BASE: usize = 3 * LIMB_PARAMS;
/// Where the probe (6) or the targets (3 each) start.
pub(crate) const EXTRA: usize = BASE + 6;

/// Which residual the fit minimises.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ResidualKind {
    /// Predicted readings minus readings (6-DOF probe only).
    Inverse,
    /// Predicted measurement minus measurement.
    Forward,
}

/// One usable tracker row.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TRow {
    /// The caller's row number.
    pub row: usize,
    /// `l1, l2, l3, φ1, φ2, φ3`.
    pub readings: [f64; 6],
    /// The measured position (probe), or the targets' positions, 3 each.
    pub points: [[f64; 3]; 3],
    /// The measured rotation (probe).
    pub rot: M3<f64>,
}

/// A platform pose in the base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Platform {
    pub p: [f64; 3],
    pub r: M3<f64>,
}

/// The joint problem over a set of rows.
pub(crate) struct Joint<'a> {
    pub rows: &'a [TRow],
    /// 0 for a 6-DOF probe, else the number of targets.
    pub targets: usize,
    /// Names of the targets (report names `t1.x` …).
    pub target_names: &'a [String],
    pub residual: ResidualKind,
    pub modes: [f64; 3],
    /// `1/σ` of a length (mm⁻¹) and of an angle (rad⁻¹).
    pub w_mm: f64,
    pub w_rad: f64,
    /// Reference rotations of the base frame and of the probe.
    pub base_r0: M3<f64>,
    pub tool_r0: M3<f64>,
    /// Row weights (robust pass), or all 1.
    pub weights: Option<&'a [f64]>,
    /// The platform pose of every row at the last linearisation (forward residual).
    pub hints: RwLock<Vec<Hint>>,
}

/// A row's platform pose at the last linearisation, with the inverse of `A = ∂readings/∂P`
/// there: later evaluations near it converge by the chord method (`A` kept), in plain `f64`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Hint {
    pub at: Platform,
    pub a_inv: Option<A6>,
}

type A6 = SMatrix<f64, 6, 6>;

/// The frames and targets at a parameter vector, in a number type.
struct FramesAt<S> {
    base: (M3<S>, [S; 3]),
    tool: (M3<S>, [S; 3]),
    targets: Vec<[S; 3]>,
}

/// The frames at a parameter vector for the forward linearisation: the base rotation `R_W`
/// and its derivatives in its Cayley vector, its position, the probe's the same way, the
/// targets.
struct FrameLin {
    rw: M3<f64>,
    drw: [M3<f64>; 3],
    w: [f64; 3],
    rt: M3<f64>,
    drt: [M3<f64>; 3],
    t: [f64; 3],
    targets: Vec<[f64; 3]>,
}

/// What a linearisation computes once for all rows.
struct Pre {
    /// The frames' values and rotation derivatives (forward).
    lin: FrameLin,
    /// The frames with derivatives in slots 0..12 (inverse).
    inv: FramesAt<Dual<12>>,
    /// The limb models with derivatives in their nine parameters.
    grad: [LimbModel<Dual<LIMB_PARAMS>>; 3],
    /// The same in the first nine of 21 slots (inverse).
    grad21: [LimbModel<Dual<21>>; 3],
    /// The limb models over a pose perturbation.
    pose: [LimbModel<Dual<6>>; 3],
    /// The limb models' values.
    plain: [LimbModel<f64>; 3],
}

/// `C(δ) r0` for a rotation perturbation `δ` in gradient slots `at..at + 3`, to first order
/// (value and derivatives exact at `δ = 0`, which is all a linearisation uses):
/// `r0 + [δ]× r0`.
fn perturbed<const N: usize>(r0: &M3<f64>, at: usize) -> M3<Dual<N>> {
    std::array::from_fn(|i| {
        std::array::from_fn(|j| {
            let mut d = [0.0; N];
            // Row i of [δ]× is -δ_b at column a and +δ_a at column b (a = i+1, b = i+2 mod 3).
            let (a, b) = ((i + 1) % 3, (i + 2) % 3);
            d[at + b] = -r0[a][j];
            d[at + a] = r0[b][j];
            Dual { v: r0[i][j], d }
        })
    })
}

/// `dP/dθ = -A⁻¹ B` (6 × 27): how the platform pose that given readings put the robot in moves
/// with the limb parameters, by the implicit function theorem (`A = ∂readings/∂P` at `at`,
/// `B = ∂readings/∂θ` from the models with their parameters' gradients).
fn sensitivity(grad: &[LimbModel<Dual<LIMB_PARAMS>>; 3], a: &A6, at: &Platform) -> Option<SMatrix<f64, 6, BASE>> {
    let mut bm = SMatrix::<f64, 6, BASE>::zeros();
    let (pc, rc) = (at.p.map(Dual::c), lift(&at.r));
    for (i, m) in grad.iter().enumerate() {
        let (l, phi) = m.readings_at(pc, &rc);
        for j in 0..LIMB_PARAMS {
            bm[(i, LIMB_PARAMS * i + j)] = l.d[j];
            bm[(3 + i, LIMB_PARAMS * i + j)] = phi.d[j];
        }
    }
    a.lu().solve(&(-bm))
}

/// `dP/dθ` (see [`sensitivity`]) at the platform pose `at` of the robot with limb parameters
/// `x` (27) and working modes `modes`: for planning measurements of the forward kind.
pub(crate) fn pose_sensitivity(x: &[f64], modes: [f64; 3], at: &Platform) -> Option<SMatrix<f64, 6, BASE>> {
    let grad = std::array::from_fn(|i| limb_model_grad(&nine(&x[LIMB_PARAMS * i..]), modes[i]));
    let (_, a) = Joint::closure(&Joint::pose_models(x, modes), &[0.0; 6], at);
    sensitivity(&grad, &a, at)
}

/// Moves a platform pose by `k` times the step `(dp, dω)`, `R = C(k dω) R`.
fn apply_step(at: &mut Platform, step: &Vector6<f64>, k: f64) {
    for c in 0..3 {
        at.p[c] += k * step[c];
    }
    at.r = mul(&cayley([k * step[3], k * step[4], k * step[5]]), &at.r);
}

/// `x` embedded at `at` in a wider gradient.
fn embed<const A: usize, const B: usize>(x: Dual<A>, at: usize) -> Dual<B> {
    let mut d = [0.0; B];
    d[at..at + A].copy_from_slice(&x.d);
    Dual { v: x.v, d }
}

/// A frame (rotation, position) of the parameters at `at`, over any number type.
fn frame<S: Scalar>(x: &[S], at: usize, r0: &M3<f64>) -> (M3<S>, [S; 3]) {
    (mul(&lift(r0), &cayley([x[at + 3], x[at + 4], x[at + 5]])), [x[at], x[at + 1], x[at + 2]])
}

/// The platform pose `P = W⁻¹ M T⁻¹` of a measured probe pose `M`.
pub(crate) fn platform_of<S: Scalar>(
    w: &(M3<S>, [S; 3]),
    t: &(M3<S>, [S; 3]),
    m_r: &M3<f64>,
    m_p: [f64; 3],
) -> (M3<S>, [S; 3]) {
    let rmt = mul_t(&lift(m_r), &t.0);
    let rp = tmul(&w.0, &rmt);
    let off = apply(&rmt, t.1);
    let d: [S; 3] = std::array::from_fn(|k| S::c(m_p[k]) - off[k] - w.1[k]);
    (rp, apply_t(&w.0, d))
}

impl<'a> Joint<'a> {
    /// The same problem over other rows, with their platform poses and weights.
    pub(crate) fn with<'b>(&self, rows: &'b [TRow], at: Vec<Platform>, weights: Option<&'b [f64]>) -> Joint<'b>
    where
        'a: 'b,
    {
        Joint {
            rows,
            targets: self.targets,
            target_names: self.target_names,
            residual: self.residual,
            modes: self.modes,
            w_mm: self.w_mm,
            w_rad: self.w_rad,
            base_r0: self.base_r0,
            tool_r0: self.tool_r0,
            weights,
            hints: RwLock::new(at.into_iter().map(|at| Hint { at, a_inv: None }).collect()),
        }
    }

    /// The platform poses of the last linearisation.
    pub(crate) fn hints(&self) -> Vec<Platform> {
        self.hints.read().unwrap_or_else(|e| e.into_inner()).iter().map(|h| h.at).collect()
    }

    /// Values per row: 6 for a probe, 3 per target.
    pub(crate) fn block(&self) -> usize {
        if self.targets == 0 { 6 } else { 3 * self.targets }
    }

    /// Length of the parameter vector.
    pub(crate) fn params(&self) -> usize {
        EXTRA + if self.targets == 0 { 6 } else { 3 * self.targets }
    }

    fn row_weight(&self, k: usize) -> f64 {
        self.weights.map_or(1.0, |w| w[k].sqrt())
    }

    fn models(x: &[f64], modes: [f64; 3]) -> [LimbModel<f64>; 3] {
        std::array::from_fn(|i| LimbModel::new(&nine(&x[LIMB_PARAMS * i..]), modes[i]))
    }

    /// The readings' misfit `g` (model minus reading, φ wrapped; mm and rad) at a platform
    /// pose, and `A = ∂g/∂δ` for the perturbation `δ = (dp, dω)`, `R = C(dω) R`.
    fn closure(models: &[LimbModel<Dual<6>>; 3], readings: &[f64; 6], at: &Platform) -> ([f64; 6], A6) {
        let p: [Dual<6>; 3] = std::array::from_fn(|k| Dual::var(at.p[k], k));
        let r = perturbed::<6>(&at.r, 3);
        let (mut g, mut a) = ([0.0; 6], A6::zeros());
        for (i, m) in models.iter().enumerate() {
            let (l, phi) = m.readings_at(p, &r);
            g[i] = l.v - readings[i];
            g[3 + i] = wrap_angle(phi.v - readings[3 + i]);
            for k in 0..6 {
                a[(i, k)] = l.d[k];
                a[(3 + i, k)] = phi.d[k];
            }
        }
        (g, a)
    }

    /// Tracking forward kinematics with the limb models: the platform pose whose readings
    /// are `readings`, from `hint`. First the chord method with the hint's `A⁻¹` (plain `f64`
    /// evaluations), then Newton where that does not converge. With `need_a`, also `A` at the
    /// solution. `None` when it does not converge (a singular or unreachable pose).
    pub(crate) fn track(
        models: &[LimbModel<f64>; 3],
        models6: &[LimbModel<Dual<6>>; 3],
        readings: &[f64; 6],
        hint: &Hint,
        need_a: bool,
    ) -> Option<(Platform, Option<A6>)> {
        if let Some(a_inv) = hint.a_inv {
            let mut at = hint.at;
            for _ in 0..12 {
                let mut g = Vector6::zeros();
                for (i, m) in models.iter().enumerate() {
                    let (l, phi) = m.readings_at(at.p, &at.r);
                    g[i] = l - readings[i];
                    g[3 + i] = wrap_angle(phi - readings[3 + i]);
                }
                let step = -(a_inv * g);
                let norm = step.norm();
                if !norm.is_finite() || norm > 0.1 {
                    break;
                }
                apply_step(&mut at, &step, 1.0);
                if norm < 1e-10 {
                    if !need_a {
                        return Some((at, None));
                    }
                    let (_, a) = Self::closure(models6, readings, &at);
                    return Some((at, Some(a)));
                }
            }
        }
        Self::solve_platform(models6, readings, &hint.at).map(|(at, a)| (at, Some(a)))
    }

    /// Newton from `hint` on the six readings, with `A` by dual numbers at every step.
    fn solve_platform(
        models: &[LimbModel<Dual<6>>; 3],
        readings: &[f64; 6],
        hint: &Platform,
    ) -> Option<(Platform, A6)> {
        let mut at = *hint;
        for _ in 0..20 {
            let (g, a) = Self::closure(models, readings, &at);
            if g.iter().all(|v| v.abs() < 1e-11) {
                return Some((at, a));
            }
            let step = a.lu().solve(&-Vector6::from(g))?;
            let norm = step.norm();
            if !norm.is_finite() {
                return None;
            }
            // Steps of a radian or more mean another branch: damp them.
            apply_step(&mut at, &step, (0.5 / norm).min(1.0));
            // Quadratic convergence: after a step this small the error is below 1e-16.
            if norm < 1e-8 {
                return Some((at, a));
            }
        }
        None
    }

    /// The platform models as functions of a pose perturbation.
    fn pose_models(x: &[f64], modes: [f64; 3]) -> [LimbModel<Dual<6>>; 3] {
        std::array::from_fn(|i| {
            let k: [Dual<6>; LIMB_PARAMS] = std::array::from_fn(|j| Dual::c(x[LIMB_PARAMS * i + j]));
            LimbModel::new(&k, modes[i])
        })
    }

    /// The frames and targets of `x` in a number type: computed once per evaluation.
    fn frames_of<S: Scalar>(&self, x: &[S]) -> FramesAt<S> {
        let tool = if self.targets == 0 {
            frame(x, EXTRA, &self.tool_r0)
        } else {
            (lift(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), [S::c(0.0); 3])
        };
        FramesAt {
            base: frame(x, BASE, &self.base_r0),
            tool,
            targets: (0..self.targets)
                .map(|j| [x[EXTRA + 3 * j], x[EXTRA + 3 * j + 1], x[EXTRA + 3 * j + 2]])
                .collect(),
        }
    }

    /// The forward residuals of `row` with the platform pose `(at_p, at_r)`: the predicted
    /// targets or probe pose minus the measured ones (mm; the probe's orientation in rad).
    fn forward_values<S: Scalar>(&self, f: &FramesAt<S>, at_p: [S; 3], at_r: &M3<S>, row: &TRow) -> Vec<S> {
        let w = &f.base;
        let world = |v: [S; 3]| -> [S; 3] {
            let q = apply(&w.0, v);
            std::array::from_fn(|k| q[k] + w.1[k])
        };
        let mut out = Vec::with_capacity(self.block());
        if self.targets == 0 {
            let t = &f.tool;
            let off = apply(at_r, t.1);
            let pos = world(std::array::from_fn(|k| off[k] + at_p[k]));
            let r_pred = mul(&mul(&w.0, at_r), &t.0);
            let e = vee_error(&tmul(&lift(&row.rot), &r_pred));
            out.extend((0..3).map(|k| pos[k] - S::c(row.points[0][k])));
            out.extend(e);
        } else {
            for (j, tj) in f.targets.iter().enumerate() {
                let off = apply(at_r, *tj);
                let pos = world(std::array::from_fn(|k| off[k] + at_p[k]));
                out.extend((0..3).map(|k| pos[k] - S::c(row.points[j][k])));
            }
        }
        out
    }

    /// The weight of residual `c` of a row (mm or rad).
    fn unit_weight(&self, c: usize) -> f64 {
        if self.targets == 0 && c >= 3 { self.w_rad } else { self.w_mm }
    }

    /// Every row's unweighted residuals at `x` (`None` for a row that cannot be evaluated),
    /// with the platform poses found (forward).
    pub(crate) fn raw(&self, x: &[f64]) -> Vec<Option<(Vec<f64>, Platform)>> {
        let models = Self::models(x, self.modes);
        match self.residual {
            ResidualKind::Inverse => {
                let f = self.frames_of(x);
                let (w, t) = (f.base, f.tool);
                self.rows
                    .par_iter()
                    .map(|row| {
                        let (r, p) = platform_of(&w, &t, &row.rot, row.points[0]);
                        let mut v = vec![0.0; 6];
                        for (i, m) in models.iter().enumerate() {
                            let (l, phi) = m.readings_at(p, &r);
                            v[i] = l - row.readings[i];
                            v[3 + i] = wrap_angle(phi - row.readings[3 + i]);
                        }
                        v.iter().all(|e| e.is_finite()).then_some((v, Platform { p, r }))
                    })
                    .collect()
            }
            ResidualKind::Forward => {
                let pm = Self::pose_models(x, self.modes);
                let f = self.frames_of(x);
                let hints = self.hints.read().unwrap_or_else(|e| e.into_inner());
                self.rows
                    .par_iter()
                    .zip(hints.par_iter())
                    .map(|(row, hint)| {
                        let (at, _) = Self::track(&models, &pm, &row.readings, hint, false)?;
                        Some((self.forward_values(&f, at.p, &at.r, row), at))
                    })
                    .collect()
            }
        }
    }

    /// Replaces the stored platform poses (after the fit moved).
    pub(crate) fn set_hints(&self, poses: Vec<Hint>) {
        *self.hints.write().unwrap_or_else(|e| e.into_inner()) = poses;
    }

    /// What a linearisation at `x` computes once for all rows.
    fn pre(&self, x: &[f64]) -> Pre {
        let n = self.params();
        let rot3 = |at: usize| -> (M3<f64>, [M3<f64>; 3]) {
            let g: [Dual<3>; 3] = std::array::from_fn(|k| Dual::var(x[at + 3 + k], k));
            let r0 = if at == BASE { &self.base_r0 } else { &self.tool_r0 };
            let r = mul(&lift(r0), &cayley(g));
            (r.map(|a| a.map(|v| v.v)), std::array::from_fn(|m| r.map(|a| a.map(|v| v.d[m]))))
        };
        let (rw, drw) = rot3(BASE);
        let (rt, drt) = if self.targets == 0 {
            rot3(EXTRA)
        } else {
            (lift(&[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), [[[0.0; 3]; 3]; 3])
        };
        let lin = FrameLin {
            rw,
            drw,
            w: [x[BASE], x[BASE + 1], x[BASE + 2]],
            rt,
            drt,
            t: if self.targets == 0 { [x[EXTRA], x[EXTRA + 1], x[EXTRA + 2]] } else { [0.0; 3] },
            targets: (0..self.targets)
                .map(|j| [x[EXTRA + 3 * j], x[EXTRA + 3 * j + 1], x[EXTRA + 3 * j + 2]])
                .collect(),
        };
        let inv: Vec<Dual<12>> = (0..n)
            .map(|j| if (BASE..BASE + 12).contains(&j) { Dual::var(x[j], j - BASE) } else { Dual::c(x[j]) })
            .collect();
        Pre {
            lin,
            inv: self.frames_of(&inv),
            grad: std::array::from_fn(|i| limb_model_grad(&nine(&x[LIMB_PARAMS * i..]), self.modes[i])),
            grad21: std::array::from_fn(|i| {
                let k: [Dual<21>; LIMB_PARAMS] = std::array::from_fn(|j| Dual::var(x[LIMB_PARAMS * i + j], j));
                LimbModel::new(&k, self.modes[i])
            }),
            pose: Self::pose_models(x, self.modes),
            plain: Self::models(x, self.modes),
        }
    }

    /// One row's weighted residuals and full Jacobian row block (`block × params`).
    fn row_linear(&self, pre: &Pre, row: &TRow, hint: &Hint) -> Option<(Vec<f64>, Vec<f64>, Hint)> {
        let n = self.params();
        let b = self.block();
        let mut jac = vec![0.0; b * n];
        let mut res = vec![0.0; b];
        match self.residual {
            ResidualKind::Inverse => {
                // The pose through the frames, with their 12 derivatives.
                let (r, p) = platform_of(&pre.inv.base, &pre.inv.tool, &row.rot, row.points[0]);
                let r21: M3<Dual<21>> = r.map(|a| a.map(|v| embed(v, LIMB_PARAMS)));
                let p21: [Dual<21>; 3] = p.map(|v| embed(v, LIMB_PARAMS));
                for (i, m) in pre.grad21.iter().enumerate() {
                    let (l, phi) = m.readings_at(p21, &r21);
                    for (c, v, reading) in [(i, l, row.readings[i]), (3 + i, phi, row.readings[3 + i])] {
                        res[c] = if c < 3 { v.v - reading } else { wrap_angle(v.v - reading) };
                        for j in 0..LIMB_PARAMS {
                            jac[c * n + LIMB_PARAMS * i + j] = v.d[j];
                        }
                        for j in 0..12 {
                            jac[c * n + BASE + j] = v.d[LIMB_PARAMS + j];
                        }
                    }
                }
                if !res.iter().all(|v| v.is_finite()) {
                    return None;
                }
                let (res, jac) = self.weigh(res, jac);
                let at = Platform { p: p.map(|v| v.v), r: r.map(|a| a.map(|v| v.v)) };
                Some((res, jac, Hint { at, a_inv: None }))
            }
            ResidualKind::Forward => {
                let (at, a) = Self::track(&pre.plain, &pre.pose, &row.readings, hint, true)?;
                let a = a?;
                let jp = sensitivity(&pre.grad, &a, &at)?;
                // The prediction's derivatives: in the pose perturbation δ (dyd, chained through
                // dP/dθ below) and, directly, in the frames and the probe or targets.
                let lin = &pre.lin;
                let mut dyd = vec![[0.0; 6]; b];
                let world_point = |u: [f64; 3]| -> [f64; 3] {
                    let v = apply(&lin.rw, [u[0] + at.p[0], u[1] + at.p[1], u[2] + at.p[2]]);
                    [v[0] + lin.w[0], v[1] + lin.w[1], v[2] + lin.w[2]]
                };
                let rw_rp = mul(&lin.rw, &at.r);
                // One point on the platform (u = R_P t from p): rows c0..c0+3, its own
                // position's columns at `tcol`.
                let mut point =
                    |c0: usize, t: [f64; 3], tcol: usize, meas: [f64; 3], res: &mut [f64], jac: &mut [f64]| {
                        let u = apply(&at.r, t);
                        let y = world_point(u);
                        let v = [u[0] + at.p[0], u[1] + at.p[1], u[2] + at.p[2]];
                        // ∂(R u)/∂δω = -[u]×: row k of R_W (-[u]×).
                        let ux = [[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]];
                        let rw_ux = mul(&lin.rw, &ux);
                        for k in 0..3 {
                            let c = c0 + k;
                            res[c] = y[k] - meas[k];
                            for m in 0..3 {
                                dyd[c][m] = lin.rw[k][m];
                                dyd[c][3 + m] = -rw_ux[k][m];
                                jac[c * n + BASE + 3 + m] = apply(&lin.drw[m], v)[k];
                                jac[c * n + tcol + m] = rw_rp[k][m];
                            }
                            jac[c * n + BASE + k] = 1.0;
                        }
                    };
                if self.targets == 0 {
                    point(0, lin.t, EXTRA, row.points[0], &mut res, &mut jac);
                    // The orientation error e = vee(R_measᵀ R_W R_P R_T).
                    let rm_rw = tmul(&row.rot, &lin.rw);
                    let rp_rt = mul(&at.r, &lin.rt);
                    let e = vee_error(&mul(&rm_rw, &rp_rt));
                    for m in 0..3 {
                        let mut em = [[0.0; 3]; 3];
                        let (a1, a2) = ((m + 1) % 3, (m + 2) % 3);
                        em[a2][a1] = 1.0;
                        em[a1][a2] = -1.0;
                        let d_om = vee_error(&mul(&mul(&rm_rw, &em), &rp_rt));
                        let d_gw = vee_error(&mul(&mul(&tmul(&row.rot, &lin.drw[m]), &at.r), &lin.rt));
                        let d_gt = vee_error(&mul(&mul(&rm_rw, &at.r), &lin.drt[m]));
                        for k in 0..3 {
                            dyd[3 + k][3 + m] = d_om[k];
                            jac[(3 + k) * n + BASE + 3 + m] = d_gw[k];
                            jac[(3 + k) * n + EXTRA + 3 + m] = d_gt[k];
                        }
                    }
                    res[3..6].copy_from_slice(&e);
                } else {
                    for (j, t) in lin.targets.iter().enumerate() {
                        point(3 * j, *t, EXTRA + 3 * j, row.points[j], &mut res, &mut jac);
                    }
                }
                for c in 0..b {
                    for col in 0..BASE {
                        jac[c * n + col] = (0..6).map(|k| dyd[c][k] * jp[(k, col)]).sum();
                    }
                }
                let (res, jac) = self.weigh(res, jac);
                Some((res, jac, Hint { at, a_inv: a.try_inverse() }))
            }
        }
    }

    fn weigh(&self, mut res: Vec<f64>, mut jac: Vec<f64>) -> (Vec<f64>, Vec<f64>) {
        let n = self.params();
        for (c, r) in res.iter_mut().enumerate() {
            let w = self.unit_weight(c);
            *r *= w;
            jac[c * n..(c + 1) * n].iter_mut().for_each(|j| *j *= w);
        }
        (res, jac)
    }
}

impl Lsq for Joint<'_> {
    fn cost(&self, x: &[f64]) -> f64 {
        let b = self.block();
        let raw = self.raw(x);
        let mut s = 0.0;
        for (k, r) in raw.iter().enumerate() {
            let Some((v, _)) = r else { return f64::INFINITY };
            let w = self.row_weight(k).powi(2);
            s += w * (0..b).map(|c| (v[c] * self.unit_weight(c)).powi(2)).sum::<f64>();
        }
        if s.is_finite() { s } else { f64::INFINITY }
    }

    fn linearise(&self, x: &[f64], free: &[usize]) -> (Vec<f64>, Mat<f64>) {
        let (n, b) = (self.params(), self.block());
        let pre = self.pre(x);
        let hints = self.hints.read().unwrap_or_else(|e| e.into_inner()).clone();
        let rows: Vec<_> =
            self.rows.par_iter().zip(hints.par_iter()).map(|(row, h)| self.row_linear(&pre, row, h)).collect();
        let mut res = vec![0.0; b * rows.len()];
        let mut jac = Mat::zeros(b * rows.len(), free.len());
        let mut poses = hints;
        for (k, r) in rows.into_iter().enumerate() {
            // A row that cannot be evaluated here (not at an accepted point) weighs nothing.
            let Some((rr, jj, at)) = r else { continue };
            poses[k] = at;
            let w = self.row_weight(k);
            for c in 0..b {
                res[b * k + c] = w * rr[c];
                for (f, &j) in free.iter().enumerate() {
                    jac[(b * k + c, f)] = w * jj[c * n + j];
                }
            }
        }
        if self.residual == ResidualKind::Forward {
            self.set_hints(poses);
        }
        (res, jac)
    }

    fn name(&self, j: usize) -> String {
        const AXES: [&str; 6] = ["x", "y", "z", "rx", "ry", "rz"];
        if j < BASE {
            param_name(j / LIMB_PARAMS, j % LIMB_PARAMS)
        } else if j < EXTRA {
            format!("base_in_world.{}", AXES[j - BASE])
        } else if self.targets == 0 {
            format!("tool.{}", AXES[j - EXTRA])
        } else {
            let t = (j - EXTRA) / 3;
            format!("{}.{}", self.target_names.get(t).map_or("?", String::as_str), AXES[(j - EXTRA) % 3])
        }
    }
}

/// The names of the limb parameters in the joint vector, for the convention's priority list.
pub(crate) fn limb_index(key: &str, limb: usize) -> usize {
    LIMB_PARAMS * limb + PARAM_KEYS.iter().position(|k| *k == key).unwrap_or(0)
}
