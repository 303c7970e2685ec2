//! Many cart-poles stepped together, stored as struct-of-arrays.
//!
//! Lane `i` behaves exactly like `CartPole::new(params, seeds[i])` given the same actions and
//! reset after each finished episode: the arithmetic is the same function, so results are
//! bit-identical. The batch exists for data collection and evaluation, where it removes per-step
//! call overhead and lays the observations out as the rows of one `[n, 4]` matrix.

use super::{Action, Observation, Params, State, Status, advance, is_terminal, sample_start};
use crate::rng::{self, Rng};

/// What a lane's cart is pushed with: an action (`±force_mag`) or a force in newtons.
trait LaneForces: Copy {
    fn newtons(self, force_mag: f64) -> f64;
}

impl LaneForces for Action {
    #[inline(always)]
    fn newtons(self, force_mag: f64) -> f64 {
        if self == Action::Right {
            force_mag
        } else {
            -force_mag
        }
    }
}

impl LaneForces for f64 {
    #[inline(always)]
    fn newtons(self, _: f64) -> f64 {
        self
    }
}

/// A batch of independent cart-poles sharing one parameter set.
#[derive(Debug, Clone)]
pub struct VecCartPole {
    params: Params,
    x: Vec<f64>,
    x_dot: Vec<f64>,
    theta: Vec<f64>,
    theta_dot: Vec<f64>,
    steps: Vec<u32>,
    status: Vec<Status>,
    rngs: Vec<Rng>,
    /// Scratch: each lane's sin(theta) and cos(theta) for the step being taken.
    sin: Vec<f64>,
    cos: Vec<f64>,
}

impl VecCartPole {
    /// One lane per seed, each started as `CartPole::new(params, seed)` starts.
    pub fn new(params: Params, seeds: impl IntoIterator<Item = u64>) -> VecCartPole {
        let mut batch = VecCartPole {
            params,
            x: Vec::new(),
            x_dot: Vec::new(),
            theta: Vec::new(),
            theta_dot: Vec::new(),
            steps: Vec::new(),
            status: Vec::new(),
            rngs: Vec::new(),
            sin: Vec::new(),
            cos: Vec::new(),
        };
        for seed in seeds {
            let mut rng = rng::seeded(seed);
            let [x, x_dot, theta, theta_dot] = sample_start(&mut rng);
            batch.x.push(x);
            batch.x_dot.push(x_dot);
            batch.theta.push(theta);
            batch.theta_dot.push(theta_dot);
            batch.steps.push(0);
            batch.status.push(Status::Running);
            batch.rngs.push(rng);
        }
        batch.sin = vec![0.0; batch.len()];
        batch.cos = vec![0.0; batch.len()];
        batch
    }

    /// The number of lanes.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether the batch has no lanes.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// The parameters shared by every lane.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Steps every running lane with its action. Lanes whose episode has ended keep their final
    /// state (and ignore their action) until [`VecCartPole::reset_done`] or a reset of the lane.
    ///
    /// The sines and cosines are computed lane by lane with the platform's libm (as the single
    /// environment does); the rest of the step then runs over all lanes in one loop, compiled a
    /// second time for AVX2. The compiler does not vectorise it (the AVX2 build is scalar
    /// `vmulsd`/`vdivsd`, checked with objdump); the gain over single environments is the
    /// independent lanes overlapping in the pipeline. The arithmetic is [`super::advance`], so
    /// every lane stays bit-identical to [`super::CartPole`].
    ///
    /// # Panics
    /// If `actions` does not have one action per lane (a caller's bug, not input).
    pub fn step(&mut self, actions: &[Action]) {
        assert_eq!(
            actions.len(),
            self.len(),
            "VecCartPole::step needs one action per lane"
        );
        self.step_with(actions);
    }

    /// [`VecCartPole::step`] with an arbitrary horizontal force on each lane's cart (N), as
    /// [`super::CartPole::step_force`] takes it: for disturbances.
    ///
    /// # Panics
    /// If `forces` does not have one force per lane.
    pub fn step_forces(&mut self, forces: &[f64]) {
        assert_eq!(
            forces.len(),
            self.len(),
            "VecCartPole::step_forces needs one force per lane"
        );
        self.step_with(forces);
    }

    #[inline(always)]
    fn step_with<F: LaneForces>(&mut self, forces: &[F]) {
        for ((s, c), theta) in self
            .sin
            .iter_mut()
            .zip(self.cos.iter_mut())
            .zip(&self.theta)
        {
            (*s, *c) = theta.sin_cos();
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2, checked just above.
            unsafe { self.advance_lanes_avx2(forces) };
            return;
        }
        self.advance_lanes(forces);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn advance_lanes_avx2<F: LaneForces>(&mut self, forces: &[F]) {
        self.advance_lanes(forces);
    }

    #[inline(always)]
    fn advance_lanes<F: LaneForces>(&mut self, forces: &[F]) {
        let p = self.params;
        let limit = p.max_episode_steps.unwrap_or(u32::MAX);
        let n = self.len();
        let (x, x_dot, theta, theta_dot) = (
            &mut self.x[..n],
            &mut self.x_dot[..n],
            &mut self.theta[..n],
            &mut self.theta_dot[..n],
        );
        let (sin, cos, steps, status) = (
            &self.sin[..n],
            &self.cos[..n],
            &mut self.steps[..n],
            &mut self.status[..n],
        );
        // Sliced to n in this function so the loop's indexing needs no bounds checks.
        let forces = &forces[..n];
        for i in 0..n {
            let running = status[i] == Status::Running;
            let old = [x[i], x_dot[i], theta[i], theta_dot[i]];
            let new = advance(&p, &old, forces[i].newtons(p.force_mag), sin[i], cos[i]);
            let terminated = is_terminal(&p, &new);
            let count = steps[i] + u32::from(running);
            x[i] = if running { new[0] } else { old[0] };
            x_dot[i] = if running { new[1] } else { old[1] };
            theta[i] = if running { new[2] } else { old[2] };
            theta_dot[i] = if running { new[3] } else { old[3] };
            steps[i] = count;
            status[i] = if !running {
                status[i]
            } else if terminated {
                Status::Terminated
            } else if count >= limit {
                Status::Truncated
            } else {
                Status::Running
            };
        }
    }

    /// Starts a new episode in every lane whose episode has ended; returns how many.
    pub fn reset_done(&mut self) -> usize {
        let mut count = 0;
        for i in 0..self.len() {
            if self.status[i] != Status::Running {
                self.reset_lane(i);
                count += 1;
            }
        }
        count
    }

    /// Starts a new episode in lane `i` from its own generator.
    pub fn reset_lane(&mut self, i: usize) {
        let state = sample_start(&mut self.rngs[i]);
        self.set_state(i, state);
    }

    /// Starts lane `i` from an exact state.
    pub fn set_state(&mut self, i: usize, state: State) {
        let [x, x_dot, theta, theta_dot] = state;
        self.x[i] = x;
        self.x_dot[i] = x_dot;
        self.theta[i] = theta;
        self.theta_dot[i] = theta_dot;
        self.steps[i] = 0;
        self.status[i] = Status::Running;
    }

    /// The exact state of lane `i`.
    pub fn state(&self, i: usize) -> State {
        [self.x[i], self.x_dot[i], self.theta[i], self.theta_dot[i]]
    }

    /// The observation of lane `i`.
    pub fn observation(&self, i: usize) -> Observation {
        super::observe(&self.state(i))
    }

    /// Writes every lane's observation as the rows of a row-major `[len, 4]` matrix.
    pub fn write_observations(&self, out: &mut [f32]) {
        assert_eq!(
            out.len(),
            4 * self.len(),
            "observation buffer must hold 4 values per lane"
        );
        for (i, row) in out.chunks_exact_mut(4).enumerate() {
            row.copy_from_slice(&self.observation(i));
        }
    }

    /// Where lane `i`'s episode stands.
    pub fn status(&self, i: usize) -> Status {
        self.status[i]
    }

    /// Whether every lane's episode has ended.
    pub fn all_done(&self) -> bool {
        self.status.iter().all(|s| *s != Status::Running)
    }

    /// Steps taken in lane `i`'s current episode.
    pub fn steps(&self, i: usize) -> u32 {
        self.steps[i]
    }
}
