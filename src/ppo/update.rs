//! The PPO loss on one minibatch and global-norm gradient clipping.

use burn::module::{Module, ModuleVisitor, Param, ParamId};
use burn::optim::GradientsParams;
use burn::tensor::{Bool, Device, Int, Tensor, TensorData};

use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::ppo::config::PpoConfig;
use crate::ppo::dist::{entropy, masked_log_probs};
use crate::ppo::kickstart::NO_LABEL;
use crate::ppo::model::{ActorCritic, MlpActorCritic};
use crate::ppo::rollout::RolloutBuffer;

/// Call the const-generic `f::<D>(args)` for a runtime rank 1–4.
macro_rules! by_rank {
    ($r:expr, $f:ident($($a:expr),*)) => {
        match $r {
            1 => $f::<1>($($a),*),
            2 => $f::<2>($($a),*),
            3 => $f::<3>($($a),*),
            4 => $f::<4>($($a),*),
            r => panic!("parameter rank {r}"),
        }
    };
}

/// A minibatch on the CPU, flat and row-major.
#[derive(Clone, Debug, Default)]
pub struct Minibatch {
    /// Observations `[n, obs_size]`.
    pub obs: Vec<f32>,
    /// Actions `[n]`.
    pub actions: Vec<i64>,
    /// Masks `[n, n_actions]`, stored at collection time.
    pub masks: Vec<bool>,
    /// Log-probabilities at collection `[n]`.
    pub old_log_probs: Vec<f32>,
    /// Values at collection `[n]`.
    pub old_values: Vec<f32>,
    /// Advantages `[n]` (normalised by the caller if configured).
    pub advantages: Vec<f32>,
    /// Returns `[n]`.
    pub returns: Vec<f32>,
    /// The expert's action per row `[n]` when kickstarting ([`crate::ppo::kickstart`];
    /// [`NO_LABEL`] where it chose none), else empty.
    pub labels: Vec<i64>,
    /// Weight of the cross-entropy toward `labels` in the loss.
    pub label_coef: f32,
}

impl Minibatch {
    /// Rows.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

/// Normalise in place to zero mean and unit (ddof = 1, as torch's `std`) standard deviation, ε = 1e-8.
pub fn normalize(v: &mut [f32]) {
    let n = v.len() as f64;
    if n < 2.0 {
        return;
    }
    let mean = v.iter().map(|&x| x as f64).sum::<f64>() / n;
    let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let sd = var.sqrt() + 1e-8;
    for x in v {
        *x = ((*x as f64 - mean) / sd) as f32;
    }
}

/// The loss and its named terms (tensors of one element).
pub struct Loss {
    /// pg + ent_coef·entropy_loss + vf_coef·value_loss.
    pub total: Tensor<1>,
    /// Clipped surrogate loss.
    pub policy_gradient: Tensor<1>,
    /// MSE of returns and (optionally clipped) values.
    pub value: Tensor<1>,
    /// −mean entropy.
    pub entropy: Tensor<1>,
    /// mean((r − 1) − ln r).
    pub approx_kl: Tensor<1>,
    /// Fraction of |r − 1| > clip.
    pub clip_fraction: Tensor<1>,
    /// Cross-entropy toward the expert's labels (kickstarting; its weight is in `total`).
    pub kickstart: Option<Tensor<1>>,
}

/// Scalars of a [`Loss`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossStats {
    /// Total loss.
    pub loss: f64,
    /// Policy-gradient loss.
    pub policy_gradient_loss: f64,
    /// Value loss.
    pub value_loss: f64,
    /// Entropy loss.
    pub entropy_loss: f64,
    /// Approximate KL.
    pub approx_kl: f64,
    /// Clip fraction.
    pub clip_fraction: f64,
    /// Cross-entropy toward the expert's labels (0 without kickstarting).
    pub kickstart_loss: f64,
}

impl LossStats {
    /// Add `w` times every statistic of `o` (weighted sums and means of minibatches).
    pub fn add_scaled(&mut self, o: &LossStats, w: f64) {
        self.loss += w * o.loss;
        self.policy_gradient_loss += w * o.policy_gradient_loss;
        self.value_loss += w * o.value_loss;
        self.entropy_loss += w * o.entropy_loss;
        self.approx_kl += w * o.approx_kl;
        self.clip_fraction += w * o.clip_fraction;
        self.kickstart_loss += w * o.kickstart_loss;
    }
}

impl Loss {
    /// Read the scalars (one device read for all).
    pub fn stats(&self) -> LossStats {
        let mut parts = vec![
            self.total.clone().detach(),
            self.policy_gradient.clone().detach(),
            self.value.clone().detach(),
            self.entropy.clone().detach(),
            self.approx_kl.clone(),
            self.clip_fraction.clone(),
        ];
        parts.extend(self.kickstart.clone().map(|k| k.detach()));
        let v = scalars(parts);
        LossStats {
            loss: v[0] as f64,
            policy_gradient_loss: v[1] as f64,
            value_loss: v[2] as f64,
            entropy_loss: v[3] as f64,
            approx_kl: v[4] as f64,
            clip_fraction: v[5] as f64,
            kickstart_loss: v.get(6).map_or(0.0, |&k| k as f64),
        }
    }
}

/// The policy's terms of the PPO loss on a minibatch: clipped surrogate, −mean entropy,
/// approximate KL and clip fraction (tensors of one element).
pub struct PolicyTerms {
    /// Clipped surrogate loss.
    pub policy_gradient: Tensor<1>,
    /// −mean entropy.
    pub entropy: Tensor<1>,
    /// mean((r − 1) − ln r).
    pub approx_kl: Tensor<1>,
    /// Fraction of |r − 1| > clip.
    pub clip_fraction: Tensor<1>,
    /// Cross-entropy toward the minibatch's labels, when it has them.
    pub kickstart: Option<Tensor<1>>,
}

/// The mean over the rows of −log π(label | s), from the masked log-probabilities `[n, A]`; a
/// row without a label counts 0. A mean over all rows, so the blocks of a sharded gradient,
/// each weighed by its share of the rows, sum to the whole minibatch's term.
pub fn label_cross_entropy(lp_all: Tensor<2>, labels: &[i64], device: &Device) -> Tensor<1> {
    let n = labels.len();
    let idx: Vec<i64> = labels.iter().map(|&l| l.max(0)).collect();
    let none: Vec<bool> = labels.iter().map(|&l| l == NO_LABEL).collect();
    let idx = Tensor::<2, Int>::from_data(TensorData::new(idx, [n, 1]), device);
    let none = Tensor::<1, Bool>::from_data(TensorData::new(none, [n]), device);
    let lp = lp_all
        .gather(1, idx)
        .flatten::<1>(0, 1)
        .mask_fill(none, 0.0);
    lp.sum().neg().div_scalar(n as f32)
}

/// The policy's terms from its logits `[n, A]` on a minibatch.
pub fn policy_terms(
    logits: Tensor<2>,
    mb: &Minibatch,
    clip_range: f64,
    device: &Device,
) -> PolicyTerms {
    let n = mb.len();
    let na = mb.masks.len() / n;
    let valid = Tensor::<2, Bool>::from_data(TensorData::new(mb.masks.clone(), [n, na]), device);
    let actions = Tensor::<2, Int>::from_data(TensorData::new(mb.actions.clone(), [n, 1]), device);
    let f1 = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [n]), device);
    let old_lp = f1(&mb.old_log_probs);
    let adv = f1(&mb.advantages);

    let lp_all = masked_log_probs(logits, valid.clone()); // [n, A]
    let kickstart =
        (!mb.labels.is_empty()).then(|| label_cross_entropy(lp_all.clone(), &mb.labels, device));
    let lp = lp_all.clone().gather(1, actions).flatten::<1>(0, 1); // [n]
    let ent = entropy(lp_all, valid); // [n]
    let log_ratio = lp - old_lp;
    let ratio = log_ratio.clone().exp();
    let c = clip_range as f32;
    let surr1 = adv.clone() * ratio.clone();
    let surr2 = adv * ratio.clone().clamp(1.0 - c, 1.0 + c);
    let pg = surr1.min_pair(surr2).mean().neg();
    let el = ent.mean().neg();
    let ratio_d = ratio.detach();
    let approx_kl = ((ratio_d.clone() - 1.0) - log_ratio.detach()).mean();
    let clip_fraction = (ratio_d - 1.0).abs().greater_elem(c).float().mean();
    PolicyTerms {
        policy_gradient: pg,
        entropy: el,
        approx_kl,
        clip_fraction,
        kickstart,
    }
}

/// The value loss from the values `[n]` on a minibatch: MSE of the returns and the
/// (optionally clipped, `clip_range_vf`) values.
pub fn value_term(
    values: Tensor<1>,
    mb: &Minibatch,
    cfg: &PpoConfig,
    device: &Device,
) -> Tensor<1> {
    let n = mb.len();
    let f1 = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [n]), device);
    let returns = f1(&mb.returns);
    let v_pred = match cfg.clip_range_vf {
        Some(cv) => {
            let old_v = f1(&mb.old_values);
            old_v.clone() + (values - old_v).clamp(-(cv as f32), cv as f32)
        }
        None => values,
    };
    (returns - v_pred).square().mean()
}

/// The PPO loss from the network's outputs on a minibatch.
///
/// # Shapes
/// logits `[n, A]`, values `[n]`.
pub fn loss_from_outputs(
    logits: Tensor<2>,
    values: Tensor<1>,
    mb: &Minibatch,
    cfg: &PpoConfig,
    clip_range: f64,
    device: &Device,
) -> Loss {
    let pt = policy_terms(logits, mb, clip_range, device);
    let vl = value_term(values, mb, cfg, device);
    let mut total = pt.policy_gradient.clone()
        + pt.entropy.clone().mul_scalar(cfg.ent_coef as f32)
        + vl.clone().mul_scalar(cfg.vf_coef as f32);
    if let Some(k) = &pt.kickstart {
        total = total + k.clone().mul_scalar(mb.label_coef);
    }
    Loss {
        total,
        policy_gradient: pt.policy_gradient,
        value: vl,
        entropy: pt.entropy,
        approx_kl: pt.approx_kl,
        clip_fraction: pt.clip_fraction,
        kickstart: pt.kickstart,
    }
}

/// The PPO loss of `model` on a minibatch.
pub fn ppo_loss(
    model: &ActorCritic,
    mb: &Minibatch,
    cfg: &PpoConfig,
    clip_range: f64,
    device: &Device,
) -> Loss {
    let (logits, values) = model.forward(obs_tensor(mb, device));
    loss_from_outputs(logits, values, mb, cfg, clip_range, device)
}

/// The minibatch's observations as a `[n, obs_size]` tensor.
fn obs_tensor(mb: &Minibatch, device: &Device) -> Tensor<2> {
    let n = mb.len();
    let os = mb.obs.len() / n;
    Tensor::<2>::from_data(TensorData::new(mb.obs.clone(), [n, os]), device)
}

/// The values of one-element tensors (one device read for all; NaN if it fails).
fn scalars(parts: Vec<Tensor<1>>) -> Vec<f32> {
    let k = parts.len();
    Tensor::cat(parts, 0)
        .into_data()
        .try_to_vec::<f32>()
        .unwrap_or_else(|_| vec![f32::NAN; k])
}

/// Loss statistics and gradients (of `w` × the loss) of the MLP actor-critic on `mb`, its two
/// networks on two rayon tasks. They share no parameter, so the policy network's gradient is
/// that of the surrogate and entropy terms alone and the value network's that of the value
/// term alone: the same numbers, bit for bit, as one backward pass through the summed loss,
/// in about half the time on two cores.
fn split_grads(
    m: &MlpActorCritic,
    mb: &Minibatch,
    w: f32,
    ids: &[(ParamId, usize)],
    cfg: &PpoConfig,
    clip_range: f64,
    device: &Device,
) -> (LossStats, GradientsParams) {
    let (ent_coef, vf_coef) = (cfg.ent_coef as f32, cfg.vf_coef as f32);
    let ((pi, mut gp), (vl, mut gv)) = rayon::join(
        || {
            let pt = policy_terms(m.logits(obs_tensor(mb, device)), mb, clip_range, device);
            let mut loss = pt.policy_gradient.clone() + pt.entropy.clone().mul_scalar(ent_coef);
            if let Some(k) = &pt.kickstart {
                loss = loss + k.clone().mul_scalar(mb.label_coef);
            }
            let mut parts = vec![
                pt.policy_gradient.detach(),
                pt.entropy.detach(),
                pt.approx_kl,
                pt.clip_fraction,
            ];
            parts.extend(pt.kickstart.map(|k| k.detach()));
            let v = scalars(parts);
            (
                v,
                GradientsParams::from_grads(loss.mul_scalar(w).backward(), &m.pi),
            )
        },
        || {
            let values = m.value(obs_tensor(mb, device));
            let vl = value_term(values, mb, cfg, device);
            let v = scalars(vec![vl.clone().detach()])[0];
            let loss = vl.mul_scalar(vf_coef).mul_scalar(w);
            (v, GradientsParams::from_grads(loss.backward(), &m.vf))
        },
    );
    // the value network's gradients join the policy network's (ids absent from `gv` are skipped)
    for &(id, r) in ids {
        by_rank!(r, add_grad(&mut gp, &mut gv, id));
    }
    let (pg, el) = (pi[0], pi[1]);
    // the total as the summed tensor computes it, in f32: (pg + el·c_e) + vl·c_v (+ ks·c_k)
    let mut total = (pg + el * ent_coef) + vl * vf_coef;
    let kickstart_loss = pi.get(4).copied();
    if let Some(k) = kickstart_loss {
        total += k * mb.label_coef;
    }
    let st = LossStats {
        loss: total as f64,
        policy_gradient_loss: pg as f64,
        value_loss: vl as f64,
        entropy_loss: el as f64,
        approx_kl: pi[2] as f64,
        clip_fraction: pi[3] as f64,
        kickstart_loss: kickstart_loss.map_or(0.0, f64::from),
    };
    (st, gp)
}

/// Ids and ranks of a module's float parameters.
#[derive(Default)]
pub struct ParamIds(pub Vec<(ParamId, usize)>);

impl ModuleVisitor for ParamIds {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.0.push((param.id, D));
    }
}

/// Ids and ranks of `module`'s float parameters.
pub fn param_ids<M: Module>(module: &M) -> Vec<(ParamId, usize)> {
    let mut v = ParamIds::default();
    module.visit(&mut v);
    v.0
}

impl Minibatch {
    /// Rows `r` as their own minibatch (advantages as they are: normalise first).
    pub fn rows(&self, r: std::ops::Range<usize>) -> Minibatch {
        let n = self.len();
        let os = self.obs.len() / n;
        let na = self.masks.len() / n;
        Minibatch {
            obs: self.obs[r.start * os..r.end * os].to_vec(),
            actions: self.actions[r.clone()].to_vec(),
            masks: self.masks[r.start * na..r.end * na].to_vec(),
            old_log_probs: self.old_log_probs[r.clone()].to_vec(),
            old_values: self.old_values[r.clone()].to_vec(),
            advantages: self.advantages[r.clone()].to_vec(),
            returns: self.returns[r.clone()].to_vec(),
            labels: if self.labels.is_empty() {
                Vec::new()
            } else {
                self.labels[r].to_vec()
            },
            label_coef: self.label_coef,
        }
    }
}

fn add_grad<const D: usize>(into: &mut GradientsParams, from: &mut GradientsParams, id: ParamId) {
    if let Some(b) = from.remove::<D>(id) {
        let sum = match into.remove::<D>(id) {
            Some(a) => a + b,
            None => b,
        };
        into.register(id, sum);
    }
}

/// Loss statistics and parameter gradients of the PPO loss on `mb`, computed over `shards`
/// contiguous row blocks at once (rayon), each on its own autodiff replica of `model` (same
/// parameter ids, separate graphs). Every loss term is a mean over rows, so block `k` of `n_k`
/// rows is weighted by `n_k / n` and the summed gradients equal the whole minibatch's, up to
/// float summation order. The split depends only on `mb.len()` and `shards`, never on the
/// thread count, so runs stay reproducible across machines. Within a block, the MLP's policy
/// and value networks are differentiated on two tasks at once (they share no parameter; the
/// gradients equal one backward pass through the summed loss bit for bit). Normalise
/// advantages before.
pub fn sharded_grads(
    model: &ActorCritic,
    mb: &Minibatch,
    shards: usize,
    ids: &[(ParamId, usize)],
    cfg: &PpoConfig,
    clip_range: f64,
    device: &Device,
) -> (LossStats, GradientsParams) {
    let n = mb.len();
    let shards = shards.clamp(1, n.max(1));
    let one = |m: &ActorCritic, part: &Minibatch| {
        let w = part.len() as f32 / n as f32;
        if let ActorCritic::Mlp(mlp) = m {
            let (st, g) = split_grads(mlp, part, w, ids, cfg, clip_range, device);
            return (st, g, w as f64);
        }
        let loss = ppo_loss(m, part, cfg, clip_range, device);
        let st = loss.stats();
        let grads = loss.total.mul_scalar(w).backward();
        (st, GradientsParams::from_grads(grads, m), w as f64)
    };
    let (outs, g) = shard_blocks(model, n, shards, ids, |m, r| {
        // one block is the whole minibatch: no copy of its rows
        let (st, g, w) = if r.len() == n {
            one(m, mb)
        } else {
            one(m, &mb.rows(r))
        };
        ((st, w), g)
    });
    let mut st = LossStats::default();
    for (s, w) in &outs {
        st.add_scaled(s, *w);
    }
    (st, g)
}

/// The gradients of a loss computed over `shards` contiguous blocks of `n` rows at once
/// (rayon), block `k` by `one(replica, rows)` on its own autodiff replica of `model` (block 0 on
/// `model` itself; same parameter ids, separate graphs), summed in block order; with each
/// block's figures. `one` weighs its block's loss by the block's share of the whole (a mean
/// over rows: `n_k / n`), so the sum is the whole loss's gradient up to float summation order.
/// The split depends only on `n` and `shards`, never on the thread count.
pub fn shard_blocks<S: Send>(
    model: &ActorCritic,
    n: usize,
    shards: usize,
    ids: &[(ParamId, usize)],
    one: impl Fn(&ActorCritic, std::ops::Range<usize>) -> (S, GradientsParams) + Sync,
) -> (Vec<S>, GradientsParams) {
    let shards = shards.clamp(1, n.max(1));
    let bounds: Vec<std::ops::Range<usize>> = (0..shards)
        .map(|k| k * n / shards..(k + 1) * n / shards)
        .collect();
    let replicas: Vec<ActorCritic> = (1..shards).map(|_| model.valid().train()).collect();
    use rayon::prelude::*;
    let outs: Vec<(S, GradientsParams)> = bounds
        .into_par_iter()
        .enumerate()
        .map(|(k, r)| one(if k == 0 { model } else { &replicas[k - 1] }, r))
        .collect();
    let mut figures = Vec::with_capacity(outs.len());
    let mut grads = outs.into_iter();
    let (first, mut acc) = grads.next().expect("at least one block");
    figures.push(first);
    for (f, mut g) in grads {
        for &(id, r) in ids {
            by_rank!(r, add_grad(&mut acc, &mut g, id));
        }
        figures.push(f);
    }
    (figures, acc)
}

/// Check after an update that every parameter of `model` is finite.
///
/// # Errors
/// [`Error::NonFinite`] at `step` (the caller's count: environment steps, rounds) otherwise.
pub fn ensure_finite(model: &ActorCritic, step: u64) -> Result<()> {
    match model.first_non_finite() {
        Some(_) => Err(Error::NonFinite {
            step,
            message: "a network parameter is NaN or infinite".into(),
        }),
        None => Ok(()),
    }
}

/// What one PPO update did.
#[derive(Clone, Debug, Default)]
pub struct UpdateStats {
    /// Mean loss statistics of the minibatches stepped.
    pub mean: LossStats,
    /// Mean approximate KL of every minibatch evaluated (the one that stopped early included).
    pub approx_kl: f64,
    /// Minibatch gradient steps taken.
    pub gradient_steps: u64,
}

/// One PPO update of `model` on `buf`: `n_epochs` passes over minibatches of `batch_size`
/// shuffled rows (shuffled with `rng`), each gradient computed in `shards` blocks, clipped to
/// `max_grad_norm` and stepped by `optim` at learning rate `lr`; an epoch stops early when a
/// minibatch's KL exceeds 1.5 × `target_kl` (SB3's rule). `step` only names the point of a
/// non-finite loss in the error.
///
/// # Errors
/// [`Error::NonFinite`] when a loss or, after the update, a parameter is NaN or infinite.
#[allow(clippy::too_many_arguments)]
pub fn ppo_update(
    mut model: ActorCritic,
    optim: &mut burn::optim::ModuleOptimizer,
    buf: &RolloutBuffer,
    rng: &mut ChaCha8Rng,
    (p, shards, lr): (&PpoConfig, usize, f64),
    ids: &[(ParamId, usize)],
    device: &Device,
    step: u64,
) -> Result<(ActorCritic, UpdateStats)> {
    let mut sum = LossStats::default();
    let mut stepped = 0u64;
    let mut kls = Vec::new();
    let mut idx: Vec<usize> = (0..buf.len()).collect();
    'epochs: for _ in 0..p.n_epochs {
        idx.shuffle(rng);
        for chunk in idx.chunks(p.batch_size) {
            let mb = buf.minibatch(chunk, p.normalize_advantage);
            let (st, mut gp) = sharded_grads(&model, &mb, shards, ids, p, p.clip_range, device);
            if !st.loss.is_finite() {
                return Err(Error::NonFinite {
                    step,
                    message: format!("loss = {}", st.loss),
                });
            }
            kls.push(st.approx_kl);
            if let Some(tk) = p.target_kl
                && st.approx_kl > 1.5 * tk
            {
                break 'epochs;
            }
            clip_global_norm(&mut gp, ids, p.max_grad_norm);
            model = optim.step(lr, model, gp);
            stepped += 1;
            sum.add_scaled(&st, 1.0);
        }
    }
    ensure_finite(&model, step)?;
    let k = stepped.max(1) as f64;
    let mean = LossStats {
        loss: sum.loss / k,
        policy_gradient_loss: sum.policy_gradient_loss / k,
        value_loss: sum.value_loss / k,
        entropy_loss: sum.entropy_loss / k,
        approx_kl: sum.approx_kl / k,
        clip_fraction: sum.clip_fraction / k,
        kickstart_loss: sum.kickstart_loss / k,
    };
    let approx_kl = kls.iter().sum::<f64>() / kls.len().max(1) as f64;
    Ok((
        model,
        UpdateStats {
            mean,
            approx_kl,
            gradient_steps: stepped,
        },
    ))
}

fn sq_norm<const D: usize>(g: &GradientsParams, id: ParamId) -> Option<Tensor<1>> {
    g.get::<D>(id).map(|t| t.square().sum())
}

fn scale<const D: usize>(g: &mut GradientsParams, id: ParamId, c: f32) {
    if let Some(t) = g.remove::<D>(id) {
        g.register(id, t.mul_scalar(c));
    }
}

/// Clip the gradients to a global L2 norm of `max_norm` (as `torch.nn.utils.clip_grad_norm_`:
/// scale by max_norm / (norm + 1e-6) when that is below 1). burn's own `GradientClipping::Norm`
/// clips each tensor separately, which is not what PPO specifies. Returns the norm before clipping.
///
/// # Panics
/// For parameters of rank other than 1–4.
pub fn clip_global_norm(
    grads: &mut GradientsParams,
    ids: &[(ParamId, usize)],
    max_norm: f64,
) -> f64 {
    let parts: Vec<Tensor<1>> = ids
        .iter()
        .filter_map(|&(id, r)| by_rank!(r, sq_norm(grads, id)))
        .collect();
    let total = if parts.is_empty() {
        0.0
    } else {
        let sum = Tensor::cat(parts, 0).sum();
        sum.into_data()
            .try_to_vec::<f32>()
            .map_or(f64::NAN, |v| (v[0] as f64).sqrt())
    };
    let coef = max_norm / (total + 1e-6);
    if coef < 1.0 {
        for &(id, r) in ids {
            by_rank!(r, scale(grads, id, coef as f32));
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dev() -> Device {
        crate::ppo::default_device()
    }

    #[test]
    fn loss_terms_match_a_hand_computation() {
        let d = dev();
        // two rows, three actions; row 1 has action 2 masked
        let logits = Tensor::<2>::from_data(
            TensorData::new(vec![0.0f32, 1.0, 2.0, 1.0, 0.0, 9.0], [2, 3]),
            &d,
        );
        let values = Tensor::<1>::from_data(TensorData::new(vec![0.5f32, -0.5], [2]), &d);
        let mb = Minibatch {
            obs: vec![],
            actions: vec![2, 0],
            masks: vec![true, true, true, true, true, false],
            old_log_probs: vec![-0.5, -0.2],
            old_values: vec![0.0, 0.0],
            advantages: vec![1.0, -2.0],
            returns: vec![1.5, 0.5],
            ..Default::default()
        };
        let cfg = PpoConfig {
            ent_coef: 0.01,
            vf_coef: 0.5,
            ..Default::default()
        };
        let l = loss_from_outputs(logits, values, &mb, &cfg, 0.2, &d).stats();
        // by hand
        let lse0 = (1f64 + 1f64.exp() + 2f64.exp()).ln();
        let lp0 = 2.0 - lse0;
        let lse1 = (1f64.exp() + 1.0).ln();
        let lp1 = 1.0 - lse1;
        let r0 = (lp0 + 0.5).exp();
        let r1 = (lp1 + 0.2).exp();
        let s = |a: f64, r: f64| (a * r).min(a * r.clamp(0.8, 1.2));
        let pg = -(s(1.0, r0) + s(-2.0, r1)) / 2.0;
        let vl = ((1.5f64 - 0.5).powi(2) + (0.5f64 + 0.5).powi(2)) / 2.0;
        let h0: f64 = -[0.0, 1.0, 2.0]
            .iter()
            .map(|&x: &f64| {
                let p = (x - lse0).exp();
                p * (x - lse0)
            })
            .sum::<f64>();
        let h1: f64 = -[1.0, 0.0]
            .iter()
            .map(|&x: &f64| {
                let p = (x - lse1).exp();
                p * (x - lse1)
            })
            .sum::<f64>();
        let el = -(h0 + h1) / 2.0;
        let kl = ((r0 - 1.0 - (lp0 + 0.5)) + (r1 - 1.0 - (lp1 + 0.2))) / 2.0;
        let cf = (((r0 - 1.0).abs() > 0.2) as u8 + ((r1 - 1.0).abs() > 0.2) as u8) as f64 / 2.0;
        let close = |a: f64, b: f64, w: &str| assert!((a - b).abs() < 1e-5, "{w}: {a} vs {b}");
        close(l.policy_gradient_loss, pg, "pg");
        close(l.value_loss, vl, "value");
        close(l.entropy_loss, el, "entropy");
        close(l.loss, pg + 0.01 * el + 0.5 * vl, "total");
        close(l.approx_kl, kl, "kl");
        close(l.clip_fraction, cf, "clip fraction");
        assert_eq!(l.kickstart_loss, 0.0);

        // kickstarting: row 0 labelled with action 1, row 1 without a label (it counts 0),
        // weight 0.5 in the total
        let logits = Tensor::<2>::from_data(
            TensorData::new(vec![0.0f32, 1.0, 2.0, 1.0, 0.0, 9.0], [2, 3]),
            &d,
        );
        let values = Tensor::<1>::from_data(TensorData::new(vec![0.5f32, -0.5], [2]), &d);
        let kicked = Minibatch {
            labels: vec![1, NO_LABEL],
            label_coef: 0.5,
            ..mb.clone()
        };
        let k = loss_from_outputs(logits, values, &kicked, &cfg, 0.2, &d).stats();
        let ce = -(1.0 - lse0) / 2.0;
        close(k.kickstart_loss, ce, "kickstart cross-entropy");
        close(
            k.loss,
            pg + 0.01 * el + 0.5 * vl + 0.5 * ce,
            "kickstarted total",
        );
        close(k.policy_gradient_loss, pg, "pg unchanged");
        // both rows labelled: the mean over the two (row 1's label 1 is valid there)
        let both = Minibatch {
            labels: vec![1, 1],
            ..kicked
        };
        let lp = masked_log_probs(
            Tensor::<2>::from_data(
                TensorData::new(vec![0.0f32, 1.0, 2.0, 1.0, 0.0, 9.0], [2, 3]),
                &d,
            ),
            Tensor::<2, Bool>::from_data(TensorData::new(both.masks.clone(), [2, 3]), &d),
        );
        let v: f32 = label_cross_entropy(lp, &both.labels, &d).into_scalar();
        let v = v as f64;
        close(v, (-(1.0 - lse0) - (0.0 - lse1)) / 2.0, "two labels");
    }

    #[test]
    fn global_norm_clipping_by_hand() {
        let d = dev().autodiff();
        let a = Tensor::<1>::from_data(TensorData::new(vec![1.0f32, 2.0], [2]), &d).require_grad();
        let b = Tensor::<2>::from_data(TensorData::new(vec![1.0f32; 4], [2, 2]), &d).require_grad();
        // loss = 3·sum(a) + 2·sum(b): grads are all 3 (a) and all 2 (b); global norm sqrt(2·9 + 4·4) = sqrt(34)
        let loss = a.clone().sum().mul_scalar(3.0) + b.clone().sum().mul_scalar(2.0);
        let g = loss.backward();
        let (pa, pb) = (Param::from_tensor(a.clone()), Param::from_tensor(b.clone()));
        let mut gp = GradientsParams::new();
        gp.register(pa.id, a.grad(&g).unwrap());
        gp.register(pb.id, b.grad(&g).unwrap());
        let ids = vec![(pa.id, 1), (pb.id, 2)];
        let norm = clip_global_norm(&mut gp, &ids, 0.5);
        assert!((norm - 34f64.sqrt()).abs() < 1e-5);
        let c = 0.5 / (34f64.sqrt() + 1e-6);
        let ga: Vec<f32> = gp
            .get::<1>(pa.id)
            .unwrap()
            .into_data()
            .try_to_vec()
            .unwrap();
        let gb: Vec<f32> = gp
            .get::<2>(pb.id)
            .unwrap()
            .into_data()
            .try_to_vec()
            .unwrap();
        assert!(ga.iter().all(|&x| (x as f64 - 3.0 * c).abs() < 1e-6));
        assert!(gb.iter().all(|&x| (x as f64 - 2.0 * c).abs() < 1e-6));
        // the clipped global norm is max_norm
        let n2: f64 = ga
            .iter()
            .chain(&gb)
            .map(|&x| (x as f64).powi(2))
            .sum::<f64>();
        assert!((n2.sqrt() - 0.5).abs() < 1e-5);
        // below the threshold nothing changes
        let mut gp2 = GradientsParams::new();
        gp2.register(pa.id, a.grad(&g).unwrap());
        clip_global_norm(&mut gp2, &ids[..1], 100.0);
        let ga2: Vec<f32> = gp2
            .get::<1>(pa.id)
            .unwrap()
            .into_data()
            .try_to_vec()
            .unwrap();
        assert_eq!(ga2, vec![3.0, 3.0]);
    }

    #[test]
    fn normalize_uses_ddof_one() {
        let mut v = vec![1.0f32, 2.0, 3.0];
        normalize(&mut v);
        assert!((v[0] + 1.0).abs() < 1e-6 && v[1].abs() < 1e-6 && (v[2] - 1.0).abs() < 1e-6);
    }

    /// A minibatch of `n` random rows for the 50-debris MLP (odd masks, normalised advantages).
    fn random_minibatch(n: usize, rng: &mut rand_chacha::ChaCha8Rng) -> Minibatch {
        use rand::Rng;
        let (os, na) = (626usize, 51usize);
        let mut mb = Minibatch {
            obs: (0..n * os).map(|_| rng.random::<f32>()).collect(),
            actions: (0..n).map(|i| (i % na) as i64).collect(),
            masks: (0..n * na)
                .map(|j| j % na == (j / na) % na || j % 3 != 0)
                .collect(),
            old_log_probs: (0..n).map(|_| -3.0 - rng.random::<f32>()).collect(),
            old_values: (0..n).map(|_| rng.random::<f32>()).collect(),
            advantages: (0..n).map(|_| rng.random::<f32>() - 0.5).collect(),
            returns: (0..n).map(|_| rng.random::<f32>()).collect(),
            ..Default::default()
        };
        normalize(&mut mb.advantages);
        mb
    }

    fn grad_vec(g: &GradientsParams, id: ParamId, r: usize) -> Vec<f32> {
        fn get<const D: usize>(g: &GradientsParams, id: ParamId) -> Vec<f32> {
            g.get::<D>(id)
                .unwrap()
                .into_data()
                .try_to_vec::<f32>()
                .unwrap()
        }
        by_rank!(r, get(g, id))
    }

    #[test]
    fn the_mlp_split_equals_one_backward_pass_through_the_summed_loss() {
        use crate::ppo::config::{PolicyConfig, RowOrder};
        use rand::SeedableRng;
        let d = dev().autodiff();
        // the env's row order and the cost order (rows sorted inside both networks)
        for row_order in [RowOrder::Given, RowOrder::Cost] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
            let pc = PolicyConfig {
                row_order,
                ..Default::default()
            };
            let model = ActorCritic::new(&pc, 50, &mut rng, &d).unwrap();
            assert!(matches!(model, ActorCritic::Mlp(_)));
            let mb = random_minibatch(24, &mut rng);
            let ids = param_ids(&model);
            assert_eq!(
                ids.len(),
                12,
                "weight and bias of 3 layers in each of 2 networks"
            );
            for clip_vf in [None, Some(0.3)] {
                let cfg = PpoConfig {
                    ent_coef: 0.01,
                    vf_coef: 0.7,
                    clip_range_vf: clip_vf,
                    ..Default::default()
                };
                // the reference: the summed loss of both networks, one backward pass
                let loss = ppo_loss(&model, &mb, &cfg, 0.2, &d);
                let want = loss.stats();
                let g_ref = GradientsParams::from_grads(loss.total.backward(), &model);
                let (got, g) = sharded_grads(&model, &mb, 1, &ids, &cfg, 0.2, &d);
                assert_eq!(got, want, "loss statistics, clip_range_vf {clip_vf:?}");
                for &(id, r) in &ids {
                    assert_eq!(
                        grad_vec(&g, id, r),
                        grad_vec(&g_ref, id, r),
                        "parameter {id:?}, {row_order:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn sharded_gradients_equal_the_whole_minibatch_gradient() {
        use crate::ppo::config::PolicyConfig;
        use rand::SeedableRng;
        let d = dev().autodiff();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let model = ActorCritic::new(&PolicyConfig::default(), 50, &mut rng, &d).unwrap();
        let plain = random_minibatch(37, &mut rng); // odd n: unequal blocks
        // the same rows kickstarted: each row's first valid action as its label, row 5 without
        let na = plain.masks.len() / plain.len();
        let labels = (0..plain.len())
            .map(|i| match i {
                5 => NO_LABEL,
                _ => plain.masks[i * na..(i + 1) * na]
                    .iter()
                    .position(|&v| v)
                    .unwrap() as i64,
            })
            .collect();
        let kicked = Minibatch {
            labels,
            label_coef: 0.7,
            ..plain.clone()
        };
        let cfg = PpoConfig {
            ent_coef: 0.01,
            ..Default::default()
        };
        let ids = param_ids(&model);
        for mb in [plain, kicked] {
            let (s1, g1) = sharded_grads(&model, &mb, 1, &ids, &cfg, 0.2, &d);
            assert_eq!(s1.kickstart_loss > 0.0, !mb.labels.is_empty());
            for shards in [2usize, 3] {
                let (s2, g2) = sharded_grads(&model, &mb, shards, &ids, &cfg, 0.2, &d);
                for (a, b) in [
                    (s1.loss, s2.loss),
                    (s1.policy_gradient_loss, s2.policy_gradient_loss),
                    (s1.value_loss, s2.value_loss),
                    (s1.entropy_loss, s2.entropy_loss),
                    (s1.approx_kl, s2.approx_kl),
                    (s1.clip_fraction, s2.clip_fraction),
                    (s1.kickstart_loss, s2.kickstart_loss),
                ] {
                    assert!((a - b).abs() < 1e-5, "{shards} shards: {a} vs {b}");
                }
                for &(id, r) in &ids {
                    let (a, b) = (grad_vec(&g1, id, r), grad_vec(&g2, id, r));
                    let scale = a.iter().fold(1e-6f32, |m, x| m.max(x.abs()));
                    for (x, y) in a.iter().zip(&b) {
                        assert!((x - y).abs() <= 1e-4 * scale, "{shards} shards: {x} vs {y}");
                    }
                }
            }
        }
    }
}
