//! Generalised advantage estimation as SB3's `compute_returns_and_advantage`,
//! on plain f32 buffers indexed `[step * n_envs + env]`.

/// Fill `advantages` and `returns` for a rollout.
///
/// `episode_starts[s*n+e]` is true when the observation at step s began a new episode;
/// `last_dones[e]` whether the last step ended an episode; `last_values[e]` the value of the
/// observation after the rollout. Rewards of truncated steps must already include γ·V(final obs).
///
/// # Panics
/// If the buffer lengths disagree.
#[allow(clippy::too_many_arguments)]
pub fn compute_gae(
    rewards: &[f32],
    values: &[f32],
    episode_starts: &[bool],
    last_values: &[f32],
    last_dones: &[bool],
    n_envs: usize,
    gamma: f32,
    lambda: f32,
    advantages: &mut [f32],
    returns: &mut [f32],
) {
    let len = rewards.len();
    assert!(
        values.len() == len
            && episode_starts.len() == len
            && advantages.len() == len
            && returns.len() == len
    );
    assert!(
        last_values.len() == n_envs && last_dones.len() == n_envs && len.is_multiple_of(n_envs)
    );
    let n_steps = len / n_envs;
    for e in 0..n_envs {
        let mut last_gae = 0.0f32;
        for s in (0..n_steps).rev() {
            let i = s * n_envs + e;
            let (next_non_terminal, next_value) = if s + 1 == n_steps {
                (if last_dones[e] { 0.0 } else { 1.0 }, last_values[e])
            } else {
                let j = (s + 1) * n_envs + e;
                (if episode_starts[j] { 0.0 } else { 1.0 }, values[j])
            };
            let delta = rewards[i] + gamma * next_value * next_non_terminal - values[i];
            last_gae = delta + gamma * lambda * next_non_terminal * last_gae;
            advantages[i] = last_gae;
            returns[i] = last_gae + values[i];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(r: &[f32], v: &[f32], starts: &[bool], lv: f32, ld: bool, g: f32, l: f32) -> Vec<f32> {
        let mut a = vec![0.0; r.len()];
        let mut ret = vec![0.0; r.len()];
        compute_gae(r, v, starts, &[lv], &[ld], 1, g, l, &mut a, &mut ret);
        for i in 0..r.len() {
            assert!((ret[i] - (a[i] + v[i])).abs() < 1e-6);
        }
        a
    }

    #[test]
    fn lambda_zero_is_the_one_step_td_error() {
        let a = run(
            &[1.0, 2.0, 3.0],
            &[0.5, 1.0, 1.5],
            &[true, false, false],
            2.0,
            false,
            0.9,
            0.0,
        );
        let want = [
            1.0 + 0.9 * 1.0 - 0.5,
            2.0 + 0.9 * 1.5 - 1.0,
            3.0 + 0.9 * 2.0 - 1.5,
        ];
        for i in 0..3 {
            assert!((a[i] - want[i]).abs() < 1e-6, "{a:?}");
        }
    }

    #[test]
    fn episode_boundary_and_termination_stop_the_bootstrap() {
        // steps 0,1 are one episode that terminates after step 1 (step 2 starts a new one);
        // the last step terminates too, so the last value is not used.
        let (g, l) = (0.9f32, 0.5f32);
        let r = [1.0, 1.0, -0.5];
        let v = [2.0, 1.0, 0.5];
        let a = run(&r, &v, &[true, false, true], 100.0, true, g, l);
        let d2 = -0.5 - 0.5;
        let d1 = 1.0 - 1.0; // no bootstrap across the boundary
        let d0 = 1.0 + g * 1.0 - 2.0;
        let want = [d0 + g * l * d1, d1, d2];
        for i in 0..3 {
            assert!((a[i] - want[i]).abs() < 1e-6, "{a:?} vs {want:?}");
        }
    }

    #[test]
    fn truncated_rollout_end_bootstraps_from_the_last_value() {
        let (g, l) = (0.99f32, 0.95f32);
        let a = run(&[0.0, 0.0], &[0.0, 0.0], &[true, false], 10.0, false, g, l);
        assert!((a[1] - g * 10.0).abs() < 1e-5);
        assert!((a[0] - g * l * g * 10.0).abs() < 1e-5);
        // two envs interleaved give the same as each alone
        let mut adv = vec![0.0; 4];
        let mut ret = vec![0.0; 4];
        compute_gae(
            &[0.0, 1.0, 0.0, 1.0],
            &[0.0; 4],
            &[true, true, false, false],
            &[10.0, 0.0],
            &[false, true],
            2,
            g,
            l,
            &mut adv,
            &mut ret,
        );
        assert!((adv[2] - g * 10.0).abs() < 1e-5 && (adv[3] - 1.0).abs() < 1e-6);
    }
}
