//! Inference on the host without burn: the same networks as [`ActorCritic`], their weights
//! copied into plain vectors, forward passes as loops over slices.
//!
//! Acting and search evaluate one observation, or a few dozen, at a time. At those sizes a
//! burn forward pass is mostly per-operation overhead (a tensor allocated, dispatched and read
//! back for each of its ~15 operations), not arithmetic: the object-wise network's 0.26 M
//! multiply-accumulates per observation take tens of microseconds as loops, and a burn pass of
//! one observation several times that. Training keeps burn's forward (its rollouts and
//! held-out evaluations are part of a run's bit-for-bit record); planners, the evaluator and the
//! Python package act through [`HostNet`].
//!
//! The values equal burn's up to the summation order of the matrix products (tested to 1e-5
//! on environment observations for every architecture): an argmax can differ only where two
//! logits tie to that precision.

use burn::nn::Linear;

use crate::env::ObsLayout;
use crate::planner::valid_actions;
use crate::ppo::act::tanh_f32;
use crate::ppo::model::{
    ActorCritic, Mlp, N_GLOBAL, ObjectwiseActorCritic, sort_rows_host, unsort_logits_host,
};

/// Output columns per register tile of [`matmul_into`] (two AVX2 vectors).
const TILE: usize = 16;
/// Rows per block of [`matmul_into`]: each weight load serves this many rows.
const ROWS: usize = 4;

avx2_or_plain! {
    /// `y[r, :] = Σ_i x[r, i] · w[i, :]` for every row `r` of `x` (`[rows, d_in]`), `w`
    /// `[d_in, d_out]` row-major; `y` (`[rows, d_out]`) is overwritten. Each output is summed
    /// over `i` in order (the same value as the plain triple loop, tested), in register tiles
    /// of [`ROWS`] rows × [`TILE`] columns.
    fn matmul_into(x: &[f32], w: &[f32], d_in: usize, d_out: usize, y: &mut [f32]) {
        let rows = x.len() / d_in;
        let full = d_out / TILE * TILE;
        let mut r = 0;
        while r < rows {
            let nr = (rows - r).min(ROWS);
            let xs = &x[r * d_in..(r + nr) * d_in];
            let mut t = 0;
            while t < full {
                let mut acc = [[0f32; TILE]; ROWS];
                if nr == ROWS {
                    let (x01, x23) = xs.split_at(2 * d_in);
                    let (x0, x1) = x01.split_at(d_in);
                    let (x2, x3) = x23.split_at(d_in);
                    let cols = x0.iter().zip(x1).zip(x2).zip(x3);
                    for ((((&a0, &a1), &a2), &a3), wrow) in cols.zip(w.chunks_exact(d_out)) {
                        let wt: &[f32; TILE] = wrow[t..t + TILE].try_into().expect("a whole tile");
                        for (a, xv) in acc.iter_mut().zip([a0, a1, a2, a3]) {
                            for (c, &wv) in a.iter_mut().zip(wt) {
                                *c += xv * wv;
                            }
                        }
                    }
                } else {
                    for (i, wrow) in w.chunks_exact(d_out).enumerate() {
                        let wt: &[f32; TILE] = wrow[t..t + TILE].try_into().expect("a whole tile");
                        for (q, a) in acc.iter_mut().enumerate().take(nr) {
                            let xv = xs[q * d_in + i];
                            for (c, &wv) in a.iter_mut().zip(wt) {
                                *c += xv * wv;
                            }
                        }
                    }
                }
                for (q, a) in acc.iter().enumerate().take(nr) {
                    y[(r + q) * d_out + t..(r + q) * d_out + t + TILE].copy_from_slice(a);
                }
                t += TILE;
            }
            for q in 0..nr {
                for o in full..d_out {
                    let mut c = 0f32;
                    for i in 0..d_in {
                        c += xs[q * d_in + i] * w[i * d_out + o];
                    }
                    y[(r + q) * d_out + o] = c;
                }
            }
            r += nr;
        }
    }
}

/// e^x for one f32 (Cephes' `expf`: x = k·ln 2 + r with |r| ≤ ln 2 / 2, a degree-7
/// polynomial in r, scaled by 2^k), within 2 ulp of libm's on the range softmax uses (tested);
/// branch-free so that the softmax loop vectorises. Clamped to e^±87 (softmax's arguments are
/// ≤ 0; e^−87 is as good as 0 beside the row's maximum, e^0).
#[inline]
#[allow(clippy::excessive_precision)] // the published coefficients, as printed
fn exp_f32(x: f32) -> f32 {
    // adding and subtracting 1.5·2²³ rounds to the nearest integer, in any build
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 87.0);
    let k = (x * std::f32::consts::LOG2_E + ROUND) - ROUND;
    let r = x - k * 0.693_359_375 - k * -2.121_944_4e-4;
    let p = r * 1.987_569_1e-4 + 1.398_199_9e-3;
    let p = r * p + 8.333_452e-3;
    let p = r * p + 4.166_579_6e-2;
    let p = r * p + 0.166_666_65;
    let p = r * p + 0.5;
    let y = p * r * r + r + 1.0;
    y * f32::from_bits(((k as i32 + 127) << 23) as u32)
}

/// A linear layer's weights on the host.
#[derive(Debug, Clone)]
struct Dense {
    /// `[d_in, d_out]`, row-major (burn's layout).
    w: Vec<f32>,
    b: Option<Vec<f32>>,
    d_in: usize,
    d_out: usize,
}

fn host_vec<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .try_into_vec::<f32>()
        .expect("f32 parameters")
}

impl Dense {
    fn new(l: &Linear) -> Self {
        let [d_in, d_out] = l.weight.dims();
        Dense {
            w: host_vec(l.weight.val()),
            b: l.bias.as_ref().map(|b| host_vec(b.val())),
            d_in,
            d_out,
        }
    }

    /// `y = x·W + b` for `x.len() / d_in` rows; `y` is resized.
    fn forward(&self, x: &[f32], y: &mut Vec<f32>) {
        let rows = x.len() / self.d_in;
        y.resize(rows * self.d_out, 0.0);
        matmul_into(x, &self.w, self.d_in, self.d_out, y);
        if let Some(b) = &self.b {
            for yr in y.chunks_exact_mut(self.d_out) {
                for (a, &c) in yr.iter_mut().zip(b) {
                    *a += c;
                }
            }
        }
    }
}

/// The activation between layers.
#[derive(Debug, Clone, Copy)]
enum Act {
    Relu,
    Tanh,
}

impl Act {
    fn apply(self, x: &mut [f32]) {
        match self {
            Act::Relu => x.iter_mut().for_each(|v| *v = v.max(0.0)),
            Act::Tanh => x.iter_mut().for_each(|v| *v = tanh_f32(*v)),
        }
    }
}

/// A feed-forward stack ([`Mlp`]) on the host.
#[derive(Debug, Clone)]
struct HostMlp {
    layers: Vec<Dense>,
    act: Act,
}

impl HostMlp {
    fn new(m: &Mlp) -> Self {
        HostMlp {
            layers: m.layers.iter().map(Dense::new).collect(),
            act: if m.relu { Act::Relu } else { Act::Tanh },
        }
    }

    /// The stack over `x.len() / d_in` rows into `out` (the activation between layers, none
    /// after the last); `tmp` is scratch.
    fn forward(&self, x: &[f32], out: &mut Vec<f32>, tmp: &mut Vec<f32>) {
        self.layers[0].forward(x, out);
        for l in &self.layers[1..] {
            self.act.apply(out);
            l.forward(out, tmp);
            std::mem::swap(out, tmp);
        }
    }
}

/// One multi-head self-attention block (burn's `MultiHeadAttention` at inference: no mask, no
/// dropout, softmax over the keys).
#[derive(Debug, Clone)]
struct HostAttention {
    q: Dense,
    k: Dense,
    v: Dense,
    o: Dense,
    heads: usize,
}

impl HostAttention {
    /// `e ← e + MHA(e, e, e)` for one observation's `[k, d]` embeddings.
    fn add_to(&self, e: &mut [f32], k: usize, s: &mut AttnScratch) {
        let d = self.q.d_out;
        let dk = d / self.heads;
        let scale = (dk as f32).sqrt();
        self.q.forward(e, &mut s.q);
        self.k.forward(e, &mut s.k);
        self.v.forward(e, &mut s.v);
        s.ctx.clear();
        s.ctx.resize(k * d, 0.0);
        for h in 0..self.heads {
            let cols = h * dk..(h + 1) * dk;
            // this head's queries [k, dk], keys transposed [dk, k] and values [k, dk]
            s.qh.clear();
            s.vh.clear();
            s.kt.clear();
            s.kt.resize(dk * k, 0.0);
            for j in 0..k {
                s.qh.extend_from_slice(&s.q[j * d..][cols.clone()]);
                s.vh.extend_from_slice(&s.v[j * d..][cols.clone()]);
                for (c, &kv) in s.k[j * d..][cols.clone()].iter().enumerate() {
                    s.kt[c * k + j] = kv;
                }
            }
            s.w.resize(k * k, 0.0);
            matmul_into(&s.qh, &s.kt, dk, k, &mut s.w);
            for row in s.w.chunks_exact_mut(k) {
                let mut max = f32::NEG_INFINITY;
                for v in row.iter_mut() {
                    *v /= scale;
                    max = max.max(*v);
                }
                for v in row.iter_mut() {
                    *v = exp_f32(*v - max);
                }
                let sum: f32 = row.iter().sum();
                for v in row.iter_mut() {
                    *v /= sum;
                }
            }
            s.ch.resize(k * dk, 0.0);
            matmul_into(&s.w, &s.vh, k, dk, &mut s.ch);
            for j in 0..k {
                s.ctx[j * d..][cols.clone()].copy_from_slice(&s.ch[j * dk..(j + 1) * dk]);
            }
        }
        self.o.forward(&s.ctx, &mut s.q);
        for (a, &b) in e.iter_mut().zip(&s.q) {
            *a += b;
        }
    }
}

#[derive(Debug, Default, Clone)]
struct AttnScratch {
    q: Vec<f32>,
    k: Vec<f32>,
    v: Vec<f32>,
    ctx: Vec<f32>,
    w: Vec<f32>,
    qh: Vec<f32>,
    kt: Vec<f32>,
    vh: Vec<f32>,
    ch: Vec<f32>,
}

#[derive(Debug, Clone)]
struct HostObjectwise {
    row_in: Dense,
    glob_in: Dense,
    station: Vec<f32>,
    attention: Vec<HostAttention>,
    trunk: Vec<Dense>,
    pi_head: Dense,
    value: HostMlp,
    act: Act,
}

#[derive(Debug, Clone)]
enum Arch {
    Mlp {
        pi: HostMlp,
        vf: HostMlp,
        sort_rows: bool,
    },
    Objectwise(Box<HostObjectwise>),
}

/// An [`ActorCritic`]'s forward pass on the host (see the module's documentation).
#[derive(Debug, Clone)]
pub struct HostNet {
    arch: Arch,
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
    attn: AttnScratch,
    layout: ObsLayout,
}

impl HostNet {
    /// The observation layout the network reads.
    pub fn layout(&self) -> ObsLayout {
        self.layout
    }

    /// Copy `model`'s weights to the host (from any device).
    pub fn new(model: &ActorCritic) -> Self {
        let arch = match model {
            ActorCritic::Mlp(m) => Arch::Mlp {
                pi: HostMlp::new(&m.pi),
                vf: HostMlp::new(&m.vf),
                sort_rows: m.sort_rows,
            },
            ActorCritic::Objectwise(m) => Arch::Objectwise(Box::new(HostObjectwise::new(m))),
        };
        HostNet {
            arch,
            a: Vec::new(),
            b: Vec::new(),
            c: Vec::new(),
            attn: AttnScratch::default(),
            layout: model.layout(),
        }
    }

    /// Logits (`batch × n_actions`, row-major) and values (`batch`) of `batch` observations laid
    /// out row-major in `obs`; both vectors are cleared and refilled.
    pub fn forward(
        &mut self,
        obs: &[f32],
        batch: usize,
        logits: &mut Vec<f32>,
        values: &mut Vec<f32>,
    ) {
        self.pass(obs, batch, logits, Some(values));
    }

    /// The logits of [`forward`](Self::forward) alone: the value network (the MLP's) or head
    /// (the object-wise network's) is not evaluated.
    pub fn forward_logits(&mut self, obs: &[f32], batch: usize, logits: &mut Vec<f32>) {
        self.pass(obs, batch, logits, None);
    }

    /// The logits of [`forward_logits`](Self::forward_logits) for the actions `mask` allows
    /// (`batch × n_actions` entries, row-major like the logits); the others are −∞. The
    /// object-wise network without attention scores each object from its own row, so it
    /// evaluates the allowed rows alone: the same values for them to the bit (each row's
    /// sums run in the same order however many rows a pass holds), in a fraction of the
    /// work late in a mission. An observation with no allowed action gets every logit, as
    /// [`forward_logits`](Self::forward_logits) gives them; the other networks (the MLP's
    /// logits, and attention's, depend on every row) compute them all.
    pub fn forward_logits_masked(
        &mut self,
        obs: &[f32],
        mask: &[bool],
        batch: usize,
        logits: &mut Vec<f32>,
    ) {
        let Arch::Objectwise(m) = &self.arch else {
            return self.forward_logits(obs, batch, logits);
        };
        if !m.attention.is_empty() || batch == 0 {
            return self.forward_logits(obs, batch, logits);
        }
        let (os, na) = (obs.len() / batch, mask.len() / batch);
        // a mask that does not match the observations' rows: the full pass
        if mask.len() != batch * na || os.saturating_sub(N_GLOBAL) / m.row_in.d_in != na {
            return self.forward_logits(obs, batch, logits);
        }
        logits.clear();
        for (x, allowed) in obs.chunks_exact(os).zip(mask.chunks_exact(na)) {
            if !allowed.iter().any(|&v| v) {
                let (l, _) = m.forward_one(x, false, &mut self.a, &mut self.b, &mut self.attn);
                logits.extend_from_slice(l);
                continue;
            }
            let at = logits.len();
            logits.resize(at + na, f32::NEG_INFINITY);
            let l = m.forward_rows(x, allowed, &mut self.a, &mut self.b, &mut self.c);
            let out = &mut logits[at..];
            for (&v, a) in l.iter().zip(valid_actions(allowed)) {
                out[a] = v;
            }
        }
    }

    fn pass(
        &mut self,
        obs: &[f32],
        batch: usize,
        logits: &mut Vec<f32>,
        mut values: Option<&mut Vec<f32>>,
    ) {
        logits.clear();
        if let Some(v) = values.as_deref_mut() {
            v.clear();
        }
        if batch == 0 {
            return;
        }
        let os = obs.len() / batch;
        match &self.arch {
            Arch::Mlp { pi, vf, sort_rows } => {
                let mut orders = Vec::new();
                let x: &[f32] = if *sort_rows {
                    self.c.clear();
                    orders = sort_rows_host(obs, os, &mut self.c);
                    &self.c
                } else {
                    obs
                };
                pi.forward(x, logits, &mut self.a);
                if let Some(v) = values {
                    vf.forward(x, v, &mut self.a);
                }
                unsort_logits_host(logits, &orders);
            }
            Arch::Objectwise(m) => {
                for x in obs.chunks_exact(os) {
                    let with_value = values.is_some();
                    let (l, v) =
                        m.forward_one(x, with_value, &mut self.a, &mut self.b, &mut self.attn);
                    logits.extend_from_slice(l);
                    if let Some(vs) = values.as_deref_mut() {
                        vs.push(v);
                    }
                }
            }
        }
    }
}

impl HostObjectwise {
    fn new(m: &ObjectwiseActorCritic) -> Self {
        HostObjectwise {
            row_in: Dense::new(&m.row_in),
            glob_in: Dense::new(&m.glob_in),
            station: host_vec(m.station.val()),
            attention: m
                .attention
                .iter()
                .map(|a| HostAttention {
                    q: Dense::new(&a.query),
                    k: Dense::new(&a.key),
                    v: Dense::new(&a.value),
                    o: Dense::new(&a.output),
                    heads: a.n_heads,
                })
                .collect(),
            trunk: m.trunk.iter().map(Dense::new).collect(),
            pi_head: Dense::new(&m.pi_head),
            value: HostMlp::new(&m.value),
            act: if m.relu { Act::Relu } else { Act::Tanh },
        }
    }

    /// One observation: its logits (in `e`'s scratch) and its value (NaN without `with_value`).
    fn forward_one<'s>(
        &self,
        x: &[f32],
        with_value: bool,
        e: &'s mut Vec<f32>,
        t: &mut Vec<f32>,
        attn: &mut AttnScratch,
    ) -> (&'s [f32], f32) {
        let k = (x.len() - N_GLOBAL) / self.row_in.d_in; // the row width
        let global = &x[..N_GLOBAL];
        self.embed(&x[N_GLOBAL..], global, Some(k - 1), e, t); // [K, H1]
        for a in &self.attention {
            a.add_to(e, k, attn);
        }
        self.through_trunk(e, t);
        let v = if with_value {
            self.value_of(e, k, global, t)
        } else {
            f32::NAN
        };
        self.pi_head.forward(e, t); // [K, 1]
        std::mem::swap(e, t);
        (&e[..k], v)
    }

    /// The logits of the rows `rows` allows of one observation `x` (in their order, in `e`'s
    /// scratch), as [`forward_one`](Self::forward_one) computes them; without attention
    /// (whose rows mix).
    fn forward_rows<'s>(
        &self,
        x: &[f32],
        rows: &[bool],
        e: &'s mut Vec<f32>,
        t: &mut Vec<f32>,
        xs: &mut Vec<f32>,
    ) -> &'s [f32] {
        debug_assert!(self.attention.is_empty());
        let d = self.row_in.d_in;
        let k = (x.len() - N_GLOBAL) / d;
        let global = &x[..N_GLOBAL];
        xs.clear();
        for (r, _) in x[N_GLOBAL..].chunks_exact(d).zip(rows).filter(|(_, a)| **a) {
            xs.extend_from_slice(r);
        }
        let kept = xs.len() / d;
        // the station's row is the last row, and the last one kept if it is kept
        let station = (rows.get(k - 1) == Some(&true)).then(|| kept - 1);
        self.embed(xs, global, station, e, t); // [rows kept, H1]
        self.through_trunk(e, t);
        self.pi_head.forward(e, t); // [rows kept, 1]
        std::mem::swap(e, t);
        &e[..kept]
    }

    /// The first layer over the object rows `rows` (`[rows, d_in]`) into `e` (`[rows, H1]`):
    /// each row's embedding plus the global features' and, on row `station`, the station's,
    /// activated.
    fn embed(
        &self,
        rows: &[f32],
        global: &[f32],
        station: Option<usize>,
        e: &mut Vec<f32>,
        t: &mut Vec<f32>,
    ) {
        let h1 = self.station.len();
        self.row_in.forward(rows, e);
        self.glob_in.forward(global, t); // [H1]
        for (i, r) in e.chunks_exact_mut(h1).enumerate() {
            for (a, &g) in r.iter_mut().zip(t.iter()) {
                *a += g;
            }
            if station == Some(i) {
                for (a, &s) in r.iter_mut().zip(&self.station) {
                    *a += s;
                }
            }
        }
        self.act.apply(e);
    }

    /// The trunk's layers over the embeddings in `e` (row by row; `t` is scratch).
    fn through_trunk(&self, e: &mut Vec<f32>, t: &mut Vec<f32>) {
        for l in &self.trunk {
            l.forward(e, t);
            self.act.apply(t);
            std::mem::swap(e, t);
        }
    }

    /// The value head over the final embeddings `e` (`[k, h]`).
    fn value_of(&self, e: &[f32], k: usize, global: &[f32], t: &mut Vec<f32>) -> f32 {
        let h = self.pi_head.d_in;
        // the value's input: mean and max over the objects, then the global features
        let mut pooled = vec![0f32; 2 * h + N_GLOBAL];
        pooled[h..2 * h].fill(f32::NEG_INFINITY);
        for r in e.chunks_exact(h) {
            for j in 0..h {
                pooled[j] += r[j];
                pooled[h + j] = pooled[h + j].max(r[j]);
            }
        }
        for p in &mut pooled[..h] {
            *p /= k as f32;
        }
        pooled[2 * h..].copy_from_slice(global);
        let mut v = Vec::new();
        self.value.forward(&pooled, &mut v, t);
        v[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{AdrEnv, EnvConfig, Scenario};
    use crate::ppo::config::{Activation, PolicyConfig, PolicyKind, RowOrder};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Observations of real missions: resets and random valid steps, the three scenarios.
    fn observations(n_debris: usize, n: usize, layout: ObsLayout) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut out = Vec::new();
        for (i, sc) in Scenario::ALL.into_iter().cycle().take(n).enumerate() {
            let cfg = EnvConfig {
                n_debris,
                ..EnvConfig::for_scenario(sc)
            };
            let mut env = AdrEnv::new(cfg, 100 + i as u64).unwrap();
            env.reset();
            for _ in 0..rng.random_range(0..6) {
                let valid: Vec<usize> = crate::planner::valid_actions(env.action_masks()).collect();
                if valid.is_empty() {
                    break;
                }
                env.step(valid[rng.random_range(0..valid.len())]);
            }
            out.extend(env.observation_as(layout));
        }
        out
    }

    fn model(cfg: &PolicyConfig, n_debris: usize, seed: u64) -> ActorCritic {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        ActorCritic::new(cfg, n_debris, &mut rng, &crate::ppo::default_device()).unwrap()
    }

    /// The host pass equals burn's forward (to 1e-5 of the logits' scale) for `model`.
    fn agrees(m: &ActorCritic, n_debris: usize) {
        let batch = 9;
        let obs = observations(n_debris, batch, m.layout());
        let (bl, bv) = m.forward_host(&obs, batch, &crate::ppo::default_device());
        let mut host = HostNet::new(m);
        let (mut hl, mut hv) = (Vec::new(), Vec::new());
        host.forward(&obs, batch, &mut hl, &mut hv);
        assert_eq!((hl.len(), hv.len()), (bl.len(), bv.len()));
        let scale = bl
            .iter()
            .chain(&bv)
            .fold(0f32, |a, b| a.max(b.abs()))
            .max(1e-3);
        for (i, (a, b)) in hl.iter().zip(&bl).chain(hv.iter().zip(&bv)).enumerate() {
            assert!(
                (a - b).abs() <= 1e-5 * scale,
                "output {i}: host {a}, burn {b}"
            );
        }
        // the logits alone are forward's logits
        let mut lo = Vec::new();
        host.forward_logits(&obs, batch, &mut lo);
        assert_eq!(lo, hl);
        // and the masked pass gives the allowed ones to the bit: random masks, then one
        // observation allowing nothing (all its logits) and one allowing everything
        let na = hl.len() / batch;
        let mut rng = ChaCha8Rng::seed_from_u64(na as u64);
        let mut mask: Vec<bool> = (0..batch * na)
            .map(|_| rng.random_range(0..3) == 0)
            .collect();
        mask[..na].fill(false);
        mask[na..2 * na].fill(true);
        let mut ml = Vec::new();
        host.forward_logits_masked(&obs, &mask, batch, &mut ml);
        assert_eq!(ml.len(), hl.len());
        let rowwise = matches!(&host.arch, Arch::Objectwise(o) if o.attention.is_empty());
        for (r, (got, want)) in ml.chunks_exact(na).zip(hl.chunks_exact(na)).enumerate() {
            let allowed = &mask[r * na..(r + 1) * na];
            let none = !allowed.iter().any(|&v| v);
            assert!(none || r != 0);
            for (a, ((g, w), &ok)) in got.iter().zip(want).zip(allowed).enumerate() {
                if ok || none || !rowwise {
                    assert_eq!(g.to_bits(), w.to_bits(), "observation {r}, action {a}");
                } else {
                    assert_eq!(*g, f32::NEG_INFINITY, "observation {r}, action {a}");
                }
            }
        }
        // a batch gives what its rows give alone
        let os = obs.len() / batch;
        let (mut l1, mut v1) = (Vec::new(), Vec::new());
        host.forward(&obs[2 * os..3 * os], 1, &mut l1, &mut v1);
        let na = hl.len() / batch;
        assert_eq!(&l1[..], &hl[2 * na..3 * na]);
        assert_eq!(v1[0], hv[2]);
    }

    /// Trained-like weights: the initialisation's heads are tiny (gain 0.01), so the logits
    /// would hide errors in the trunk; scale every parameter up and shift it.
    fn perturbed(m: ActorCritic, seed: u64) -> ActorCritic {
        use burn::module::{Module, ModuleMapper, Param};
        use burn::tensor::Tensor;
        struct Jitter(ChaCha8Rng);
        impl ModuleMapper for Jitter {
            fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
                let rng = &mut self.0;
                p.map(|t| {
                    let dims = t.dims();
                    let n: usize = dims.iter().product();
                    let noise: Vec<f32> = (0..n).map(|_| rng.random_range(-0.3..0.3)).collect();
                    let add = Tensor::<D>::from_data(
                        burn::tensor::TensorData::new(noise, dims.to_vec()),
                        &t.device(),
                    );
                    t * 3.0 + add
                })
            }
        }
        m.map(&mut Jitter(ChaCha8Rng::seed_from_u64(seed)))
    }

    #[test]
    fn host_pass_equals_burn_for_every_architecture() {
        let mlp = PolicyConfig::default();
        let sorted = PolicyConfig {
            row_order: RowOrder::Cost,
            ..PolicyConfig::default()
        };
        let relu = PolicyConfig {
            kind: PolicyKind::Objectwise,
            ..PolicyConfig::default()
        };
        let tanh = PolicyConfig {
            object_activation: Activation::Tanh,
            ..relu.clone()
        };
        let attention = PolicyConfig {
            attention_blocks: 2,
            ..relu.clone()
        };
        let lookahead = PolicyConfig {
            observation: ObsLayout::Lookahead,
            ..relu.clone()
        };
        let mlp_lookahead = PolicyConfig {
            observation: ObsLayout::Lookahead,
            ..PolicyConfig::default()
        };
        let all = [mlp, sorted, relu, tanh, attention, lookahead, mlp_lookahead];
        for (i, cfg) in all.iter().enumerate() {
            for n_debris in [50, 7] {
                if cfg.kind == PolicyKind::Mlp && n_debris != 50 {
                    continue;
                }
                let m = model(cfg, 50, i as u64);
                agrees(&m, n_debris);
                agrees(&perturbed(m, 11 + i as u64), n_debris);
            }
        }
    }

    #[test]
    fn exp_is_within_2_ulp_of_libm() {
        let ulp = |a: f32, b: f32| (a.to_bits() as i64 - b.to_bits() as i64).abs();
        for i in 0..=400_000 {
            let x = -87.0 + 87.5 * i as f32 / 400_000.0;
            assert!(
                ulp(exp_f32(x), x.exp()) <= 2,
                "x = {x}: {} against {}",
                exp_f32(x),
                x.exp()
            );
        }
        assert_eq!(exp_f32(0.0), 1.0);
        assert!(exp_f32(-1e30) >= 0.0 && exp_f32(-1e30) < 1e-37);
    }

    #[test]
    fn the_plain_and_avx2_kernels_agree_bit_for_bit() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for (rows, d_in, d_out) in [
            (5, 27, 37),
            (9, 12, 64),
            (1, 3, 1),
            (4, 64, 16),
            (7, 64, 51),
        ] {
            let x: Vec<f32> = (0..rows * d_in)
                .map(|i| {
                    if i % 4 == 0 {
                        0.0
                    } else {
                        rng.random_range(-1.0..1.0)
                    }
                })
                .collect();
            let w: Vec<f32> = (0..d_in * d_out)
                .map(|_| rng.random_range(-1.0..1.0))
                .collect();
            let mut avx = vec![0f32; rows * d_out];
            let was_plain = crate::simd::plain_forced();
            crate::simd::force_plain(false);
            matmul_into(&x, &w, d_in, d_out, &mut avx);
            crate::simd::force_plain(true);
            let mut plain = vec![1f32; rows * d_out];
            matmul_into(&x, &w, d_in, d_out, &mut plain);
            crate::simd::force_plain(was_plain);
            assert_eq!(avx, plain);
            // and both are the product, summed in input order
            for r in 0..rows {
                for o in 0..d_out {
                    let mut s = 0f32;
                    for i in 0..d_in {
                        s += x[r * d_in + i] * w[i * d_out + o];
                    }
                    assert_eq!(plain[r * d_out + o], s, "row {r} column {o}");
                }
            }
        }
    }
}
