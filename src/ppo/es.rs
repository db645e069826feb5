//! Evolution strategies on a policy network's weights (trial).
//!
//! The object-wise network acts by its masked argmax, and that deterministic policy is what
//! every table measures; PPO optimises the return of the sampled policy and distillation the
//! agreement with a teacher. This optimises the argmax policy's mean visits directly: OpenAI's
//! ES (Salimans et al., 2017), antithetic Gaussian perturbations of the policy's weights (every
//! weight the logits depend on: the trunk, which the value shares, and the policy head; the
//! value head's own layers untouched), fitness the mean visits on a batch of fields shared by every member of
//! a generation, centred ranks, an Adam step.

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Tensor, TensorData};

use crate::error::{Error, Result};
use crate::ppo::model::ActorCritic;

struct Collect(Vec<f32>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let v = param
            .val()
            .into_data()
            .convert::<f32>()
            .try_into_vec::<f32>()
            .expect("f32 weights");
        self.0.extend(v);
    }
}

struct Replace<'a> {
    theta: &'a [f32],
    at: usize,
}

impl ModuleMapper for Replace<'_> {
    fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let theta = self.theta;
        let at = &mut self.at;
        p.map(|t| {
            let dims = t.dims();
            let n: usize = dims.iter().product();
            let data = TensorData::new(theta[*at..*at + n].to_vec(), dims.to_vec());
            *at += n;
            Tensor::<D>::from_data(data, &t.device())
        })
    }
}

fn objectwise(model: &ActorCritic) -> Result<&crate::ppo::model::ObjectwiseActorCritic> {
    match model {
        ActorCritic::Objectwise(m) => Ok(m),
        ActorCritic::Mlp(_) => Err(Error::config(
            "es.init",
            "evolution strategies take an object-wise network",
        )),
    }
}

/// The policy's weights (every parameter the logits depend on: all but the value head's own
/// layers), in a fixed order.
///
/// # Errors
/// [`Error::Config`] for an MLP network.
pub fn policy_vector(model: &ActorCritic) -> Result<Vec<f32>> {
    let m = objectwise(model)?;
    let mut c = Collect(Vec::new());
    m.row_in.visit(&mut c);
    m.glob_in.visit(&mut c);
    c.visit_float(&m.station);
    for a in &m.attention {
        a.visit(&mut c);
    }
    for l in &m.trunk {
        l.visit(&mut c);
    }
    m.pi_head.visit(&mut c);
    Ok(c.0)
}

/// `model` with its policy's weights replaced by `theta` (in [`policy_vector`]'s order).
///
/// # Errors
/// [`Error::Config`] for an MLP network or a vector of another length.
pub fn with_policy_vector(model: &ActorCritic, theta: &[f32]) -> Result<ActorCritic> {
    let want = policy_vector(model)?.len();
    if theta.len() != want {
        return Err(Error::config(
            "es.theta",
            format!("{} weights for a policy of {want}", theta.len()),
        ));
    }
    let m = objectwise(model)?.clone();
    let mut r = Replace { theta, at: 0 };
    let out = crate::ppo::model::ObjectwiseActorCritic {
        row_in: m.row_in.map(&mut r),
        glob_in: m.glob_in.map(&mut r),
        station: r.map_float(m.station),
        attention: m.attention.into_iter().map(|a| a.map(&mut r)).collect(),
        trunk: m.trunk.into_iter().map(|l| l.map(&mut r)).collect(),
        pi_head: m.pi_head.map(&mut r),
        value: m.value,
        relu: m.relu,
        row: m.row,
    };
    debug_assert_eq!(r.at, theta.len());
    Ok(ActorCritic::Objectwise(out))
}

/// Centred ranks in [−0.5, 0.5] (ties by index), the fitness shaping of OpenAI's ES.
pub fn centred_ranks(f: &[f64]) -> Vec<f64> {
    let n = f.len();
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by(|&a, &b| f[a].total_cmp(&f[b]).then(a.cmp(&b)));
    let mut r = vec![0.0; n];
    for (rank, &i) in idx.iter().enumerate() {
        r[i] = if n > 1 {
            rank as f64 / (n - 1) as f64 - 0.5
        } else {
            0.0
        };
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{AdrEnv, EnvConfig, Scenario};
    use crate::ppo::config::{PolicyConfig, PolicyKind};
    use crate::ppo::host::HostNet;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn net(kind: PolicyKind, attention_blocks: usize, seed: u64) -> ActorCritic {
        let cfg = PolicyConfig {
            kind,
            attention_blocks,
            ..PolicyConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        ActorCritic::new(&cfg, 10, &mut rng, &crate::ppo::default_device()).unwrap()
    }

    fn outputs(m: &ActorCritic) -> (Vec<f32>, Vec<f32>) {
        let env = AdrEnv::new(
            EnvConfig {
                n_debris: 10,
                ..EnvConfig::for_scenario(Scenario::Nominal)
            },
            3,
        )
        .unwrap();
        let obs = env.observation_as(m.layout());
        let (mut l, mut v) = (Vec::new(), Vec::new());
        HostNet::new(m).forward(&obs, 1, &mut l, &mut v);
        (l, v)
    }

    #[test]
    fn the_policy_vector_round_trips_and_carries_the_logits() {
        for blocks in [0, 1] {
            let a = net(PolicyKind::Objectwise, blocks, 1);
            let b = net(PolicyKind::Objectwise, blocks, 2);
            let (ta, tb) = (policy_vector(&a).unwrap(), policy_vector(&b).unwrap());
            assert_eq!(ta.len(), tb.len());
            assert_ne!(ta, tb);
            // a's own weights give a back, value and logits alike
            let same = with_policy_vector(&a, &ta).unwrap();
            assert_eq!(outputs(&same), outputs(&a));
            assert_eq!(policy_vector(&same).unwrap(), ta);
            // b's policy weights in a: b's logits (the value reads a's head over b's trunk)
            let mixed = with_policy_vector(&a, &tb).unwrap();
            let ((lm, _), (la, _), (lb, _)) = (outputs(&mixed), outputs(&a), outputs(&b));
            assert_eq!(lm, lb);
            assert_ne!(lm, la);
        }
    }

    #[test]
    fn a_wrong_vector_or_an_mlp_is_refused() {
        let a = net(PolicyKind::Objectwise, 0, 1);
        let t = policy_vector(&a).unwrap();
        let e = with_policy_vector(&a, &t[1..]).unwrap_err().to_string();
        assert!(e.contains("es.theta"), "{e}");
        let mlp = net(PolicyKind::Mlp, 0, 1);
        let e = policy_vector(&mlp).unwrap_err().to_string();
        assert!(e.contains("es.init"), "{e}");
    }

    #[test]
    fn centred_ranks_span_minus_a_half_to_a_half() {
        assert_eq!(
            centred_ranks(&[3.0, -1.0, 10.0, 0.5, 0.5]),
            vec![0.25, -0.5, 0.5, -0.25, 0.0]
        );
        assert_eq!(centred_ranks(&[7.0]), vec![0.0]);
    }
}
