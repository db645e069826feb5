//! Where a student's disagreements with its search teacher fall, and what they cost.
//!
//! On fields of held-out seeds (never the test cases), a teacher search and its prior (the
//! network whose choices the search refines) act on the same states; the action played is the
//! teacher's with probability `p`, drawn per state, else the prior's. Each line reports, for one
//! scenario and one `p`: the mean debris visited; how often teacher and prior agree; and, on the
//! states where the teacher overrules its prior, how often a student network picks the
//! teacher's action and how often the prior's (elsewhere: how often it picks their common one),
//! and where the teacher's action stands in the prior's own ranking there (its place among the
//! valid actions by the prior's logits, and the prior's probability of it against that of its
//! own choice): a teacher that overrules near-ties of its prior and one that overrules
//! confident choices call for different students.
//!
//! A student whose ~12 % of disagreements were scattered at random would score like the mixture
//! at p ≈ 0.88; one that reproduces the prior's choices exactly where the teacher overrules it
//! scores like p = 0. `configs/README.md` quotes these runs (their outputs are in
//! `results/distill/teacher-mixture/`):
//!
//! ```text
//! cargo run --release --example teacher_mixture -- --p 0,0.5,0.88,1
//! cargo run --release --example teacher_mixture -- --p 1 \
//!     --second puct:policy=checkpoints/objectwise-randomized,sims=400,c=0.5,batch=16
//! cargo run --release --example teacher_mixture -- --teacher beam:top_k=8 \
//!     --prior checkpoints/objectwise-distilled --p 0,0.57,0.88,1 --seed 6000
//! ```

use std::path::PathBuf;

use adr::agents::{Registry, parse_planners};
use adr::env::{AdrEnv, EnvConfig, Scenario};
use adr::mcts::MctsConfig;
use adr::planner::{PlannerFactory, masked_argmax};
use adr::ppo::agent::{checkpoint_net, checkpoint_planner};
use clap::Parser;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

#[derive(Parser)]
struct Args {
    /// The teacher, as on `adr-eval --planners` (one planner).
    #[arg(
        long,
        default_value = "puct:policy=checkpoints/objectwise-randomized,c=0.5,batch=16"
    )]
    teacher: String,
    /// The teacher's prior network.
    #[arg(long, default_value = "checkpoints/objectwise-randomized")]
    prior: PathBuf,
    /// The student network.
    #[arg(long, default_value = "checkpoints/objectwise-distilled")]
    student: PathBuf,
    /// A second search (one planner, as `--teacher`) asked on the same states: where the
    /// teacher overrules its prior, how often it makes the same choice. A teacher whose
    /// exceptions another search (more simulations, another method) does not repeat is partly
    /// noise no student can learn from the state.
    #[arg(long)]
    second: Option<String>,
    /// Probabilities of playing the teacher's action, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0,0.5,0.88,1")]
    p: Vec<f64>,
    /// Fields per scenario (seeds `seed + k`).
    #[arg(long, default_value_t = 40)]
    fields: u64,
    /// First field seed (held out: the test cases are 1000-1099).
    #[arg(long, default_value_t = 5000)]
    seed: u64,
}

/// One episode's counts.
#[derive(Default, Clone, Copy)]
struct Counts {
    visits: usize,
    states: usize,
    /// States where the teacher played its prior's action.
    agree: usize,
    /// Of the others (the teacher overrules its prior), where the student picks the teacher's
    /// action, and where it picks the prior's.
    student_teacher: usize,
    student_prior: usize,
    /// Of the agreeing states, where the student picks the same action.
    student_both: usize,
    /// Of the overruled states, the teacher's action's place in the prior's ranking
    /// (index 0: second, 1: third, 2: fourth or lower), and the summed prior probabilities of
    /// the teacher's action and of the prior's own choice.
    rank: [usize; 3],
    p_teacher: f64,
    p_prior: f64,
    /// With `--second`: of the overruled states, where the second search picks the teacher's
    /// action, and where the prior's; of the agreeing ones, where it picks their common one.
    second_teacher: usize,
    second_prior: usize,
    second_both: usize,
}

/// The one planner that the value of `flag` names, its items split at commas as
/// `adr-eval --planners` splits its argument.
fn one_planner(
    registry: &mut Registry,
    flag: &str,
    text: &str,
) -> adr::Result<Box<dyn PlannerFactory>> {
    let items: Vec<&str> = text.split(',').collect();
    let specs = parse_planners(&items)?;
    let [spec] = specs.as_slice() else {
        return Err(adr::Error::config(flag, "name exactly one planner"));
    };
    registry.build(spec)
}

fn main() -> adr::Result<()> {
    let args = Args::parse();
    let mut registry = Registry::new(MctsConfig::default(), checkpoint_net);
    let teacher = one_planner(&mut registry, "--teacher", &args.teacher)?;
    let second = args
        .second
        .as_deref()
        .map(|text| one_planner(&mut registry, "--second", text))
        .transpose()?;
    // the prior's action is its masked argmax (as its planner plays), read off the logits it
    // ranks the teacher's action by
    let prior = checkpoint_net(&args.prior)?;
    let student = checkpoint_planner(&args.student, None)?;
    for sc in [
        Scenario::Nominal,
        Scenario::ReducedTime,
        Scenario::ReducedFuel,
    ] {
        for &p in &args.p {
            let runs: Vec<Counts> = (0..args.fields)
                .into_par_iter()
                .map(|k| {
                    let seed = args.seed + k;
                    let mut env = AdrEnv::new(EnvConfig::for_scenario(sc), seed)?;
                    let (mut t, mut s) = (teacher.build(), student.build());
                    let mut u = second.as_ref().map(|f| f.build());
                    t.begin_episode(seed);
                    s.begin_episode(seed);
                    if let Some(u) = u.as_mut() {
                        u.begin_episode(seed);
                    }
                    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(7) + 1);
                    let mut net = prior.instance();
                    let layout = net.layout();
                    let (mut obs, mut logits, mut values) = (Vec::new(), Vec::new(), Vec::new());
                    let mut c = Counts::default();
                    while !env.is_done() {
                        obs.resize(env.obs_size_as(layout), 0.0);
                        env.write_observation_as(layout, &mut obs);
                        net.evaluate(&obs, 1, &mut logits, &mut values);
                        let mask = env.action_masks();
                        let (Some(a_t), Some(a_q), Some(a_s)) =
                            (t.act(&env), masked_argmax(&logits, mask), s.act(&env))
                        else {
                            break;
                        };
                        let a_u = u.as_mut().and_then(|u| u.act(&env));
                        c.states += 1;
                        if a_t == a_q {
                            c.agree += 1;
                            c.student_both += (a_s == a_t) as usize;
                            c.second_both += (a_u == Some(a_t)) as usize;
                        } else {
                            c.student_teacher += (a_s == a_t) as usize;
                            c.student_prior += (a_s == a_q) as usize;
                            c.second_teacher += (a_u == Some(a_t)) as usize;
                            c.second_prior += (a_u == Some(a_q)) as usize;
                            let above = (0..mask.len())
                                .filter(|&a| mask[a] && logits[a] > logits[a_t])
                                .count();
                            c.rank[above.clamp(1, 3) - 1] += 1;
                            let z: f64 = (0..mask.len())
                                .filter(|&a| mask[a])
                                .map(|a| f64::from(logits[a] - logits[a_q]).exp())
                                .sum();
                            c.p_teacher += f64::from(logits[a_t] - logits[a_q]).exp() / z;
                            c.p_prior += 1.0 / z;
                        }
                        env.step(if rng.random::<f64>() < p { a_t } else { a_q });
                    }
                    c.visits = env.visited_count();
                    Ok(c)
                })
                .collect::<adr::Result<_>>()?;
            let sum = |f: fn(&Counts) -> usize| runs.iter().map(f).sum::<usize>() as f64;
            let mean = |f: fn(&Counts) -> f64| runs.iter().map(f).sum::<f64>();
            let overruled = sum(|c| c.states) - sum(|c| c.agree);
            println!(
                "{:<8} p = {p:<4} visits {:6.3}  teacher = prior on {:.3} of states | where the \
                 teacher overrules it ({overruled} states): student = teacher {:.3}, student = \
                 prior {:.3}; there the teacher's action is the prior's 2nd / 3rd / lower choice \
                 on {:.2} / {:.2} / {:.2}, at prior probability {:.2} against {:.2} | elsewhere \
                 student = both {:.3}",
                sc.name(),
                sum(|c| c.visits) / runs.len() as f64,
                sum(|c| c.agree) / sum(|c| c.states),
                sum(|c| c.student_teacher) / overruled.max(1.0),
                sum(|c| c.student_prior) / overruled.max(1.0),
                sum(|c| c.rank[0]) / overruled.max(1.0),
                sum(|c| c.rank[1]) / overruled.max(1.0),
                sum(|c| c.rank[2]) / overruled.max(1.0),
                mean(|c| c.p_teacher) / overruled.max(1.0),
                mean(|c| c.p_prior) / overruled.max(1.0),
                sum(|c| c.student_both) / sum(|c| c.agree).max(1.0),
            );
            if second.is_some() {
                println!(
                    "{:<8} p = {p:<4} second search: where the teacher overrules its prior, \
                     second = teacher {:.3}, second = prior {:.3}; elsewhere second = both {:.3}",
                    sc.name(),
                    sum(|c| c.second_teacher) / overruled.max(1.0),
                    sum(|c| c.second_prior) / overruled.max(1.0),
                    sum(|c| c.second_both) / sum(|c| c.agree).max(1.0),
                );
            }
        }
    }
    Ok(())
}
