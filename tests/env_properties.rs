//! Invariants of the cart-pole that hold for every state, checked with proptest.

use cartpole_rl::env::{
    Action, CartPole, Environment, Params, Status, VecCartPole, is_terminal, step,
};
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
            let mut env = CartPole::new(Params::default(), seed);
            let mut states = Vec::new();
            for a in &actions {
                if env.status() != Status::Running {
                    env.reset();
                }
                env.step(*a).unwrap();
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
        let mut batch = VecCartPole::new(p, seeds.iter().copied());
        let mut singles: Vec<CartPole> = seeds.iter().map(|s| CartPole::new(p, *s)).collect();
        for bits in actions {
            let step_actions: Vec<Action> =
                (0..seeds.len()).map(|i| Action::from_index(((bits >> i) & 1) as usize)).collect();
            batch.reset_done();
            batch.step(&step_actions);
            for (i, env) in singles.iter_mut().enumerate() {
                if env.status() != Status::Running {
                    env.reset();
                }
                env.step(step_actions[i]).unwrap();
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
    let mut env = CartPole::new(Params::default(), 3);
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
        let r = env.step(a).unwrap();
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
