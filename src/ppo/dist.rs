//! The masked categorical distribution (as sb3-contrib's `MaskableCategorical`).
//!
//! Masked logits are replaced by [`MASKED_LOGIT`] before the log-softmax, so a
//! masked action's probability is exactly 0 in f32 and it adds nothing to the
//! entropy, which therefore sums only over valid actions. A row whose mask is
//! all false cannot occur in the ADR environment (such a state is terminal and
//! reset); it is handled without NaN by treating every action of that row as
//! valid, and sampling/argmax then fall back to a uniform choice.

use burn::tensor::{Bool, Tensor, activation};
use rand::Rng;

/// The logit that masked actions get (sb3-contrib uses −1e8).
pub const MASKED_LOGIT: f32 = -1e8;

/// Masked log-probabilities.
///
/// # Shapes
/// logits `[B, A]`, valid `[B, A]` → `[B, A]`.
pub fn masked_log_probs(logits: Tensor<2>, valid: Tensor<2, Bool>) -> Tensor<2> {
    let invalid = valid.bool_not();
    activation::log_softmax(logits.mask_fill(invalid, MASKED_LOGIT), 1)
}

/// Entropy of each row over its valid actions.
///
/// # Shapes
/// log_probs `[B, A]`, valid `[B, A]` → `[B]`.
pub fn entropy(log_probs: Tensor<2>, valid: Tensor<2, Bool>) -> Tensor<1> {
    let p = log_probs.clone().exp();
    let plogp = p.mul(log_probs).mask_fill(valid.bool_not(), 0.0);
    plogp.sum_dim(1).neg().flatten::<1>(0, 1)
}

/// Masked log-softmax of one row on the CPU (f64), all-false masks treated as all valid.
pub fn log_probs_row(logits: &[f32], mask: &[bool]) -> Vec<f64> {
    let any = mask.iter().any(|&m| m);
    let ok = |i: usize| !any || mask[i];
    let max = (0..logits.len())
        .filter(|&i| ok(i))
        .map(|i| logits[i] as f64)
        .fold(f64::NEG_INFINITY, f64::max);
    let lse = max
        + (0..logits.len())
            .filter(|&i| ok(i))
            .map(|i| (logits[i] as f64 - max).exp())
            .sum::<f64>()
            .ln();
    (0..logits.len())
        .map(|i| {
            if ok(i) {
                logits[i] as f64 - lse
            } else {
                f64::NEG_INFINITY
            }
        })
        .collect()
}

/// Sample an action of one row; returns (action, log-probability). Never returns a masked action.
pub fn sample_row<R: Rng + ?Sized>(logits: &[f32], mask: &[bool], rng: &mut R) -> (usize, f32) {
    let lp = log_probs_row(logits, mask);
    let u: f64 = rng.random();
    let mut acc = 0.0;
    let mut last_valid = 0;
    for (i, &l) in lp.iter().enumerate() {
        if l == f64::NEG_INFINITY {
            continue;
        }
        last_valid = i;
        acc += l.exp();
        if u < acc {
            return (i, l as f32);
        }
    }
    (last_valid, lp[last_valid] as f32)
}

/// The most probable valid action of one row (ties: lowest index).
pub fn argmax_row(logits: &[f32], mask: &[bool]) -> usize {
    let any = mask.iter().any(|&m| m);
    let mut best = (f32::NEG_INFINITY, 0usize);
    let mut found = false;
    for (i, &l) in logits.iter().enumerate() {
        if (!any || mask[i]) && (!found || l > best.0) {
            best = (l, i);
            found = true;
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};
    use rand::SeedableRng;

    fn dev() -> Device {
        crate::ppo::default_device()
    }

    #[test]
    fn masked_probabilities_are_exactly_zero_and_entropy_is_by_hand() {
        let d = dev();
        let logits =
            Tensor::<2>::from_data(TensorData::new(vec![1.0f32, 2.0, 3.0, 50.0], [1, 4]), &d);
        let valid = Tensor::<2, Bool>::from_data(
            TensorData::new(vec![true, true, true, false], [1, 4]),
            &d,
        );
        let lp = masked_log_probs(logits, valid.clone());
        let p: Vec<f32> = lp.clone().exp().into_data().try_to_vec().unwrap();
        assert_eq!(p[3], 0.0);
        let z = 1f64.exp() + 2f64.exp() + 3f64.exp();
        let want = [1f64.exp() / z, 2f64.exp() / z, 3f64.exp() / z];
        for i in 0..3 {
            assert!((p[i] as f64 - want[i]).abs() < 1e-6);
        }
        let h: Vec<f32> = entropy(lp, valid).into_data().try_to_vec().unwrap();
        let want_h: f64 = -want.iter().map(|p| p * p.ln()).sum::<f64>();
        assert!((h[0] as f64 - want_h).abs() < 1e-5, "{} vs {want_h}", h[0]);
    }

    #[test]
    fn uniform_logits_have_entropy_ln_k() {
        let d = dev();
        let mask = vec![true, false, true, true, false, true, false];
        let k = mask.iter().filter(|&&m| m).count();
        let logits = Tensor::<2>::zeros([1, 7], &d);
        let valid = Tensor::<2, Bool>::from_data(TensorData::new(mask, [1, 7]), &d);
        let h: Vec<f32> = entropy(masked_log_probs(logits, valid.clone()), valid)
            .into_data()
            .try_to_vec()
            .unwrap();
        assert!(((h[0] as f64).exp() - k as f64).abs() < 1e-4);
    }

    #[test]
    fn all_false_mask_gives_no_nan() {
        let d = dev();
        let logits = Tensor::<2>::from_data(TensorData::new(vec![0.5f32, -1.0, 2.0], [1, 3]), &d);
        let valid = Tensor::<2, Bool>::from_data(TensorData::new(vec![false; 3], [1, 3]), &d);
        let lp: Vec<f32> = masked_log_probs(logits, valid.clone())
            .into_data()
            .try_to_vec()
            .unwrap();
        assert!(lp.iter().all(|v| v.is_finite()));
        let (a, l) = sample_row(
            &[0.5, -1.0, 2.0],
            &[false; 3],
            &mut rand_chacha::ChaCha8Rng::seed_from_u64(0),
        );
        assert!(a < 3 && l.is_finite());
        assert_eq!(argmax_row(&[0.5, -1.0, 2.0], &[false; 3]), 2);
    }

    #[test]
    fn sampling_never_returns_a_masked_action() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let logits: Vec<f32> = (0..51).map(|i| (i as f32 * 0.37).sin() * 5.0).collect();
        let mask: Vec<bool> = (0..51).map(|i| i % 3 != 0).collect();
        let mut counts = [0usize; 51];
        for _ in 0..100_000 {
            let (a, lp) = sample_row(&logits, &mask, &mut rng);
            assert!(mask[a]);
            assert!(lp <= 0.0);
            counts[a] += 1;
        }
        // frequencies follow the masked softmax
        let lp = log_probs_row(&logits, &mask);
        for i in 0..51 {
            if mask[i] {
                let f = counts[i] as f64 / 1e5;
                assert!(
                    (f - lp[i].exp()).abs() < 0.01,
                    "action {i}: {f} vs {}",
                    lp[i].exp()
                );
            }
        }
        assert!(mask[argmax_row(&logits, &mask)]);
    }
}
