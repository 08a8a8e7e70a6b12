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

/// Settings of [`Lbfgs`] (torch's defaults).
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
                    loss,
                    &g,
                    gtd,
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
            q = q - y * a;
            alphas.push(a);
        }
        let mut r = q * self.h_diag;
        for ((s, y, rho), a) in self.history.iter().zip(alphas.iter().rev()) {
            let b = rho * dot(y, &r);
            r = r + s * (a - b);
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

/// Strong-Wolfe line search along `d` from step `t`. `phi(t)` sets the parameters to `x0 + t d`
/// and returns the loss and the flat gradient there. Returns (t, loss, gradient, evaluations).
#[allow(clippy::too_many_arguments)]
fn strong_wolfe(
    phi: &mut dyn FnMut(f64) -> Result<(f64, Tensor)>,
    mut t: f64,
    d: &Tensor,
    f0: f64,
    g0: &Tensor,
    gtd0: f64,
    tolerance_change: f64,
    max_ls: usize,
) -> Result<(f64, f64, Tensor, usize)> {
    const C1: f64 = 1e-4;
    const C2: f64 = 0.9;
    let d_norm = max_abs(d);
    let mut evals = 0;
    // the loss, gradient and directional derivative at step t
    let mut eval_at = |t: f64, evals: &mut usize| -> Result<(f64, Tensor, f64)> {
        let (f, g) = phi(t)?;
        *evals += 1;
        let gtd = dot(&g, d);
        Ok((f, g, gtd))
    };
    let (mut f_new, mut g_new, mut gtd_new) = eval_at(t, &mut evals)?;
    let (mut t_prev, mut f_prev, mut g_prev, mut gtd_prev) = (0.0, f0, g0.copy(), gtd0);
    let mut done = false;
    let mut iters = 0;
    // bracketing phase
    let mut bracket: Vec<(f64, f64, Tensor, f64)>; // (t, f, g, gtd)
    loop {
        if f_new > f0 + C1 * t * gtd0 || (iters > 1 && f_new >= f_prev) {
            bracket = vec![
                (t_prev, f_prev, g_prev, gtd_prev),
                (t, f_new, g_new.copy(), gtd_new),
            ];
            break;
        }
        if gtd_new.abs() <= -C2 * gtd0 {
            bracket = vec![(t, f_new, g_new.copy(), gtd_new)];
            done = true;
            break;
        }
        if gtd_new >= 0.0 {
            bracket = vec![
                (t_prev, f_prev, g_prev, gtd_prev),
                (t, f_new, g_new.copy(), gtd_new),
            ];
            break;
        }
        let min_step = t + 0.01 * (t - t_prev);
        let max_step = t * 10.0;
        let tmp = t;
        t = cubic_interpolate(
            t_prev,
            f_prev,
            gtd_prev,
            t,
            f_new,
            gtd_new,
            Some((min_step, max_step)),
        );
        t_prev = tmp;
        f_prev = f_new;
        g_prev = g_new.copy();
        gtd_prev = gtd_new;
        (f_new, g_new, gtd_new) = eval_at(t, &mut evals)?;
        iters += 1;
        if iters == max_ls {
            bracket = vec![
                (0.0, f0, g0.copy(), gtd0),
                (t, f_new, g_new.copy(), gtd_new),
            ];
            break;
        }
    }
    // zoom phase
    let mut insuf_progress = false;
    while !done && iters < max_ls && bracket.len() == 2 {
        let (lo_i, hi_i) = if bracket[0].1 <= bracket[1].1 {
            (0, 1)
        } else {
            (1, 0)
        };
        if (bracket[1].0 - bracket[0].0).abs() * d_norm < tolerance_change {
            break;
        }
        t = cubic_interpolate(
            bracket[0].0,
            bracket[0].1,
            bracket[0].3,
            bracket[1].0,
            bracket[1].1,
            bracket[1].3,
            None,
        );
        // keep t away from the bracket ends
        let (bmin, bmax) = (
            bracket[0].0.min(bracket[1].0),
            bracket[0].0.max(bracket[1].0),
        );
        let eps = 0.1 * (bmax - bmin);
        if (bmax - t).min(t - bmin) < eps {
            if insuf_progress || t >= bmax || t <= bmin {
                t = if (t - bmax).abs() < (t - bmin).abs() {
                    bmax - eps
                } else {
                    bmin + eps
                };
                insuf_progress = false;
            } else {
                insuf_progress = true;
            }
        } else {
            insuf_progress = false;
        }
        (f_new, g_new, gtd_new) = eval_at(t, &mut evals)?;
        iters += 1;
        if f_new > f0 + C1 * t * gtd0 || f_new >= bracket[lo_i].1 {
            bracket[hi_i] = (t, f_new, g_new.copy(), gtd_new);
        } else {
            if gtd_new.abs() <= -C2 * gtd0 {
                done = true;
            } else if gtd_new * (bracket[hi_i].0 - bracket[lo_i].0) >= 0.0 {
                bracket[hi_i] = (
                    bracket[lo_i].0,
                    bracket[lo_i].1,
                    bracket[lo_i].2.copy(),
                    bracket[lo_i].3,
                );
            }
            bracket[lo_i] = (t, f_new, g_new.copy(), gtd_new);
        }
    }
    let best = if bracket.len() == 1 {
        0
    } else if bracket[0].1 <= bracket[1].1 {
        0
    } else {
        1
    };
    let (t, f, g, _) = bracket.swap_remove(best);
    // the parameters must be at the returned step: the caller sets them from `t`
    Ok((t, f, g, evals))
}
