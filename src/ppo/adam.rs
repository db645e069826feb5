//! Adam in one pass over each parameter on the CPU backends.
//!
//! burn's `Adam` updates a parameter in about fifteen whole-tensor operations (each moment's
//! decay and update, the square, the square root, the bias corrections, the step), every one a
//! pass over memory and a fresh buffer. At SB3's minibatch of 64 rows that, not the network's
//! arithmetic, was a fifth of all training time for the 2×256 MLP (perf). [`FusedAdam`] does the
//! same float operations, in the same order and in `f32`, element by element in one loop (in
//! blocks on rayon's threads), so
//! its parameters and moments equal burn's bit for bit (tested against `burn::optim::Adam`).
//! It keeps burn's state type ([`AdamState`]), so the optimizer record it writes and reads is
//! burn's: checkpoints and resumes are unchanged. On the GPU backends the loop would copy every
//! tensor to the host, so [`optimizer`] keeps burn's own Adam there.

use burn::optim::{
    AdamConfig, AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer,
};
use burn::tensor::{Device, Tensor, TensorData};
use rayon::prelude::*;

use crate::ppo::config::BackendKind;

/// SB3's (torch's) Adam moments: β₁ = 0.9, β₂ = 0.999.
const BETA_1: f32 = 0.9;
const BETA_2: f32 = 0.999;
/// Elements per block of the update loop on rayon's threads.
const CHUNK: usize = 1 << 14;

/// Adam (β₁ 0.9, β₂ 0.999, no weight decay, no AMSGrad) computed in one loop per parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FusedAdam {
    /// ε, added to √v̂ (as burn's and torch's Adam do).
    pub epsilon: f32,
}

/// The optimizer of a training run on `backend`: [`FusedAdam`] on the CPU backends, burn's
/// Adam elsewhere; the same moments and ε either way.
pub fn optimizer(epsilon: f64, backend: BackendKind) -> ModuleOptimizer {
    match backend {
        BackendKind::Flex | BackendKind::Ndarray => ModuleOptimizer::from(FusedAdam {
            epsilon: epsilon as f32,
        }),
        BackendKind::Cuda | BackendKind::Wgpu => AdamConfig::new()
            .with_beta_1(BETA_1)
            .with_beta_2(BETA_2)
            .with_epsilon(epsilon as f32)
            .init(),
    }
}

fn to_vec<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .try_into_vec::<f32>()
        .expect("optimizer tensors are f32")
}

fn from_vec<const D: usize>(v: Vec<f32>, shape: &[usize], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(v, shape.to_vec()), device)
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        let device = tensor.device();
        let shape = tensor.dims().to_vec();
        let mut p = to_vec(tensor);
        let g = to_vec(grad);
        let (c1, c2) = (1.0 - BETA_1, 1.0 - BETA_2);
        let first = state.is_none();
        let (mut m, mut v, time) = match state {
            Some(s) => {
                let s = s.momentum;
                (to_vec(s.moment_1), to_vec(s.moment_2), s.time + 1)
            }
            None => (vec![0.0; g.len()], vec![0.0; g.len()], 1),
        };
        // burn's bias corrections, as it computes them
        let t = time as i32;
        let bc2_sqrt = (1.0 - BETA_2.powi(t)).sqrt();
        let combined = bc2_sqrt / (1.0 - BETA_1.powi(t));
        let eps = self.epsilon * bc2_sqrt;
        let lr = lr as f32;
        let one = |p: &mut f32, m: &mut f32, v: &mut f32, g: f32| {
            if first {
                *m = g * c1;
                *v = (g * g) * c2;
            } else {
                *m = *m * BETA_1 + g * c1;
                *v = *v * BETA_2 + (g * g) * c2;
            }
            let update = (*m * combined) / (v.sqrt() + eps);
            *p -= update * lr;
        };
        // element-wise, so blocks on rayon's threads give the same numbers as one loop
        p.par_chunks_mut(CHUNK)
            .zip(m.par_chunks_mut(CHUNK))
            .zip(v.par_chunks_mut(CHUNK))
            .zip(g.par_chunks(CHUNK))
            .for_each(|(((p, m), v), g)| {
                for (((p, m), v), &g) in p.iter_mut().zip(m).zip(v).zip(g) {
                    one(p, m, v, g);
                }
            });
        let state = AdamState::new(AdaptiveMomentumState::new(
            time,
            from_vec(m, &shape, &device),
            from_vec(v, &shape, &device),
        ));
        (from_vec(p, &shape, &device), Some(state))
    }

    fn to_device<const D: usize>(mut state: Self::State<D>, device: &Device) -> Self::State<D> {
        state.momentum = state.momentum.to_device(device);
        state
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::{Linear, LinearConfig};
    use burn::optim::GradientsParams;

    fn weights(m: &Linear) -> Vec<f32> {
        let mut v = to_vec(m.weight.val());
        v.extend(to_vec(m.bias.as_ref().unwrap().val()));
        v
    }

    /// Three steps of each optimizer from the same layer and gradients, saved and reloaded in
    /// between, with the learning rate changing as a schedule would change it.
    #[test]
    fn equals_burns_adam_bit_for_bit_and_reads_its_record() {
        let d = crate::ppo::default_device().autodiff();
        // 200 × 100 weights: more than one block of the parallel loop
        let layer = LinearConfig::new(200, 100).init(&d);
        const { assert!(200 * 100 > CHUNK) };
        let input = Tensor::<2>::from_data(
            TensorData::new(
                (0..600).map(|i| (i as f32 * 0.37).sin()).collect(),
                [3, 200],
            ),
            &d,
        );
        let burns = || AdamConfig::new().with_epsilon(1e-5).init();
        let fused = || optimizer(1e-5, BackendKind::Flex);
        let w0 = weights(&layer);
        let (mut a, mut b) = (layer.clone(), layer);
        let (mut oa, mut ob) = (burns(), fused());
        for (k, lr) in [3e-3, 1e-3, 2.5e-4].into_iter().enumerate() {
            let loss = |m: &Linear| {
                let y = m.forward(input.clone());
                (y.clone() * y).sum().mul_scalar(1.0 + k as f32)
            };
            let ga = GradientsParams::from_grads(loss(&a).backward(), &a);
            let gb = GradientsParams::from_grads(loss(&b).backward(), &b);
            a = oa.step(lr, a, ga);
            b = ob.step(lr, b, gb);
            assert_eq!(weights(&a), weights(&b), "step {k}");
            // burn's record into the fused optimizer and back: the next step is unchanged
            let rec = oa.to_record();
            ob = fused().load_record(rec);
            oa = burns().load_record(ob.to_record());
        }
        assert_ne!(weights(&a), w0, "the steps moved the weights");
    }
}
