//! Optimisers over free tch tensors: Adam (the formula of `torch.optim.Adam`, from `lemo-prior`)
//! and L-BFGS with a strong-Wolfe line search (tch has none), which works on a list of leaf tensors
//! that require gradients; the caller's closure zeroes the gradients, evaluates the loss and calls
//! `backward`.

use std::collections::VecDeque;

use tch::{Kind, Tensor};

use crate::error::{FitError, Result};

/// Adam exactly as `torch.optim.Adam`, shared with prior training (named parameters, savable and
/// snapshot-able state).
pub use lemo_prior::train::Adam;

/// How often a non-finite loss may be answered by rolling back and halving the learning rate
/// before [`adam_with_rollback`] gives up.
pub const MAX_NAN_RETRIES: usize = 4;

/// What [`adam_with_rollback`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AdamOutcome {
    /// Roll-backs after a non-finite loss.
    pub retries: usize,
    /// The factor the learning rate ended at (halved at every roll-back).
    pub lr_scale: f64,
}

/// Runs `iterations` steps of `adam` (a fresh optimiser with its settings, e.g. from
/// [`crate::config::OptimizerConfig::adam`]) on `params`: `eval(it)` computes the loss at the
/// current parameters, runs `backward` and returns the loss; the step then uses `lr_at(it)`. When a loss
/// is not finite, the parameters and Adam's state are rolled back to before the last update, the
/// learning rate is halved for the rest of the run, and the step is retried — at most
/// [`MAX_NAN_RETRIES`] times, after which the error names `what(it)`. `done(it)` is called after
/// every update.
pub fn adam_with_rollback(
    mut adam: Adam,
    params: &std::collections::BTreeMap<String, Tensor>,
    iterations: usize,
    lr_at: &dyn Fn(usize) -> f64,
    eval: &mut dyn FnMut(usize) -> Result<f64>,
    done: &mut dyn FnMut(usize),
    what: &dyn Fn(usize) -> String,
) -> Result<AdamOutcome> {
    let mut out = AdamOutcome {
        retries: 0,
        lr_scale: 1.0,
    };
    // the parameters and optimiser state before the last update
    let mut before: Option<(Vec<Tensor>, Adam)> = None;
    let mut it = 0;
    while it < iterations {
        Adam::zero_grad(params);
        let loss = eval(it)?;
        if !loss.is_finite() {
            let Some((saved, state)) = before.as_ref().filter(|_| out.retries < MAX_NAN_RETRIES)
            else {
                return Err(FitError::NonFinite {
                    what: what(it),
                    value: loss,
                });
            };
            tch::no_grad(|| {
                for (p, s) in params.values().zip(saved) {
                    let mut p = p.shallow_clone();
                    p.copy_(s);
                }
            });
            adam = state.snapshot();
            out.retries += 1;
            out.lr_scale *= 0.5;
            tracing::warn!(
                "{}: non-finite loss {loss}; rolled back, learning rate × {}",
                what(it),
                out.lr_scale
            );
            continue;
        }
        before = Some((
            params.values().map(|p| p.detach().copy()).collect(),
            adam.snapshot(),
        ));
        adam.lr = lr_at(it) * out.lr_scale;
        adam.update(params);
        done(it);
        it += 1;
    }
    Ok(out)
}

/// What [`lbfgs_with_rollback`] did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LbfgsOutcome {
    /// L-BFGS steps taken (retries not counted).
    pub steps: usize,
    /// Roll-backs after a non-finite objective.
    pub retries: usize,
    /// The factor the learning rate ended at (halved at every roll-back).
    pub lr_scale: f64,
    /// The objective's last finite value.
    pub loss: f64,
}

/// Runs up to `steps` [`Lbfgs::step`]s on `params`, stopping when the loss changes by at most
/// `1e-9` (relative) from one step to the next. When the objective is not finite during a step
/// (the closure, or the optimiser's own check, returns [`FitError::NonFinite`]), the parameters
/// are rolled back to before that step, the optimiser's memory is cleared, its learning rate is
/// halved, and the step is retried — at most [`MAX_NAN_RETRIES`] times, after which the error
/// names `what`.
pub fn lbfgs_with_rollback(
    params: &[Tensor],
    cfg: &LbfgsConfig,
    steps: usize,
    closure: &mut dyn FnMut() -> Result<f64>,
    what: &str,
) -> Result<LbfgsOutcome> {
    let mut out = LbfgsOutcome {
        steps: 0,
        retries: 0,
        lr_scale: 1.0,
        loss: f64::NAN,
    };
    let mut opt = Lbfgs::new(cfg.clone());
    let mut last = f64::NAN;
    let mut prev_loss = f64::INFINITY;
    while out.steps < steps {
        let before = flat_params(params);
        let result = opt.step(params, &mut || {
            let v = closure()?;
            if v.is_finite() {
                last = v;
            }
            Ok(v)
        });
        match result {
            Ok(_) => {}
            Err(FitError::NonFinite { value, .. }) if out.retries < MAX_NAN_RETRIES => {
                set_flat(params, &before);
                out.retries += 1;
                out.lr_scale *= 0.5;
                opt = Lbfgs::new(LbfgsConfig {
                    lr: cfg.lr * out.lr_scale,
                    ..cfg.clone()
                });
                tracing::warn!(
                    "{what}: non-finite objective {value}; rolled back, learning rate × {}",
                    out.lr_scale
                );
                continue;
            }
            Err(FitError::NonFinite { value, .. }) => {
                return Err(FitError::NonFinite {
                    what: format!("{what} (after {} roll-backs)", out.retries),
                    value,
                });
            }
            Err(e) => return Err(e),
        }
        out.steps += 1;
        out.loss = last;
        if (prev_loss - last).abs() <= 1e-9 * prev_loss.abs().max(1.0) {
            break;
        }
        prev_loss = last;
    }
    Ok(out)
}

/// Settings of [`Lbfgs`]; the defaults are torch's (PROX-D's presets set `tolerance_grad` to 1e-5
/// explicitly).
#[derive(Clone, Debug)]
pub struct LbfgsConfig {
    pub lr: f64,
    /// Iterations per [`Lbfgs::step`].
    pub max_iter: usize,
    /// Function evaluations per step (default `max_iter · 5/4`).
    pub max_eval: Option<usize>,
    pub tolerance_grad: f64,
    pub tolerance_change: f64,
    pub history_size: usize,
    /// Strong-Wolfe line search (`true`) or a fixed step `lr`.
    pub line_search: bool,
}

impl Default for LbfgsConfig {
    fn default() -> Self {
        LbfgsConfig {
            lr: 1.0,
            max_iter: 20,
            max_eval: None,
            tolerance_grad: 1e-7,
            tolerance_change: 1e-9,
            history_size: 100,
            line_search: true,
        }
    }
}

/// Limited-memory BFGS (two-loop recursion, initial Hessian scaling `sᵀy / yᵀy`) with a
/// strong-Wolfe line search (Nocedal & Wright, algorithms 3.5 and 3.6, cubic interpolation,
/// c1 = 1e-4, c2 = 0.9). The state (history, last direction and step) persists across calls to
/// [`Lbfgs::step`], as in torch.
#[derive(Debug)]
pub struct Lbfgs {
    pub cfg: LbfgsConfig,
    history: VecDeque<(Tensor, Tensor, f64)>, // (s, y, 1/yᵀs)
    prev: Option<(Tensor, f64)>,              // (direction d, step t) of the last iteration
    prev_grad: Option<Tensor>,
    h_diag: f64,
    n_iter: usize,
    /// Function evaluations in the last call to `step`.
    pub evals: usize,
}

impl Lbfgs {
    pub fn new(cfg: LbfgsConfig) -> Lbfgs {
        Lbfgs {
            cfg,
            history: VecDeque::new(),
            prev: None,
            prev_grad: None,
            h_diag: 1.0,
            n_iter: 0,
            evals: 0,
        }
    }

    /// Runs up to `max_iter` iterations. `closure` must zero the gradients of `params`, compute
    /// the loss, call `backward` and return the loss value. Returns the loss at the start of the
    /// step (as torch does) — the final loss is the closure's last value.
    pub fn step(
        &mut self,
        params: &[Tensor],
        closure: &mut dyn FnMut() -> Result<f64>,
    ) -> Result<f64> {
        let max_eval = self.cfg.max_eval.unwrap_or(self.cfg.max_iter * 5 / 4);
        let kind = params.first().map(Tensor::kind).unwrap_or(Kind::Float);
        let mut loss = eval(closure)?;
        let orig_loss = loss;
        self.evals = 1;
        let mut g = flat_grad(params, kind);
        if max_abs(&g) <= self.cfg.tolerance_grad {
            return Ok(orig_loss);
        }
        for local_iter in 0..self.cfg.max_iter {
            self.n_iter += 1;
            // direction
            let d = if self.n_iter == 1 {
                self.h_diag = 1.0;
                -&g
            } else {
                if let (Some((d_prev, t_prev)), Some(g_prev)) = (&self.prev, &self.prev_grad) {
                    let y = &g - g_prev;
                    let s = d_prev * *t_prev;
                    let ys = dot(&y, &s);
                    if ys > 1e-10 {
                        if self.history.len() == self.cfg.history_size {
                            self.history.pop_front();
                        }
                        self.h_diag = ys / dot(&y, &y);
                        self.history.push_back((s, y, 1.0 / ys));
                    }
                }
                self.two_loop(&g)
            };
            self.prev_grad = Some(g.copy());
            let prev_loss = loss;
            let t0 = if self.n_iter == 1 {
                (1.0 / g.abs().sum(kind).double_value(&[])).min(1.0) * self.cfg.lr
            } else {
                self.cfg.lr
            };
            let gtd = dot(&g, &d);
            if gtd > -self.cfg.tolerance_change {
                break;
            }
            let x0 = flat_params(params);
            let (t, new_loss, new_g, ls_evals) = if self.cfg.line_search {
                let mut phi = |t: f64| -> Result<(f64, Tensor)> {
                    set_flat(params, &(&x0 + &d * t));
                    let l = eval(closure)?;
                    Ok((l, flat_grad(params, kind)))
                };
                let (t, l, gg, n) = strong_wolfe(
                    &mut phi,
                    t0,
                    &d,
                    (loss, &g, gtd),
                    self.cfg.tolerance_change,
                    25,
                )?;
                set_flat(params, &(&x0 + &d * t));
                (t, l, gg, n)
            } else {
                set_flat(params, &(&x0 + &d * t0));
                if local_iter + 1 != self.cfg.max_iter {
                    let l = eval(closure)?;
                    (t0, l, flat_grad(params, kind), 1)
                } else {
                    (t0, loss, g.shallow_clone(), 0)
                }
            };
            self.evals += ls_evals;
            loss = new_loss;
            g = new_g;
            let step_size = max_abs(&d) * t.abs();
            self.prev = Some((d, t));
            if self.evals >= max_eval
                || max_abs(&g) <= self.cfg.tolerance_grad
                || step_size <= self.cfg.tolerance_change
                || (loss - prev_loss).abs() < self.cfg.tolerance_change
            {
                break;
            }
        }
        Ok(orig_loss)
    }

    fn two_loop(&self, g: &Tensor) -> Tensor {
        let mut q = -g;
        let mut alphas = Vec::with_capacity(self.history.len());
        for (s, y, rho) in self.history.iter().rev() {
            let a = rho * dot(s, &q);
            q -= y * a;
            alphas.push(a);
        }
        let mut r = q * self.h_diag;
        for ((s, y, rho), a) in self.history.iter().zip(alphas.iter().rev()) {
            let b = rho * dot(y, &r);
            r += s * (a - b);
        }
        r
    }
}

fn eval(closure: &mut dyn FnMut() -> Result<f64>) -> Result<f64> {
    let l = closure()?;
    if !l.is_finite() {
        return Err(FitError::NonFinite {
            what: "L-BFGS objective".into(),
            value: l,
        });
    }
    Ok(l)
}

fn dot(a: &Tensor, b: &Tensor) -> f64 {
    (a * b).sum(Kind::Double).double_value(&[])
}

fn max_abs(t: &Tensor) -> f64 {
    if t.numel() == 0 {
        0.0
    } else {
        t.abs().max().double_value(&[])
    }
}

/// All gradients, flattened and concatenated (zeros where undefined).
pub fn flat_grad(params: &[Tensor], kind: Kind) -> Tensor {
    let parts: Vec<Tensor> = params
        .iter()
        .map(|p| {
            let g = p.grad();
            if g.defined() {
                g.reshape([-1]).to_kind(kind)
            } else {
                Tensor::zeros([p.numel() as i64], (kind, p.device()))
            }
        })
        .collect();
    Tensor::cat(&parts, 0)
}

/// All parameters, flattened and concatenated (a copy).
pub fn flat_params(params: &[Tensor]) -> Tensor {
    tch::no_grad(|| {
        Tensor::cat(
            &params
                .iter()
                .map(|p| p.detach().reshape([-1]))
                .collect::<Vec<_>>(),
            0,
        )
    })
}

/// Writes a flat vector back into the parameters.
pub fn set_flat(params: &[Tensor], flat: &Tensor) {
    tch::no_grad(|| {
        let mut off = 0i64;
        for p in params {
            let n = p.numel() as i64;
            let mut p = p.shallow_clone();
            p.copy_(&flat.narrow(0, off, n).reshape(p.size()).to_kind(p.kind()));
            off += n;
        }
    });
}

/// Minimiser of the cubic interpolating (x1, f1, g1), (x2, f2, g2), clamped to the bounds.
fn cubic_interpolate(
    x1: f64,
    f1: f64,
    g1: f64,
    x2: f64,
    f2: f64,
    g2: f64,
    bounds: Option<(f64, f64)>,
) -> f64 {
    let (lo, hi) = bounds.unwrap_or(if x1 <= x2 { (x1, x2) } else { (x2, x1) });
    let d1 = g1 + g2 - 3.0 * (f1 - f2) / (x1 - x2);
    let d2_sq = d1 * d1 - g1 * g2;
    if d2_sq >= 0.0 {
        let d2 = d2_sq.sqrt();
        let x = if x1 <= x2 {
            x2 - (x2 - x1) * ((g2 + d2 - d1) / (g2 - g1 + 2.0 * d2))
        } else {
            x1 - (x1 - x2) * ((g1 + d2 - d1) / (g1 - g2 + 2.0 * d2))
        };
        if x.is_finite() {
            return x.clamp(lo, hi);
        }
    }
    (lo + hi) / 2.0
}

/// Sufficient decrease and curvature constants of the strong-Wolfe conditions (torch's).
const WOLFE_C1: f64 = 1e-4;
const WOLFE_C2: f64 = 0.9;

/// A point on the search line: step, loss, flat gradient and directional derivative.
struct LinePoint {
    t: f64,
    f: f64,
    g: Tensor,
    gtd: f64,
}

impl LinePoint {
    fn copy(&self) -> LinePoint {
        LinePoint {
            t: self.t,
            f: self.f,
            g: self.g.copy(),
            gtd: self.gtd,
        }
    }
}

/// One strong-Wolfe line search (torch.optim.LBFGS's `_strong_wolfe`): a bracketing phase, then
/// a zoom phase with cubic interpolation.
struct LineSearch<'a> {
    /// `phi(t)` sets the parameters to `x0 + t d` and returns the loss and flat gradient there.
    phi: &'a mut dyn FnMut(f64) -> Result<(f64, Tensor)>,
    d: &'a Tensor,
    /// The start (step 0).
    origin: LinePoint,
    tolerance_change: f64,
    max_ls: usize,
    evals: usize,
    iters: usize,
}

impl LineSearch<'_> {
    fn eval(&mut self, t: f64) -> Result<LinePoint> {
        let (f, g) = (self.phi)(t)?;
        self.evals += 1;
        let gtd = dot(&g, self.d);
        Ok(LinePoint { t, f, g, gtd })
    }

    fn sufficient_decrease(&self, p: &LinePoint) -> bool {
        p.f <= self.origin.f + WOLFE_C1 * p.t * self.origin.gtd
    }

    fn curvature(&self, p: &LinePoint) -> bool {
        p.gtd.abs() <= -WOLFE_C2 * self.origin.gtd
    }

    /// Steps forward from `t` until an interval holds a point satisfying the conditions: the
    /// bracket (one point when the conditions already hold, `done`) and whether it is done.
    fn bracket(&mut self, mut t: f64) -> Result<(Vec<LinePoint>, bool)> {
        let mut new = self.eval(t)?;
        let mut prev = self.origin.copy();
        loop {
            if !self.sufficient_decrease(&new) || (self.iters > 1 && new.f >= prev.f) {
                return Ok((vec![prev, new], false));
            }
            if self.curvature(&new) {
                return Ok((vec![new], true));
            }
            if new.gtd >= 0.0 {
                return Ok((vec![prev, new], false));
            }
            let (min_step, max_step) = (t + 0.01 * (t - prev.t), t * 10.0);
            t = cubic_interpolate(
                prev.t,
                prev.f,
                prev.gtd,
                t,
                new.f,
                new.gtd,
                Some((min_step, max_step)),
            );
            prev = new;
            new = self.eval(t)?;
            self.iters += 1;
            if self.iters == self.max_ls {
                return Ok((vec![self.origin.copy(), new], false));
            }
        }
    }

    /// The next step inside the bracket: the cubic interpolant's minimum, kept away from the ends.
    fn zoom_step(bracket: &[LinePoint], insuf_progress: &mut bool) -> f64 {
        let (a, b) = (&bracket[0], &bracket[1]);
        let mut t = cubic_interpolate(a.t, a.f, a.gtd, b.t, b.f, b.gtd, None);
        let (bmin, bmax) = (a.t.min(b.t), a.t.max(b.t));
        let eps = 0.1 * (bmax - bmin);
        if (bmax - t).min(t - bmin) < eps {
            if *insuf_progress || t >= bmax || t <= bmin {
                t = if (t - bmax).abs() < (t - bmin).abs() {
                    bmax - eps
                } else {
                    bmin + eps
                };
                *insuf_progress = false;
            } else {
                *insuf_progress = true;
            }
        } else {
            *insuf_progress = false;
        }
        t
    }

    /// Shrinks a two-point bracket until a point satisfies the conditions (or the search ends).
    fn zoom(&mut self, mut bracket: Vec<LinePoint>, mut done: bool) -> Result<Vec<LinePoint>> {
        let d_norm = max_abs(self.d);
        let mut insuf_progress = false;
        while !done && self.iters < self.max_ls && bracket.len() == 2 {
            let (lo, hi) = if bracket[0].f <= bracket[1].f {
                (0, 1)
            } else {
                (1, 0)
            };
            if (bracket[1].t - bracket[0].t).abs() * d_norm < self.tolerance_change {
                break;
            }
            let t = Self::zoom_step(&bracket, &mut insuf_progress);
            let new = self.eval(t)?;
            self.iters += 1;
            if !self.sufficient_decrease(&new) || new.f >= bracket[lo].f {
                bracket[hi] = new;
            } else {
                if self.curvature(&new) {
                    done = true;
                } else if new.gtd * (bracket[hi].t - bracket[lo].t) >= 0.0 {
                    bracket[hi] = bracket[lo].copy();
                }
                bracket[lo] = new;
            }
        }
        Ok(bracket)
    }
}

/// Strong-Wolfe line search along `d` from step `t` (the start: loss `f0`, gradient `g0`,
/// directional derivative `gtd0`). `phi(t)` sets the parameters to `x0 + t d` and returns the loss
/// and the flat gradient there. Returns (t, loss, gradient, evaluations); the caller sets the
/// parameters from `t`.
fn strong_wolfe(
    phi: &mut dyn FnMut(f64) -> Result<(f64, Tensor)>,
    t: f64,
    d: &Tensor,
    start: (f64, &Tensor, f64),
    tolerance_change: f64,
    max_ls: usize,
) -> Result<(f64, f64, Tensor, usize)> {
    let (f0, g0, gtd0) = start;
    let origin = LinePoint {
        t: 0.0,
        f: f0,
        g: g0.copy(),
        gtd: gtd0,
    };
    let mut ls = LineSearch {
        phi,
        d,
        origin,
        tolerance_change,
        max_ls,
        evals: 0,
        iters: 0,
    };
    let (bracket, done) = ls.bracket(t)?;
    let mut bracket = ls.zoom(bracket, done)?;
    let best = if bracket.len() == 1 || bracket[0].f <= bracket[1].f {
        0
    } else {
        1
    };
    let p = bracket.swap_remove(best);
    Ok((p.t, p.f, p.g, ls.evals))
}
