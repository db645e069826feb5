//! Policy and value networks as burn modules.
//!
//! [`ActorCritic`] is an enum of architectures behind one `forward(obs) ->
//! (logits, value)`: the study's [`MlpActorCritic`] (two separate MLPs, as SB3
//! builds them for `net_arch=[256, 256]`) today, and room for a second one.
//! Initialisation is orthogonal (gains √2 hidden, 0.01 policy head, 1.0 value
//! head) with zero biases, drawn from our own seeded RNG so that a seed fixes
//! the network on every backend.

use burn::module::{Module, ModuleVisitor, Param};
use burn::nn::Linear;
use burn::nn::attention::{MhaInput, MultiHeadAttention, MultiHeadAttentionConfig};
use burn::tensor::{Device, IndexingUpdateOp, Int, Tensor, TensorData, activation};
use nalgebra::DMatrix;
use rand::Rng;

use crate::env::ObsLayout;
use crate::ppo::act;

use crate::ppo::config::{Activation, PolicyConfig, PolicyKind, RowOrder};

/// A feed-forward stack of linear layers with an activation between them (none after the last).
#[derive(Module, Debug)]
pub struct Mlp {
    pub(crate) layers: Vec<Linear>,
    pub(crate) relu: bool,
}

fn standard_normal<R: Rng + ?Sized>(rng: &mut R) -> f64 {
    // Box–Muller
    let u1: f64 = rng.random::<f64>().max(f64::MIN_POSITIVE);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Orthogonal matrix of shape `[rows, cols]` scaled by `gain` (as `torch.nn.init.orthogonal_`), row-major.
pub fn orthogonal<R: Rng + ?Sized>(rows: usize, cols: usize, gain: f64, rng: &mut R) -> Vec<f64> {
    let (tall, short) = (rows.max(cols), rows.min(cols));
    let a = DMatrix::from_fn(tall, short, |_, _| standard_normal(rng));
    let qr = a.qr();
    let mut q = qr.q();
    let r = qr.r();
    for j in 0..short {
        if r[(j, j)] < 0.0 {
            q.column_mut(j).neg_mut();
        }
    }
    let m = if rows < cols { q.transpose() } else { q };
    let mut out = Vec::with_capacity(rows * cols);
    for i in 0..rows {
        for j in 0..cols {
            out.push(m[(i, j)] * gain);
        }
    }
    out
}

/// A linear layer `d_in → d_out` with orthogonal weights (gain `gain`) and zero bias.
pub fn orthogonal_linear<R: Rng + ?Sized>(
    d_in: usize,
    d_out: usize,
    gain: f64,
    rng: &mut R,
    device: &Device,
) -> Linear {
    // PyTorch's weight is [out, in]; burn stores [in, out]
    let w = orthogonal(d_out, d_in, gain, rng);
    let mut data = vec![0f32; d_in * d_out];
    for o in 0..d_out {
        for i in 0..d_in {
            data[i * d_out + o] = w[o * d_in + i] as f32;
        }
    }
    let weight = Tensor::<2>::from_data(TensorData::new(data, [d_in, d_out]), device);
    let bias = Tensor::<1>::zeros([d_out], device);
    Linear {
        weight: Param::from_tensor(weight),
        bias: Some(Param::from_tensor(bias)),
    }
}

impl Mlp {
    /// `sizes = [in, h1, ..., out]`; hidden layers get gain √2, the output layer `out_gain`.
    pub fn new<R: Rng + ?Sized>(
        sizes: &[usize],
        act: Activation,
        out_gain: f64,
        rng: &mut R,
        device: &Device,
    ) -> Self {
        let n = sizes.len() - 1;
        let layers = (0..n)
            .map(|i| {
                let gain = if i + 1 == n {
                    out_gain
                } else {
                    std::f64::consts::SQRT_2
                };
                orthogonal_linear(sizes[i], sizes[i + 1], gain, rng, device)
            })
            .collect();
        Mlp {
            layers,
            relu: act == Activation::Relu,
        }
    }

    /// # Shapes
    /// `[.., in] → [.., out]`.
    pub fn forward<const D: usize>(&self, mut x: Tensor<D>) -> Tensor<D> {
        let n = self.layers.len();
        for (i, l) in self.layers.iter().enumerate() {
            x = l.forward(x);
            if i + 1 < n {
                x = if self.relu {
                    activation::relu(x)
                } else {
                    act::tanh(x)
                };
            }
        }
        x
    }

    /// Multiply-accumulates of one forward pass for one input row.
    pub fn macs(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.weight.dims().iter().product::<usize>())
            .sum()
    }
}

/// The study's actor-critic: separate policy and value MLPs over the flat observation.
#[derive(Module, Debug)]
pub struct MlpActorCritic {
    pub(crate) pi: Mlp,
    pub(crate) vf: Mlp,
    obs_size: usize,
    n_actions: usize,
    /// Read the debris rows cheapest first ([`RowOrder::Cost`]).
    pub(crate) sort_rows: bool,
    /// Features per object row of the observation it reads ([`ObsLayout::row_width`]).
    pub(crate) row: usize,
}

impl MlpActorCritic {
    /// # Shapes
    /// obs `[B, obs_size]` → logits `[B, n_actions]`, value `[B]`.
    pub fn forward(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<1>) {
        let (x, order) = self.input(obs);
        (
            self.policy(x.clone(), order),
            self.vf.forward(x).flatten::<1>(0, 1),
        )
    }

    /// The policy network's half of [`forward`](Self::forward) (the split PPO update runs the
    /// two networks apart).
    pub(crate) fn logits(&self, obs: Tensor<2>) -> Tensor<2> {
        let (x, order) = self.input(obs);
        self.policy(x, order)
    }

    /// The value network's half of [`forward`](Self::forward).
    pub(crate) fn value(&self, obs: Tensor<2>) -> Tensor<1> {
        self.vf.forward(self.input(obs).0).flatten::<1>(0, 1)
    }

    /// What both networks read: the observation, or its rows sorted with their order.
    fn input(&self, obs: Tensor<2>) -> (Tensor<2>, Option<Tensor<2, Int>>) {
        if self.sort_rows {
            let (x, order) = sort_debris_rows(obs);
            (x, Some(order))
        } else {
            (obs, None)
        }
    }

    /// The policy network's logits for input `x`, in the env's action order.
    fn policy(&self, x: Tensor<2>, order: Option<Tensor<2, Int>>) -> Tensor<2> {
        let logits = self.pi.forward(x);
        match order {
            Some(order) => unsort_debris_logits(logits, order),
            None => logits,
        }
    }
}

/// The observation with its debris rows sorted by greedy-ratio's cost, valid rows first
/// ([`RowOrder::Cost`]), and the order: row j of the result is debris `order[b, j]`.
///
/// # Shapes
/// obs `[B, 14 + 12·(K + 1)]` → (`[B, 14 + 12·(K + 1)]`, order `[B, K]`).
fn sort_debris_rows(obs: Tensor<2>) -> (Tensor<2>, Tensor<2, Int>) {
    let [b, len] = obs.dims();
    let k = (len - N_GLOBAL) / N_ROW - 1; // debris rows; the station row stays last
    let head = obs.clone().narrow(1, 0, N_GLOBAL);
    let station = obs.clone().narrow(1, N_GLOBAL + k * N_ROW, N_ROW);
    let rows = obs.narrow(1, N_GLOBAL, k * N_ROW).reshape([b, k, N_ROW]);
    let f = |i: usize| rows.clone().narrow(2, i, 1).reshape([b, k]);
    // f1 mask bit, f4 + f5 the ratio cost; f2 + f3 (Δv and time) only break the ties of
    // rows whose ratios are both clipped; invalid rows after every valid one (cost ≤ 4).
    let key = f(4) + f(5) + (f(2) + f(3)) * 1e-3 + (f(1).neg() + 1.0) * 10.0;
    let order = key.argsort(1);
    let idx = order.clone().reshape([b, k, 1]).expand([b, k, N_ROW]);
    let sorted = rows.gather(1, idx).reshape([b, k * N_ROW]);
    (Tensor::cat(vec![head, sorted, station], 1), order)
}

/// Row `d` (debris `d`, or the station after the last debris) of one observation.
fn object_row(obs: &[f32], d: usize) -> &[f32] {
    &obs[N_GLOBAL + d * N_ROW..N_GLOBAL + (d + 1) * N_ROW]
}

/// The cost order of one observation's `k` debris rows, as [`sort_debris_rows`] computes it
/// (the same f32 key), on the host; ties in index order.
fn cost_order(obs: &[f32], k: usize) -> Vec<usize> {
    let key = |d: usize| {
        let r = object_row(obs, d);
        r[4] + r[5] + (r[2] + r[3]) * 1e-3 + (-r[1] + 1.0) * 10.0
    };
    let keys: Vec<f32> = (0..k).map(key).collect();
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&a, &b| keys[a].total_cmp(&keys[b]));
    order
}

/// [`sort_debris_rows`] on the host: each observation of `obs` (rows of `os` floats) with its
/// debris rows in [`cost_order`], the station row last, appended to `out`; returns the orders.
pub(crate) fn sort_rows_host(obs: &[f32], os: usize, out: &mut Vec<f32>) -> Vec<Vec<usize>> {
    let k = (os - N_GLOBAL) / N_ROW - 1;
    obs.chunks_exact(os)
        .map(|row| {
            let order = cost_order(row, k);
            out.extend_from_slice(&row[..N_GLOBAL]);
            for &d in &order {
                out.extend_from_slice(object_row(row, d));
            }
            out.extend_from_slice(object_row(row, k)); // the station row stays last
            order
        })
        .collect()
}

/// [`unsort_debris_logits`] on the host, in place: each row of `logits` (over the rows sorted
/// by [`sort_rows_host`], the station last) back in the env's action order.
pub(crate) fn unsort_logits_host(logits: &mut [f32], orders: &[Vec<usize>]) {
    let Some(k) = orders.first().map(Vec::len) else {
        return;
    };
    let mut got = vec![0f32; k];
    for (l, order) in logits.chunks_exact_mut(k + 1).zip(orders) {
        got.copy_from_slice(&l[..k]);
        for (j, &d) in order.iter().enumerate() {
            l[d] = got[j];
        }
    }
}

/// Logits over the sorted rows of [`sort_debris_rows`] back in the env's action order.
///
/// # Shapes
/// logits `[B, K + 1]`, order `[B, K]` → `[B, K + 1]`.
fn unsort_debris_logits(logits: Tensor<2>, order: Tensor<2, Int>) -> Tensor<2> {
    let [_, na] = logits.dims();
    let debris = logits.clone().narrow(1, 0, na - 1);
    let station = logits.narrow(1, na - 1, 1);
    let back = debris
        .zeros_like()
        .scatter(1, order, debris, IndexingUpdateOp::Add);
    Tensor::cat(vec![back, station], 1)
}

/// Global and chaser features at the start of every observation.
pub(crate) const N_GLOBAL: usize = crate::env::N_GLOBAL + crate::env::N_CHASER;
/// Features per object row.
pub(crate) const N_ROW: usize = crate::env::N_PER_OBJECT;

/// One shared network scores every object row; the value pools object embeddings.
///
/// Each row (12 features) together with the 14 global and chaser features and a station flag
/// (1 on the last row) goes through one shared trunk to an embedding, and a linear head turns
/// each embedding into one logit, so permuting the debris permutes the logits and nothing else,
/// and any number of debris works. The trunk's first layer is applied as
/// `W_row·row + W_glob·global + flag·w_station` (the same as one layer over the 27 concatenated
/// inputs, without materialising the concatenation). The value head pools the embeddings (mean
/// and max over objects) with the global features into an MLP. Policy and value share the
/// trunk, which halves the per-object cost; the MLP policy keeps SB3's separate networks.
///
/// With `policy.attention_blocks > 0`, self-attention blocks (burn's multi-head attention over
/// the K objects, no mask) sit after the trunk's first layer, each adding its output to the
/// embeddings: `e ← e + MHA(e, e, e)`. Attention is permutation-equivariant, so the network
/// still is, but an object's logit can now depend on the other objects (a debris with cheap
/// debris around it is worth more than an isolated one of the same cost), which a scorer that
/// reads one row at a time cannot see.
#[derive(Module, Debug)]
pub struct ObjectwiseActorCritic {
    pub(crate) row_in: Linear,
    pub(crate) glob_in: Linear,
    pub(crate) station: Param<Tensor<1>>,
    pub(crate) attention: Vec<MultiHeadAttention>,
    pub(crate) trunk: Vec<Linear>,
    pub(crate) pi_head: Linear,
    pub(crate) value: Mlp,
    pub(crate) relu: bool,
    /// Features per object row of the observation it reads ([`ObsLayout::row_width`]).
    pub(crate) row: usize,
}

impl ObjectwiseActorCritic {
    fn act<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        if self.relu {
            activation::relu(x)
        } else {
            act::tanh(x)
        }
    }

    fn new<R: Rng + ?Sized>(cfg: &PolicyConfig, rng: &mut R, device: &Device) -> Self {
        let h1 = cfg.object_hidden[0];
        let row = cfg.observation.row_width();
        let obj_in = row + N_GLOBAL + 1;
        // one orthogonal [h1, row + 15] matrix split into its row, global and flag columns
        let w = orthogonal(h1, obj_in, std::f64::consts::SQRT_2, rng);
        let cols = |from: usize, n: usize| {
            let mut d = vec![0f32; n * h1];
            for o in 0..h1 {
                for i in 0..n {
                    d[i * h1 + o] = w[o * obj_in + from + i] as f32;
                }
            }
            d
        };
        let lin = |d: Vec<f32>, n: usize, bias: bool| Linear {
            weight: Param::from_tensor(Tensor::<2>::from_data(TensorData::new(d, [n, h1]), device)),
            bias: bias.then(|| Param::from_tensor(Tensor::<1>::zeros([h1], device))),
        };
        let row_in = lin(cols(0, row), row, true);
        let glob_in = lin(cols(row, N_GLOBAL), N_GLOBAL, false);
        let station = Param::from_tensor(Tensor::<1>::from_data(
            TensorData::new(cols(row + N_GLOBAL, 1), [h1]),
            device,
        ));
        let attention = (0..cfg.attention_blocks)
            .map(|_| {
                // no dropout: burn's default (0.1) would draw from an unseeded generator in
                // every autodiff forward, so no training run would repeat
                let mut m = MultiHeadAttentionConfig::new(h1, cfg.attention_heads)
                    .with_dropout(0.0)
                    .init(device);
                // our own seeded orthogonal weights, as every other layer (burn's initialiser
                // draws from its own generator)
                for l in [&mut m.query, &mut m.key, &mut m.value, &mut m.output] {
                    *l = orthogonal_linear(h1, h1, 1.0, rng, device);
                }
                m
            })
            .collect();
        let trunk = cfg
            .object_hidden
            .windows(2)
            .map(|p| orthogonal_linear(p[0], p[1], std::f64::consts::SQRT_2, rng, device))
            .collect();
        let h = *cfg.object_hidden.last().expect("validated non-empty");
        let pi_head = orthogonal_linear(h, 1, 0.01, rng, device);
        let mut vs = vec![2 * h + N_GLOBAL];
        vs.extend(&cfg.value_hidden);
        vs.push(1);
        let value = Mlp::new(&vs, cfg.object_activation, 1.0, rng, device);
        ObjectwiseActorCritic {
            row_in,
            glob_in,
            station,
            attention,
            trunk,
            pi_head,
            value,
            relu: cfg.object_activation == Activation::Relu,
            row,
        }
    }

    /// # Shapes
    /// obs `[B, 14 + R·K]` (K objects, any K ≥ 1; R = 12 features per row, 16 with the
    /// lookahead layout) → logits `[B, K]`, value `[B]`.
    pub fn forward(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<1>) {
        let [b, len] = obs.dims();
        let k = (len - N_GLOBAL) / self.row;
        let device = obs.device();
        let global = obs.clone().narrow(1, 0, N_GLOBAL); // [B, 14]
        let rows = obs
            .narrow(1, N_GLOBAL, k * self.row)
            .reshape([b * k, self.row]); // [B·K, R]
        let h1 = self.station.dims()[0];
        let r = self.row_in.forward(rows).reshape([b, k, h1]); // [B, K, H1]
        let g = self.glob_in.forward(global.clone()).reshape([b, 1, h1]); // [B, 1, H1]
        let mut flag = vec![0f32; k];
        flag[k - 1] = 1.0;
        let flag = Tensor::<3>::from_data(TensorData::new(flag, [1, k, 1]), &device);
        let st = self.station.val().reshape([1, 1, h1]) * flag; // [1, K, H1]
        let mut e = self.act(r + g + st); // [B, K, H1]
        for a in &self.attention {
            e = e.clone() + a.forward(MhaInput::self_attn(e)).context;
        }
        let mut e = e.reshape([b * k, h1]); // [B·K, H1]
        for l in &self.trunk {
            e = self.act(l.forward(e));
        }
        let h = e.dims()[1];
        let logits = self.pi_head.forward(e.clone()).reshape([b, k]); // [B, K]
        let e = e.reshape([b, k, h]);
        let mean = e.clone().mean_dim(1).reshape([b, h]);
        let max = e.max_dim(1).reshape([b, h]);
        let v = self
            .value
            .forward(Tensor::cat(vec![mean, max, global], 1))
            .flatten::<1>(0, 1); // [B]
        (logits, v)
    }

    fn macs(&self) -> usize {
        let h1 = self.station.dims()[0];
        let per_obj = (self.row + 1) * h1
            + self
                .trunk
                .iter()
                .map(|l| l.weight.dims().iter().product::<usize>())
                .sum::<usize>()
            + self.pi_head.weight.dims()[0]
            // four projections, and the scores and context over the 51 objects
            + self.attention.len() * (4 * h1 * h1 + 2 * 51 * h1);
        51 * per_obj + N_GLOBAL * h1 + self.value.macs()
    }
}

/// A policy network of any supported architecture.
#[derive(Module, Debug)]
#[allow(clippy::large_enum_variant)] // one network per process: boxing buys nothing
pub enum ActorCritic {
    /// Two separate MLPs over the flat observation.
    Mlp(MlpActorCritic),
    /// One shared network per object row.
    Objectwise(ObjectwiseActorCritic),
}

impl ActorCritic {
    /// Build the network of `cfg` for `n_debris` debris, initialised from `rng`, on `device`.
    pub fn new<R: Rng + ?Sized>(
        cfg: &PolicyConfig,
        n_debris: usize,
        rng: &mut R,
        device: &Device,
    ) -> crate::Result<Self> {
        let obs = cfg.observation.obs_size(n_debris);
        let na = crate::env::n_actions(n_debris);
        match cfg.kind {
            PolicyKind::Mlp => {
                let mut pi_sizes = vec![obs];
                pi_sizes.extend(&cfg.hidden);
                pi_sizes.push(na);
                let mut vf_sizes = vec![obs];
                vf_sizes.extend(&cfg.hidden);
                vf_sizes.push(1);
                let pi = Mlp::new(&pi_sizes, cfg.activation, 0.01, rng, device);
                let vf = Mlp::new(&vf_sizes, cfg.activation, 1.0, rng, device);
                Ok(ActorCritic::Mlp(MlpActorCritic {
                    pi,
                    vf,
                    obs_size: obs,
                    n_actions: na,
                    sort_rows: cfg.row_order == RowOrder::Cost,
                    row: cfg.observation.row_width(),
                }))
            }
            PolicyKind::Objectwise => Ok(ActorCritic::Objectwise(ObjectwiseActorCritic::new(
                cfg, rng, device,
            ))),
        }
    }

    /// # Shapes
    /// obs `[B, obs_size]` → logits `[B, n_actions]`, value `[B]`.
    pub fn forward(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<1>) {
        match self {
            ActorCritic::Mlp(m) => m.forward(obs),
            ActorCritic::Objectwise(m) => m.forward(obs),
        }
    }

    /// Inference on `batch` host rows: [`forward`](Self::forward), its logits and values read
    /// back. The cost-ordered MLP sorts each row's debris on the host instead of in the graph
    /// (the same order; at the batch sizes of acting and search, the sort's half-dozen tensor
    /// operations cost more than the network).
    pub fn forward_host(&self, obs: &[f32], batch: usize, device: &Device) -> (Vec<f32>, Vec<f32>) {
        let os = obs.len() / batch.max(1);
        let tensor = |x: Vec<f32>| Tensor::<2>::from_data(TensorData::new(x, [batch, os]), device);
        let read = |(l, v): (Tensor<2>, Tensor<1>)| {
            (
                l.into_data().try_to_vec::<f32>().expect("f32 logits"),
                v.into_data().try_to_vec::<f32>().expect("f32 values"),
            )
        };
        let m = match self {
            ActorCritic::Mlp(m) if m.sort_rows => m,
            _ => return read(self.forward(tensor(obs.to_vec()))),
        };
        let mut sorted = Vec::with_capacity(obs.len());
        let orders = sort_rows_host(obs, os, &mut sorted);
        let x = tensor(sorted);
        let (mut logits, v) = read((m.pi.forward(x.clone()), m.vf.forward(x).flatten::<1>(0, 1)));
        unsort_logits_host(&mut logits, &orders);
        (logits, v)
    }

    /// Check that this network can act on observations of `n_debris` debris.
    ///
    /// # Errors
    /// [`crate::Error::Config`] naming both sizes when the MLP was built for another field size.
    pub fn check_debris(&self, n_debris: usize) -> crate::Result<()> {
        match self {
            ActorCritic::Mlp(m) => {
                let want = self.layout().obs_size(n_debris);
                if m.obs_size != want {
                    return Err(crate::Error::config(
                        "n_debris",
                        format!(
                            "the MLP policy was built for observations of {} floats ({} debris); this field has {n_debris} debris ({want} floats)",
                            m.obs_size,
                            self.layout().objects(m.obs_size).map_or(0, |k| k - 1)
                        ),
                    ));
                }
                Ok(())
            }
            ActorCritic::Objectwise(_) => Ok(()),
        }
    }

    /// The observation layout this network reads.
    pub fn layout(&self) -> ObsLayout {
        let row = match self {
            ActorCritic::Mlp(m) => m.row,
            ActorCritic::Objectwise(m) => m.row,
        };
        ObsLayout::of_row_width(row).expect("built from a layout's row width")
    }

    /// Shapes of the parameter tensors, in the module's visiting order.
    pub fn param_shapes(&self) -> Vec<Vec<usize>> {
        struct Shapes(Vec<Vec<usize>>);
        impl ModuleVisitor for Shapes {
            fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                self.0.push(p.val().dims().to_vec());
            }
        }
        let mut v = Shapes(Vec::new());
        self.visit(&mut v);
        v.0
    }

    /// Every parameter value, tensors in [`Self::param_shapes`] order, flattened (tests and
    /// comparisons: `model.bpk` also stores random parameter ids, so equal networks need not
    /// have equal files).
    pub fn flat_params(&self) -> Vec<f32> {
        struct Flat(Vec<f32>);
        impl ModuleVisitor for Flat {
            fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                let v: Vec<f32> = p.val().into_data().try_to_vec().unwrap_or_default();
                self.0.extend(v);
            }
        }
        let mut v = Flat(Vec::new());
        self.visit(&mut v);
        v.0
    }

    /// Index (in [`Self::param_shapes`] order) of the first parameter tensor holding a NaN or an
    /// infinity, if any.
    pub fn first_non_finite(&self) -> Option<usize> {
        struct Finite {
            at: usize,
            bad: Option<usize>,
        }
        impl ModuleVisitor for Finite {
            fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
                if self.bad.is_none() {
                    let v: Vec<f32> = p.val().into_data().try_to_vec().unwrap_or_default();
                    if !v.iter().all(|x| x.is_finite()) {
                        self.bad = Some(self.at);
                    }
                }
                self.at += 1;
            }
        }
        let mut v = Finite { at: 0, bad: None };
        self.visit(&mut v);
        v.bad
    }

    /// Multiply-accumulates of one forward pass (policy + value) for one observation.
    pub fn macs(&self) -> usize {
        match self {
            ActorCritic::Mlp(m) => m.pi.macs() + m.vf.macs(),
            ActorCritic::Objectwise(m) => m.macs(),
        }
    }

    /// How many networks of this model one gradient computation runs at once: 2 for the MLP
    /// (separate policy and value networks, on two tasks), 1 for the object-wise network
    /// (one shared trunk).
    pub fn concurrent_networks(&self) -> usize {
        match self {
            ActorCritic::Mlp(_) => 2,
            ActorCritic::Objectwise(_) => 1,
        }
    }

    /// Number of scalar parameters (burn's `num_params`, callable without importing burn).
    pub fn parameters(&self) -> usize {
        self.num_params()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn objectwise_with(attention_blocks: usize) -> ActorCritic {
        let cfg = PolicyConfig {
            kind: PolicyKind::Objectwise,
            attention_blocks,
            ..Default::default()
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        ActorCritic::new(&cfg, 50, &mut rng, &crate::ppo::default_device()).unwrap()
    }

    fn run(m: &ActorCritic, obs: Vec<f32>) -> (Vec<f32>, f32) {
        let d = crate::ppo::default_device();
        let n = obs.len();
        let (l, v) = m.forward(Tensor::<2>::from_data(TensorData::new(obs, [1, n]), &d));
        (
            l.into_data().try_to_vec().unwrap(),
            v.into_data().try_to_vec::<f32>().unwrap()[0],
        )
    }

    #[test]
    fn objectwise_is_permutation_equivariant_and_size_free() {
        for blocks in [0, 2] {
            objectwise_equivariant_and_size_free(&objectwise_with(blocks));
        }
    }

    fn objectwise_equivariant_and_size_free(m: &ActorCritic) {
        use crate::env::{AdrEnv, EnvConfig};
        let mut env = AdrEnv::new(EnvConfig::default(), 3).unwrap();
        let a = crate::planner::valid_actions(env.action_masks())
            .next()
            .unwrap();
        env.step(a);
        let obs = env.observation();
        let (l0, v0) = run(m, obs.clone());
        // permute the 50 debris rows (the station row stays last)
        let perm: Vec<usize> = (0..50).map(|i| (i * 7 + 3) % 50).collect();
        let mut p = obs.clone();
        for (new, &old) in perm.iter().enumerate() {
            p[14 + 12 * new..14 + 12 * (new + 1)]
                .copy_from_slice(&obs[14 + 12 * old..14 + 12 * (old + 1)]);
        }
        let (l1, v1) = run(m, p);
        for (new, &old) in perm.iter().enumerate() {
            assert!(
                (l1[new] - l0[old]).abs() < 1e-6,
                "{} vs {}",
                l1[new],
                l0[old]
            );
        }
        assert!((l1[50] - l0[50]).abs() < 1e-6);
        assert!((v1 - v0).abs() < 1e-5, "{v1} vs {v0}");
        // the same network runs on 20 and 100 debris
        for n in [20usize, 100] {
            let env = AdrEnv::new(
                EnvConfig {
                    n_debris: n,
                    ..Default::default()
                },
                1,
            )
            .unwrap();
            let (l, v) = run(m, env.observation());
            assert_eq!(l.len(), n + 1);
            assert!(v.is_finite() && l.iter().all(|x| x.is_finite()));
            assert!(m.check_debris(n).is_ok());
        }
    }

    #[test]
    fn training_forwards_repeat_exactly_with_attention() {
        // burn's attention applies dropout to its weights on autodiff devices unless told not
        // to, from a generator no seed of ours reaches: two forwards would differ
        let cfg = PolicyConfig {
            kind: PolicyKind::Objectwise,
            attention_blocks: 1,
            ..Default::default()
        };
        let d = crate::ppo::default_device().autodiff();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let m = ActorCritic::new(&cfg, 50, &mut rng, &d).unwrap();
        let obs: Vec<f32> = (0..crate::env::obs_size(50))
            .map(|i| (i % 7) as f32 * 0.3 - 0.5)
            .collect();
        let run = || {
            let x = Tensor::<2>::from_data(TensorData::new(obs.clone(), [1, obs.len()]), &d);
            let (l, v) = m.forward(x);
            (
                l.into_data().try_to_vec::<f32>().unwrap(),
                v.into_data().try_to_vec::<f32>().unwrap(),
            )
        };
        assert_eq!(run(), run());
    }

    /// Without attention an object's logit reads its own row and the global features only;
    /// with it, changing another debris' row moves it too.
    #[test]
    fn attention_lets_an_objects_logit_depend_on_the_other_objects() {
        use crate::env::{AdrEnv, EnvConfig};
        let obs = AdrEnv::new(EnvConfig::default(), 3).unwrap().observation();
        let mut other = obs.clone();
        for x in &mut other[14 + 12 * 7..14 + 12 * 8] {
            *x += 0.5; // debris 7's row
        }
        for (blocks, moves) in [(0, false), (1, true)] {
            let m = objectwise_with(blocks);
            let (l0, _) = run(&m, obs.clone());
            let (l1, _) = run(&m, other.clone());
            let moved = (0..50)
                .filter(|&d| d != 7)
                .any(|d| (l0[d] - l1[d]).abs() > 1e-6);
            assert_eq!(moved, moves, "{blocks} attention blocks");
        }
    }

    /// The cost-ordered MLP equals the same weights reading the observation with its rows
    /// sorted on the host (greedy-ratio's cost `f4 + f5`, valid rows first), its debris
    /// logits mapped back; so it is invariant to the numbering of the debris, and row 0 of
    /// what it reads is the greedy choice.
    #[test]
    fn the_cost_ordered_mlp_reads_its_rows_cheapest_first() {
        use crate::env::{AdrEnv, EnvConfig};
        let build = |row_order| {
            let cfg = PolicyConfig {
                row_order,
                ..Default::default()
            };
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
            ActorCritic::new(&cfg, 50, &mut rng, &crate::ppo::default_device()).unwrap()
        };
        let (sorted, given) = (build(RowOrder::Cost), build(RowOrder::Given));
        let mut env = AdrEnv::new(EnvConfig::default(), 4).unwrap();
        for _ in 0..3 {
            let a = crate::planner::valid_actions(env.action_masks())
                .next()
                .unwrap();
            env.step(a);
        }
        let obs = env.observation();
        let row = |k: usize| &obs[14 + 12 * k..14 + 12 * (k + 1)];
        let cost = |k: usize| {
            let r = row(k);
            r[4] + r[5] + (r[2] + r[3]) * 1e-3 + if r[1] > 0.5 { 0.0 } else { 10.0 }
        };
        let mut order: Vec<usize> = (0..50).collect();
        order.sort_by(|&a, &b| cost(a).total_cmp(&cost(b)).then(a.cmp(&b)));
        // greedy-ratio's choice (spec §8.1: least Δv/Δv_rem + Δt/t_rem) is read first
        let ratio = |k: usize| {
            let t = &env.transfers()[k];
            t.dv_km_s / env.dv_rem_km_s() + t.dt_s / env.t_rem_s()
        };
        let greedy = crate::planner::valid_actions(&env.action_masks()[..50])
            .min_by(|&a, &b| ratio(a).total_cmp(&ratio(b)));
        assert_eq!(Some(order[0]), greedy);
        let mut host = obs[..14].to_vec();
        for &k in &order {
            host.extend_from_slice(row(k));
        }
        host.extend_from_slice(row(50));
        let (l_sorted, v_sorted) = run(&sorted, obs.clone());
        let (l_host, v_host) = run(&given, host);
        // visited debris share one row (and cost): any order among them reads the same input,
        // but their logits follow the slot each lands in, so only the others are compared
        let tied = |k: usize| (0..50).any(|o| o != k && cost(o) == cost(k));
        assert!(order.iter().filter(|&&k| !tied(k)).count() > 40);
        for (j, &k) in order.iter().enumerate().filter(|&(_, &k)| !tied(k)) {
            assert!((l_sorted[k] - l_host[j]).abs() < 1e-6, "debris {k}");
        }
        assert!((l_sorted[50] - l_host[50]).abs() < 1e-6);
        assert!((v_sorted - v_host).abs() < 1e-6);
        // inference sorts on the host to the same effect
        let d = crate::ppo::default_device();
        let two = [obs.clone(), obs.clone()].concat();
        let (l2, v2) = sorted.forward_host(&two, 2, &d);
        for k in (0..51).filter(|&k| k == 50 || !tied(k)) {
            assert!((l2[k] - l_sorted[k]).abs() < 1e-6 && (l2[51 + k] - l_sorted[k]).abs() < 1e-6);
        }
        assert!((v2[0] - v_sorted).abs() < 1e-6 && (v2[1] - v_sorted).abs() < 1e-6);
        // renumbering the debris permutes the logits alike and leaves the value alone
        let perm: Vec<usize> = (0..50).map(|i| (i * 7 + 3) % 50).collect();
        let mut p = obs[..14].to_vec();
        for &old in &perm {
            p.extend_from_slice(row(old));
        }
        p.extend_from_slice(row(50));
        let (l_perm, v_perm) = run(&sorted, p);
        for (new, &old) in perm.iter().enumerate().filter(|&(_, &k)| !tied(k)) {
            assert!((l_perm[new] - l_sorted[old]).abs() < 1e-6);
        }
        assert!((v_perm - v_sorted).abs() < 1e-6);
    }

    #[test]
    fn the_mlp_refuses_other_field_sizes_naming_them() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let m = ActorCritic::new(
            &PolicyConfig::default(),
            50,
            &mut rng,
            &crate::ppo::default_device(),
        )
        .unwrap();
        let e = m.check_debris(20).unwrap_err().to_string();
        assert!(
            e.contains("50 debris") && e.contains("20 debris") && e.contains("626"),
            "{e}"
        );
        assert!(m.check_debris(50).is_ok());
    }

    #[test]
    fn orthogonal_rows_or_columns_are_orthonormal_times_gain() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        for (r, c) in [(8, 5), (5, 8)] {
            let w = orthogonal(r, c, 2.0, &mut rng);
            let m = DMatrix::from_row_slice(r, c, &w) / 2.0;
            let g = if r >= c {
                m.transpose() * &m
            } else {
                &m * m.transpose()
            };
            let k = r.min(c);
            assert!((g - DMatrix::<f64>::identity(k, k)).abs().max() < 1e-12);
        }
    }
}
