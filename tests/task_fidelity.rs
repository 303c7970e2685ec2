//! Replays the reference packages' own trajectories of Acrobot-v1, MountainCar-v0 and
//! CartPoleSwingUp-v0 (tests/data/task_fixtures.json, made by tests/data/make_task_fixtures.py)
//! and requires every f64 state value, every f32 observation value, every reward and every
//! terminated and truncated flag to match bit for bit, for the single environment and the batch,
//! and the start states after `reset(seed=...)` and later `reset()`s too.

use cartpole_rl::tasks::pymath::{numpy_cos_f32, numpy_sin_f32};
use cartpole_rl::tasks::{Batch, Dynamics, Episode, Status, Task, acrobot, mountain_car, swingup};
use serde::Deserialize;

#[derive(Deserialize)]
struct Fixture {
    gymnasium: String,
    gymnasium_cartpole_swingup: String,
    episodes: Vec<EpisodeFx>,
    resets: Vec<ResetFx>,
    float32_trig: Vec<[String; 3]>,
    random_steps: std::collections::BTreeMap<String, Vec<RandomStepFx>>,
}

#[derive(Deserialize)]
struct RandomStepFx {
    state: Vec<String>,
    action: usize,
    next: Vec<String>,
    reward: String,
    terminated: bool,
}

#[derive(Deserialize)]
struct EpisodeFx {
    task: String,
    seed: u64,
    policy: String,
    torque_noise_max: f64,
    initial_state: Vec<String>,
    initial_observation: Vec<String>,
    actions: Vec<usize>,
    states: Vec<Vec<String>>,
    observations: Vec<Vec<String>>,
    rewards: Vec<String>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

#[derive(Deserialize)]
struct ResetFx {
    task: String,
    seed: u64,
    starts: Vec<StartFx>,
}

#[derive(Deserialize)]
struct StartFx {
    state: Vec<String>,
    observation: Vec<String>,
}

fn fixture() -> Fixture {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/task_fixtures.json"
    ))
    .expect("fixture file is committed");
    serde_json::from_str(&text).expect("fixture parses")
}

fn hex64(v: &[String]) -> Vec<u64> {
    v.iter()
        .map(|h| u64::from_str_radix(h, 16).expect("hex bits"))
        .collect()
}

fn hex32(v: &[String]) -> Vec<u32> {
    v.iter()
        .map(|h| u32::from_str_radix(h, 16).expect("hex bits"))
        .collect()
}

fn bits64(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn bits32(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Replays one episode in a single environment; returns the steps compared.
fn replay<D: Dynamics>(params: D, ep: &EpisodeFx) -> usize {
    let what = format!("{} seed {} ({})", ep.task, ep.seed, ep.policy);
    let mut env = Episode::new(params, ep.seed);
    assert_eq!(
        bits64(env.state().as_ref()),
        hex64(&ep.initial_state),
        "{what}: start state"
    );
    assert_eq!(
        bits32(&env.observation()),
        hex32(&ep.initial_observation),
        "{what}: first observation"
    );
    for (t, &action) in ep.actions.iter().enumerate() {
        let r = env.step(action, 0.0).expect("the fixture's episode runs");
        let step = t + 1;
        assert_eq!(
            bits64(env.state().as_ref()),
            hex64(&ep.states[t]),
            "{what}: state after step {step}"
        );
        assert_eq!(
            bits32(&env.observation()),
            hex32(&ep.observations[t]),
            "{what}: observation after step {step}"
        );
        assert_eq!(
            r.reward.to_bits(),
            hex64(std::slice::from_ref(&ep.rewards[t]))[0],
            "{what}: reward of step {step}"
        );
        assert_eq!(
            r.terminated, ep.terminated[t],
            "{what}: terminated at {step}"
        );
        assert_eq!(r.truncated, ep.truncated[t], "{what}: truncated at {step}");
    }
    assert_ne!(env.status(), Status::Running, "{what}: the episode ended");
    ep.actions.len()
}

/// Replays every episode of one parameter set in one batch, lane by lane.
fn replay_batch<D: Dynamics>(params: D, episodes: &[&EpisodeFx]) {
    let mut batch = Batch::new(params, episodes.iter().map(|e| e.seed));
    let longest = episodes.iter().map(|e| e.actions.len()).max().unwrap_or(0);
    let mut obs = vec![0f32; D::OBS];
    for (i, ep) in episodes.iter().enumerate() {
        batch.observe(i, &mut obs);
        assert_eq!(bits32(&obs), hex32(&ep.initial_observation), "lane {i}");
    }
    for t in 0..longest {
        let actions: Vec<usize> = episodes
            .iter()
            .map(|e| e.actions.get(t).copied().unwrap_or(0))
            .collect();
        batch.step(&actions, None);
        for (i, ep) in episodes.iter().enumerate() {
            let Some(expected) = ep.states.get(t) else {
                assert_ne!(batch.status(i), Status::Running, "lane {i} ended");
                continue;
            };
            let what = format!("{} seed {} lane {i} step {}", ep.task, ep.seed, t + 1);
            assert_eq!(bits64(batch.state(i).as_ref()), hex64(expected), "{what}");
            batch.observe(i, &mut obs);
            assert_eq!(bits32(&obs), hex32(&ep.observations[t]), "{what}");
        }
    }
    for (i, ep) in episodes.iter().enumerate() {
        let total: f64 = ep
            .rewards
            .iter()
            .map(|h| f64::from_bits(hex64(std::slice::from_ref(h))[0]))
            .sum();
        assert_eq!(batch.episode_return(i), total, "lane {i} return");
        assert_eq!(batch.steps(i) as usize, ep.actions.len());
    }
}

fn episodes_of<'a>(f: &'a Fixture, task: &str, noise: f64) -> Vec<&'a EpisodeFx> {
    f.episodes
        .iter()
        .filter(|e| e.task == task && e.torque_noise_max == noise)
        .collect()
}

fn acrobot_with(noise: f64) -> acrobot::Params {
    acrobot::Params {
        torque_noise_max: noise,
        ..acrobot::Params::default()
    }
}

#[test]
fn the_fixture_covers_what_the_issue_asks() {
    let f = fixture();
    assert_eq!(f.gymnasium, "1.4.0");
    assert_eq!(f.gymnasium_cartpole_swingup, "0.1.8");
    for task in ["acrobot", "mountain-car", "cartpole-swingup"] {
        let eps = episodes_of(&f, task, 0.0);
        assert!(eps.iter().filter(|e| e.policy == "random").count() >= 6);
        assert!(
            eps.iter().any(|e| e.terminated.last() == Some(&true)),
            "{task}: a terminating episode"
        );
        assert!(
            eps.iter().any(|e| e.truncated.last() == Some(&true)),
            "{task}: a truncated episode"
        );
    }
    assert!(episodes_of(&f, "acrobot", 0.3).len() >= 4);
}

#[test]
fn acrobot_matches_gymnasium_bit_for_bit() {
    let f = fixture();
    let mut steps = 0;
    for noise in [0.0, 0.3] {
        let eps = episodes_of(&f, "acrobot", noise);
        for ep in &eps {
            steps += replay(acrobot_with(noise), ep);
        }
        replay_batch(acrobot_with(noise), &eps);
    }
    assert!(steps > 4_000, "only {steps} steps compared");
}

#[test]
fn mountain_car_matches_gymnasium_bit_for_bit() {
    let f = fixture();
    let eps = episodes_of(&f, "mountain-car", 0.0);
    let steps: usize = eps
        .iter()
        .map(|ep| replay(mountain_car::Params::default(), ep))
        .sum();
    replay_batch(mountain_car::Params::default(), &eps);
    assert!(steps > 1_500, "only {steps} steps compared");
}

#[test]
fn the_swing_up_matches_its_package_bit_for_bit() {
    let f = fixture();
    let eps = episodes_of(&f, "cartpole-swingup", 0.0);
    let steps: usize = eps
        .iter()
        .map(|ep| replay(swingup::Params::default(), ep))
        .sum();
    replay_batch(swingup::Params::default(), &eps);
    assert!(steps > 4_000, "only {steps} steps compared");
}

fn check_resets<D: Dynamics>(params: D, r: &ResetFx) {
    let mut env = Episode::new(params, r.seed);
    for (k, start) in r.starts.iter().enumerate() {
        if k > 0 {
            env.reset();
        }
        assert_eq!(
            bits64(env.state().as_ref()),
            hex64(&start.state),
            "{} seed {} reset {k}",
            r.task,
            r.seed
        );
        assert_eq!(bits32(&env.observation()), hex32(&start.observation));
    }
}

#[test]
fn seeded_resets_match_the_references() {
    for r in fixture().resets {
        match r.task.as_str() {
            "acrobot" => check_resets(acrobot::Params::default(), &r),
            "mountain-car" => check_resets(mountain_car::Params::default(), &r),
            "cartpole-swingup" => check_resets(swingup::Params::default(), &r),
            other => panic!("unknown task in fixture: {other}"),
        }
    }
}

#[test]
fn float32_sine_and_cosine_are_numpys() {
    let f = fixture();
    assert!(f.float32_trig.len() >= 6_000);
    for [x, c, s] in &f.float32_trig {
        let x = f32::from_bits(u32::from_str_radix(x, 16).unwrap());
        let (c, s) = (
            u32::from_str_radix(c, 16).unwrap(),
            u32::from_str_radix(s, 16).unwrap(),
        );
        assert_eq!(numpy_cos_f32(x).to_bits(), c, "np.cos({x:e})");
        assert_eq!(numpy_sin_f32(x).to_bits(), s, "np.sin({x:e})");
    }
}

fn check_random_steps<D: Dynamics>(params: D, rows: &[RandomStepFx]) {
    assert!(rows.len() >= 3_000, "{}: {} rows", D::NAME, rows.len());
    let mut rng = cartpole_rl::rng::seeded(0);
    for (k, row) in rows.iter().enumerate() {
        let values: Vec<f64> = hex64(&row.state).into_iter().map(f64::from_bits).collect();
        let Ok(state) = D::State::try_from(values.as_slice()) else {
            panic!("{}: row {k} has a state of the wrong width", D::NAME)
        };
        let next = params.step(&state, row.action, 0.0, &mut rng);
        assert_eq!(
            bits64(next.as_ref()),
            hex64(&row.next),
            "{} row {k}",
            D::NAME
        );
        let terminated = params.is_terminal(&next);
        assert_eq!(terminated, row.terminated, "{} row {k}", D::NAME);
        assert_eq!(
            params.reward(&next, terminated).to_bits(),
            hex64(std::slice::from_ref(&row.reward))[0],
            "{} row {k}",
            D::NAME
        );
    }
}

#[test]
fn single_steps_from_anywhere_in_the_state_space_match() {
    let f = fixture();
    check_random_steps(acrobot::Params::default(), &f.random_steps["acrobot"]);
    check_random_steps(
        mountain_car::Params::default(),
        &f.random_steps["mountain-car"],
    );
    check_random_steps(
        swingup::Params::default(),
        &f.random_steps["cartpole-swingup"],
    );
}

// The continuous-action tasks (tests/data/continuous_fixtures.json, made by
// tests/data/make_continuous_fixtures.py): float32 actions, the reference's own state first in
// ours, the reward carried in the state.

#[derive(Deserialize)]
struct ContinuousFixture {
    gymnasium: String,
    episodes: Vec<ContinuousEpisodeFx>,
    resets: Vec<ContinuousResetFx>,
    random_steps: std::collections::BTreeMap<String, Vec<ContinuousStepFx>>,
}

#[derive(Deserialize)]
struct ContinuousEpisodeFx {
    task: String,
    seed: u64,
    policy: String,
    kwargs: serde_json::Map<String, serde_json::Value>,
    initial_state: Vec<String>,
    initial_observation: Vec<String>,
    actions: Vec<String>,
    states: Vec<Vec<String>>,
    observations: Vec<Vec<String>>,
    rewards: Vec<String>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
}

#[derive(Deserialize)]
struct ContinuousResetFx {
    task: String,
    seed: u64,
    options: Option<std::collections::BTreeMap<String, f64>>,
    starts: Vec<StartFx>,
}

#[derive(Deserialize)]
struct ContinuousStepFx {
    state: Vec<String>,
    dtype: String,
    action: String,
    next: Vec<String>,
    reward: String,
    terminated: bool,
}

fn continuous_fixture() -> ContinuousFixture {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/continuous_fixtures.json"
    ))
    .expect("fixture file is committed");
    serde_json::from_str(&text).expect("fixture parses")
}

fn f32_of(hex: &str) -> f32 {
    f32::from_bits(u32::from_str_radix(hex, 16).expect("hex bits"))
}

fn f64_of(hex: &str) -> f64 {
    f64::from_bits(u64::from_str_radix(hex, 16).expect("hex bits"))
}

/// The reference's own part of a state.
fn reference_part<D: Dynamics>(state: &D::State) -> Vec<u64> {
    bits64(D::reference_part(state))
}

/// The task `gymnasium.make(id, **kwargs)` makes.
fn continuous_task(ep: &ContinuousEpisodeFx) -> Task {
    let mut task = Task::named(&ep.task).expect("a task of ours");
    for (name, value) in &ep.kwargs {
        task = task
            .with_parameter(name, value.as_f64().expect("a number"))
            .expect("a parameter of the task");
    }
    task
}

/// Replays one episode in a single environment; returns the steps compared.
fn replay_continuous<D: Dynamics>(params: D, ep: &ContinuousEpisodeFx) -> usize {
    let what = format!("{} seed {} ({})", ep.task, ep.seed, ep.policy);
    let mut env = Episode::new(params, ep.seed);
    assert_eq!(
        reference_part::<D>(&env.state()),
        hex64(&ep.initial_state),
        "{what}: start state"
    );
    assert_eq!(
        bits32(&env.observation()),
        hex32(&ep.initial_observation),
        "{what}: first observation"
    );
    for (t, action) in ep.actions.iter().enumerate() {
        let r = env
            .step_continuous(f32_of(action), 0.0)
            .expect("the fixture's episode runs");
        let step = t + 1;
        assert_eq!(
            reference_part::<D>(&env.state()),
            hex64(&ep.states[t]),
            "{what}: state after step {step}"
        );
        assert_eq!(
            bits32(&env.observation()),
            hex32(&ep.observations[t]),
            "{what}: observation after step {step}"
        );
        assert_eq!(
            r.reward.to_bits(),
            f64_of(&ep.rewards[t]).to_bits(),
            "{what}: reward of step {step}"
        );
        assert_eq!(
            (r.terminated, r.truncated),
            (ep.terminated[t], ep.truncated[t]),
            "{what}: end flags at {step}"
        );
    }
    assert_ne!(env.status(), Status::Running, "{what}: the episode ended");
    ep.actions.len()
}

/// Replays episodes of one parameter set in one batch, lane by lane; the discrete episodes
/// (every action a bound or 0) a second time through the discrete step.
fn replay_continuous_batch<D: Dynamics>(params: D, episodes: &[&ContinuousEpisodeFx]) {
    let (low, high) = params.continuous_bounds().expect("a continuous task");
    let discrete: Vec<&ContinuousEpisodeFx> = episodes
        .iter()
        .copied()
        .filter(|e| e.policy == "discrete")
        .collect();
    for (by_index, eps) in [(false, episodes), (true, &discrete[..])] {
        let mut batch = Batch::new(params, eps.iter().map(|e| e.seed));
        let longest = eps.iter().map(|e| e.actions.len()).max().unwrap_or(0);
        let mut obs = vec![0f32; D::OBS];
        for t in 0..longest {
            let actions: Vec<f32> = eps
                .iter()
                .map(|e| e.actions.get(t).map_or(0.0, |a| f32_of(a)))
                .collect();
            if by_index {
                let index = |a: f32| [low, 0.0, high].iter().position(|&v| v == a).unwrap();
                let indices: Vec<usize> = actions.iter().map(|&a| index(a)).collect();
                batch.step(&indices, None);
            } else {
                batch.step_continuous(&actions, None).unwrap();
            }
            for (i, ep) in eps.iter().enumerate() {
                let Some(expected) = ep.states.get(t) else {
                    assert_ne!(batch.status(i), Status::Running, "lane {i} ended");
                    continue;
                };
                let what = format!("{} seed {} lane {i} step {}", ep.task, ep.seed, t + 1);
                assert_eq!(
                    reference_part::<D>(&batch.state(i)),
                    hex64(expected),
                    "{what}"
                );
                batch.observe(i, &mut obs);
                assert_eq!(bits32(&obs), hex32(&ep.observations[t]), "{what}");
                assert_eq!(
                    batch.last_reward(i).to_bits(),
                    f64_of(&ep.rewards[t]).to_bits(),
                    "{what}"
                );
            }
        }
        for (i, ep) in eps.iter().enumerate() {
            let total: f64 = ep.rewards.iter().map(|h| f64_of(h)).sum();
            assert_eq!(batch.episode_return(i), total, "lane {i} return");
            assert_eq!(batch.steps(i) as usize, ep.actions.len());
        }
    }
}

fn replay_continuous_task(f: &ContinuousFixture, task: &str) -> usize {
    let eps: Vec<&ContinuousEpisodeFx> = f.episodes.iter().filter(|e| e.task == task).collect();
    let mut steps = 0;
    let mut by_task: Vec<(Task, Vec<&ContinuousEpisodeFx>)> = Vec::new();
    for ep in eps {
        let t = continuous_task(ep);
        match by_task.iter_mut().find(|(k, _)| *k == t) {
            Some((_, list)) => list.push(ep),
            None => by_task.push((t, vec![ep])),
        }
    }
    for (t, list) in &by_task {
        match t {
            Task::Pendulum(p) => {
                steps += list
                    .iter()
                    .map(|ep| replay_continuous(*p, ep))
                    .sum::<usize>();
                replay_continuous_batch(*p, list);
            }
            Task::MountainCarContinuous(p) => {
                steps += list
                    .iter()
                    .map(|ep| replay_continuous(*p, ep))
                    .sum::<usize>();
                replay_continuous_batch(*p, list);
            }
            other => panic!("not a continuous task: {}", other.name()),
        }
    }
    assert!(
        by_task.len() >= 2,
        "{task}: a parameter other than the defaults"
    );
    steps
}

#[test]
fn the_continuous_fixture_covers_what_the_issue_asks() {
    let f = continuous_fixture();
    assert_eq!(f.gymnasium, "1.4.0");
    for task in ["pendulum", "mountain-car-continuous"] {
        let eps: Vec<_> = f.episodes.iter().filter(|e| e.task == task).collect();
        assert!(eps.len() >= 50, "{task}: {} episodes", eps.len());
        let limit = if task == "pendulum" { 200 } else { 999 };
        assert!(
            eps.iter()
                .any(|e| e.truncated.last() == Some(&true) && e.actions.len() == limit),
            "{task}: truncated at the registered limit"
        );
        let beyond = |e: &&&ContinuousEpisodeFx| {
            e.actions
                .iter()
                .any(|a| f32_of(a).abs() > if task == "pendulum" { 2.0 } else { 1.0 })
        };
        assert!(eps.iter().any(|e| beyond(&e)), "{task}: clipped actions");
    }
    assert!(
        f.episodes
            .iter()
            .any(|e| e.task == "mountain-car-continuous" && e.terminated.last() == Some(&true)),
        "the car reaches the flag"
    );
}

#[test]
fn pendulum_matches_gymnasium_bit_for_bit() {
    let steps = replay_continuous_task(&continuous_fixture(), "pendulum");
    assert!(steps >= 50 * 200, "only {steps} steps compared");
}

#[test]
fn mountain_car_continuous_matches_gymnasium_bit_for_bit() {
    let steps = replay_continuous_task(&continuous_fixture(), "mountain-car-continuous");
    assert!(steps > 20_000, "only {steps} steps compared");
}

#[test]
fn continuous_seeded_resets_match_gymnasium() {
    fn check<D: Dynamics>(p: D, r: &ContinuousResetFx) {
        let mut env = Episode::new(p, r.seed);
        let bounds = r.options.as_ref().map(|o| (o["low"], o["high"]));
        if let Some((low, high)) = bounds {
            env.set_rng(cartpole_rl::rng::seeded(r.seed));
            env.reset_between(low, high);
        }
        for (k, start) in r.starts.iter().enumerate() {
            if k > 0 {
                match bounds {
                    Some((low, high)) => env.reset_between(low, high),
                    None => env.reset(),
                }
            }
            let what = format!("{} seed {} reset {k}", r.task, r.seed);
            assert_eq!(
                reference_part::<D>(&env.state()),
                hex64(&start.state),
                "{what}"
            );
            assert_eq!(
                bits32(&env.observation()),
                hex32(&start.observation),
                "{what}"
            );
        }
    }
    let f = continuous_fixture();
    assert!(f.resets.iter().any(|r| r.options.is_some()));
    for r in &f.resets {
        match Task::named(&r.task).unwrap() {
            Task::Pendulum(p) => check(p, r),
            Task::MountainCarContinuous(p) => check(p, r),
            other => panic!("not a continuous task: {}", other.name()),
        }
    }
}

#[test]
fn continuous_single_steps_from_anywhere_in_the_state_space_match() {
    /// The state a fixture row starts from: the reference's values and, after them, what ours
    /// keeps beside (no reward yet; MountainCarContinuous's float64-start flag and no goal).
    fn state_of<D: Dynamics>(row: &ContinuousStepFx) -> D::State {
        let mut values: Vec<f64> = row.state.iter().map(|h| f64_of(h)).collect();
        match D::NAME {
            "pendulum" => values.push(0.0),
            _ => values.extend([0.0, f64::from(u8::from(row.dtype == "float64")), 0.0]),
        }
        let Ok(state) = D::State::try_from(values.as_slice()) else {
            panic!("{}: a state of the wrong width", D::NAME)
        };
        state
    }
    fn check<D: Dynamics>(p: D, rows: &[ContinuousStepFx]) {
        assert!(rows.len() >= 3_000, "{}: {} rows", D::NAME, rows.len());
        let mut rng = cartpole_rl::rng::seeded(0);
        for (k, row) in rows.iter().enumerate() {
            let next = p.step_continuous(&state_of::<D>(row), f32_of(&row.action), 0.0, &mut rng);
            let what = format!("{} row {k} ({})", D::NAME, row.dtype);
            assert_eq!(reference_part::<D>(&next), hex64(&row.next), "{what}");
            assert_eq!(p.is_terminal(&next), row.terminated, "{what}");
            assert_eq!(
                p.reward(&next, row.terminated).to_bits(),
                f64_of(&row.reward).to_bits(),
                "{what}"
            );
        }
    }
    let f = continuous_fixture();
    check(
        cartpole_rl::tasks::pendulum::Params::default(),
        &f.random_steps["pendulum"],
    );
    check(
        cartpole_rl::tasks::mountain_car_continuous::Params::default(),
        &f.random_steps["mountain-car-continuous"],
    );
}
