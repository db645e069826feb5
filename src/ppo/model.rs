//! Policy and value networks as burn modules.
//!
//! [`ActorCritic`] is an enum of architectures behind one `forward(obs) ->
//! (logits, value)`: the study's [`MlpActorCritic`] (two separate MLPs, as SB3
//! builds them for `net_arch=[256, 256]`) today, and room for a second one.
//! Initialisation is orthogonal (gains √2 hidden, 0.01 policy head, 1.0 value
//! head) with zero biases, drawn from our own seeded RNG so that a seed fixes
//! the network on every backend.

use burn::module::{Module, Param};
use burn::nn::Linear;
use burn::tensor::{Device, Tensor, TensorData, activation};
use nalgebra::DMatrix;
use rand::Rng;

use crate::ppo::config::{Activation, PolicyConfig, PolicyKind};

/// A feed-forward stack of linear layers with an activation between them (none after the last).
#[derive(Module, Debug)]
pub struct Mlp {
    layers: Vec<Linear>,
    relu: bool,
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
                    activation::tanh(x)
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
    pi: Mlp,
    vf: Mlp,
    obs_size: usize,
    n_actions: usize,
}

impl MlpActorCritic {
    /// # Shapes
    /// obs `[B, obs_size]` → logits `[B, n_actions]`, value `[B]`.
    pub fn forward(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<1>) {
        let logits = self.pi.forward(obs.clone());
        let value = self.vf.forward(obs).flatten::<1>(0, 1);
        (logits, value)
    }
}

/// A policy network of any supported architecture.
#[derive(Module, Debug)]
pub enum ActorCritic {
    /// Two separate MLPs over the flat observation.
    Mlp(MlpActorCritic),
}

impl ActorCritic {
    /// Build the network of `cfg` for `n_debris` debris, initialised from `rng`, on `device`.
    pub fn new<R: Rng + ?Sized>(
        cfg: &PolicyConfig,
        n_debris: usize,
        rng: &mut R,
        device: &Device,
    ) -> crate::Result<Self> {
        let obs = crate::env::obs_size(n_debris);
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
                }))
            }
            PolicyKind::Objectwise => Err(crate::Error::config(
                "policy.kind",
                "objectwise is not implemented yet",
            )),
        }
    }

    /// # Shapes
    /// obs `[B, obs_size]` → logits `[B, n_actions]`, value `[B]`.
    pub fn forward(&self, obs: Tensor<2>) -> (Tensor<2>, Tensor<1>) {
        match self {
            ActorCritic::Mlp(m) => m.forward(obs),
        }
    }

    /// Check that this network can act on observations of `n_debris` debris.
    ///
    /// # Errors
    /// [`crate::Error::Config`] naming both sizes when the MLP was built for another field size.
    pub fn check_debris(&self, n_debris: usize) -> crate::Result<()> {
        match self {
            ActorCritic::Mlp(m) => {
                let want = crate::env::obs_size(n_debris);
                if m.obs_size != want {
                    return Err(crate::Error::config(
                        "n_debris",
                        format!(
                            "the MLP policy was built for observations of {} floats ({} debris); this field has {n_debris} debris ({want} floats)",
                            m.obs_size,
                            (m.obs_size - 14) / 12 - 1
                        ),
                    ));
                }
                Ok(())
            }
        }
    }

    /// Multiply-accumulates of one forward pass (policy + value) for one observation.
    pub fn macs(&self) -> usize {
        match self {
            ActorCritic::Mlp(m) => m.pi.macs() + m.vf.macs(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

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
