//! Invariants of the cart-pole that hold for every state, checked with proptest.

use cartpole_rl::tasks::cartpole::{Action, Params, is_terminal, step};
use cartpole_rl::tasks::{Batch, Dynamics, Episode, Status, Task, acrobot, swingup};
use proptest::prelude::*;

fn state_in_bounds() -> impl Strategy<Value = [f64; 4]> {
    (-2.4f64..2.4, -5.0f64..5.0, -0.2094f64..0.2094, -5.0f64..5.0)
        .prop_map(|(a, b, c, d)| [a, b, c, d])
}

fn action() -> impl Strategy<Value = Action> {
    prop_oneof![Just(Action::Left), Just(Action::Right)]
}

proptest! {
    #[test]
    fn negating_the_state_and_the_action_negates_the_next_state(s in state_in_bounds(), a in action()) {
        let p = Params::default();
        let next = step(&p, &s, a);
        let mirrored = step(&p, &s.map(|v| -v), a.mirrored());
        prop_assert_eq!(mirrored.map(f64::to_bits), next.map(|v| (-v).to_bits()));
    }

    #[test]
    fn steps_from_bounded_states_stay_finite(s in state_in_bounds(), actions in prop::collection::vec(action(), 1..200)) {
        let p = Params::default();
        let mut state = s;
        for a in actions {
            state = step(&p, &state, a);
            prop_assert!(state.iter().all(|v| v.is_finite()), "{:?}", state);
        }
    }

    #[test]
    fn the_same_seed_gives_the_same_episodes(seed in any::<u64>(), actions in prop::collection::vec(action(), 1..600)) {
        let run = || {
            let mut env = Episode::new(Params::default(), seed);
            let mut states = Vec::new();
            for a in &actions {
                if env.status() != Status::Running {
                    env.reset();
                }
                env.step(a.index(), 0.0).unwrap();
                states.push(env.state().map(f64::to_bits));
            }
            states
        };
        prop_assert_eq!(run(), run());
    }

    #[test]
    fn the_batch_equals_stepping_each_lane_alone(
        seeds in prop::collection::vec(any::<u64>(), 1..8),
        actions in prop::collection::vec(any::<u64>(), 1..300),
    ) {
        let p = Params::default();
        let mut batch = Batch::new(p, seeds.iter().copied());
        let mut singles: Vec<Episode<Params>> = seeds.iter().map(|s| Episode::new(p, *s)).collect();
        for bits in actions {
            let step_actions: Vec<usize> =
                (0..seeds.len()).map(|i| ((bits >> i) & 1) as usize).collect();
            batch.reset_done();
            batch.step(&step_actions, None);
            for (i, env) in singles.iter_mut().enumerate() {
                if env.status() != Status::Running {
                    env.reset();
                }
                env.step(step_actions[i], 0.0).unwrap();
                prop_assert_eq!(env.state().map(f64::to_bits), batch.state(i).map(f64::to_bits));
                prop_assert_eq!(env.status(), batch.status(i));
                prop_assert_eq!(env.steps(), batch.steps(i));
            }
        }
    }
}

#[test]
fn termination_is_strictly_beyond_the_thresholds() {
    let p = Params::default();
    for sign in [1.0f64, -1.0] {
        let outward = |v: f64| {
            if sign > 0.0 {
                v.next_up()
            } else {
                v.next_down()
            }
        };
        let x = sign * p.x_threshold;
        assert!(!is_terminal(&p, &[x, 0.0, 0.0, 0.0]));
        assert!(is_terminal(&p, &[outward(x), 0.0, 0.0, 0.0]));
        let th = sign * p.theta_threshold_radians;
        assert!(!is_terminal(&p, &[0.0, 0.0, th, 0.0]));
        assert!(is_terminal(&p, &[0.0, 0.0, outward(th), 0.0]));
    }
}

#[test]
fn an_episode_ends_terminated_or_truncated_never_both() {
    let mut env = Episode::new(Params::default(), 3);
    let mut episodes = 0;
    let mut t = 0u64;
    while episodes < 50 {
        // A weak controller so that some episodes reach the limit and some fall.
        let th = env.state()[2] + 0.2 * env.state()[3];
        let a = if (th > 0.0) ^ t.is_multiple_of(7) {
            Action::Right
        } else {
            Action::Left
        };
        let r = env.step(a.index(), 0.0).unwrap();
        assert!(!(r.terminated && r.truncated));
        if r.truncated {
            assert_eq!(env.steps(), 500);
        }
        if r.done() {
            episodes += 1;
            env.reset();
        }
        t += 1;
    }
}

proptest! {
    #[test]
    fn every_task_stays_finite_and_ends_exactly_one_way(
        task in 0usize..4,
        seed in any::<u64>(),
        actions in prop::collection::vec(0usize..3, 1..400),
    ) {
        let task = Task::all_defaults()[task];
        let mut env = cartpole_rl::tasks::Env::new(&task, seed);
        for a in actions {
            let a = a % task.actions();
            if env.status() != Status::Running {
                env.reset();
            }
            let r = env.step(a).unwrap();
            prop_assert!(!(r.terminated && r.truncated));
            prop_assert!(r.reward.is_finite());
            prop_assert!(env.state().iter().all(|v| v.is_finite()), "{:?}", env.state());
            prop_assert!(env.observation().iter().all(|v| v.is_finite()));
            if r.truncated {
                prop_assert_eq!(Some(env.steps()), task.max_episode_steps());
            }
        }
    }

    #[test]
    fn acrobot_angles_stay_wrapped_and_velocities_bounded(
        seed in any::<u64>(),
        actions in prop::collection::vec(0usize..3, 1..300),
    ) {
        let p = acrobot::Params::default();
        let mut env = Episode::new(p, seed);
        for a in actions {
            if env.status() != Status::Running {
                env.reset();
            }
            env.step(a, 0.0).unwrap();
            let s = env.state();
            prop_assert!(s[0].abs() <= std::f64::consts::PI && s[1].abs() <= std::f64::consts::PI);
            prop_assert!(s[2].abs() <= p.max_vel_1 && s[3].abs() <= p.max_vel_2);
        }
    }

    #[test]
    fn the_swing_up_mirrors_like_the_cart_pole(
        x in -2.0f64..2.0, xd in -3.0f64..3.0, th in -3.0f64..3.0, thd in -8.0f64..8.0,
        a in 0usize..3,
    ) {
        // Negating the state and the force negates the next state (theta wrapping aside).
        let p = swingup::Params::default();
        let mut rng = cartpole_rl::rng::seeded(0);
        let next = p.step(&[x, xd, th, thd], a, 0.0, &mut rng);
        let mirrored = p.step(&[-x, -xd, -th, -thd], 2 - a, 0.0, &mut rng);
        prop_assume!(next[2].abs() < 3.1);
        for k in 0..4 {
            prop_assert!((mirrored[k] + next[k]).abs() < 1e-9, "{:?} {:?}", next, mirrored);
        }
    }
}

/// Gymnasium's next-step autoreset, written out for single environments: what
/// `Batch::step_autoreset` must equal lane by lane, for every task.
#[test]
fn the_autoreset_step_is_gymnasiums_next_step_autoreset_of_single_envs() {
    use cartpole_rl::tasks::{Env, LaneResults, VecEnv};
    for task in Task::all_defaults() {
        let task = task
            .with_parameter_or_none("max_episode_steps", Some(40.0))
            .unwrap_or(task);
        // Two groups of four lanes (CartPole's vector step) and a tail of three.
        let (n, width) = (11, task.obs_dim());
        let mut batch = VecEnv::new(&task, 100..100 + n as u64);
        let mut singles: Vec<Env> = (0..n).map(|i| Env::new(&task, 100 + i as u64)).collect();
        let mut due = vec![false; n];
        let mut single_due = vec![false; n];
        let (mut obs, mut rewards) = (vec![0f32; n * width], vec![0f64; n]);
        let (mut terminated, mut truncated) = (vec![false; n], vec![false; n]);
        let mut rng = cartpole_rl::rng::seeded(9);
        let mut resets = 0;
        for _ in 0..600 {
            let actions: Vec<usize> = (0..n)
                .map(|_| cartpole_rl::rng::below(&mut rng, task.actions()))
                .collect();
            let out = LaneResults {
                obs: &mut obs,
                rewards: &mut rewards,
                terminated: &mut terminated,
                truncated: &mut truncated,
            };
            batch.step_autoreset(&actions, &mut due, out);
            for (i, env) in singles.iter_mut().enumerate() {
                let (reward, te, tr) = if single_due[i] {
                    env.reset();
                    resets += 1;
                    (0.0, false, false)
                } else {
                    let r = env.step(actions[i]).unwrap();
                    (r.reward, r.terminated, r.truncated)
                };
                single_due[i] = te || tr;
                assert_eq!(rewards[i].to_bits(), reward.to_bits(), "{}", task.name());
                assert_eq!((terminated[i], truncated[i]), (te, tr), "{}", task.name());
                assert_eq!(due[i], single_due[i]);
                let row: Vec<u32> = obs[i * width..(i + 1) * width]
                    .iter()
                    .map(|v| v.to_bits())
                    .collect();
                let want: Vec<u32> = env.observation().iter().map(|v| v.to_bits()).collect();
                assert_eq!(row, want, "{} lane {i}", task.name());
            }
        }
        assert!(resets > n, "{}: only {resets} resets", task.name());
    }
}

/// CartPole's batch steps four lanes at a time in vector registers where the CPU allows
/// (`cartpole_rl::tasks::sincos`): lanes in every position of a group and in the tail, ended
/// lanes beside running ones, pushes, both integrators, other parameters, and angles outside
/// the vector sine's range (large, tiny, zero, NaN) all equal single environments bit for bit.
#[test]
fn cartpole_batch_vector_groups_equal_single_environments() {
    use cartpole_rl::tasks::cartpole::Integrator;
    let mut semi = Params {
        integrator: Integrator::SemiImplicitEuler,
        ..Params::default()
    };
    semi.masspole = 0.3;
    semi.length = 0.7;
    semi.theta_threshold_radians = 3.5;
    semi.max_episode_steps = Some(37);
    for p in [Params::default(), semi] {
        let n = 4 * 9 + 3;
        let mut batch = Batch::new(p, 0..n as u64);
        let mut singles: Vec<Episode<Params>> = (0..n as u64).map(|s| Episode::new(p, s)).collect();
        // Start a few lanes where the vector sine hands over to the C library.
        let odd = [
            0.0,
            -0.0,
            1e-9,
            0.9,
            -2.5,
            3.0,
            f64::NAN,
            0.126,
            -0.12599999999999997,
        ];
        for (i, theta) in odd.iter().enumerate() {
            let lane = 4 * i + i % 4;
            let state = [0.1, -0.2, *theta, 0.3];
            batch.set_state(lane, state);
            singles[lane].reset_to(state);
        }
        let mut rng = cartpole_rl::rng::seeded(11);
        for t in 0..400 {
            // Reset only some ended lanes, so that ended lanes sit beside running ones.
            for (i, env) in singles.iter_mut().enumerate() {
                if env.status() != Status::Running && (i + t) % 3 == 0 {
                    env.reset();
                    batch.reset_lane(i);
                }
            }
            let actions: Vec<usize> = (0..n)
                .map(|_| cartpole_rl::rng::below(&mut rng, 2))
                .collect();
            let pushes: Vec<f64> = (0..n)
                .map(|i| {
                    if (i + t) % 4 == 0 {
                        cartpole_rl::rng::uniform(&mut rng, -3.0, 3.0)
                    } else {
                        0.0
                    }
                })
                .collect();
            let with_pushes = t % 2 == 0;
            batch.step(&actions, with_pushes.then_some(&pushes[..]));
            for (i, env) in singles.iter_mut().enumerate() {
                if env.status() == Status::Running {
                    env.step(actions[i], if with_pushes { pushes[i] } else { 0.0 })
                        .unwrap();
                }
                let want = env.state().map(f64::to_bits);
                assert_eq!(batch.state(i).map(f64::to_bits), want, "lane {i} step {t}");
                assert_eq!(batch.status(i), env.status(), "lane {i} step {t}");
                assert_eq!(batch.steps(i), env.steps(), "lane {i} step {t}");
                assert_eq!(
                    batch.episode_return(i).to_bits(),
                    env_return(env),
                    "lane {i}"
                );
            }
        }
    }
}

/// An episode's return so far: CartPole pays 1 per step.
fn env_return(env: &Episode<Params>) -> u64 {
    (env.steps() as f64).to_bits()
}
