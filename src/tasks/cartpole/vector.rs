//! CartPole's batch step in AVX2 registers, four lanes at a time: the operations of
//! [`super::step_with_force`] in the same order (so every lane matches the scalar step bit for
//! bit), with the sines and cosines of [`crate::tasks::sincos::sin_cos_many`] and the
//! bookkeeping of [`crate::tasks::Lanes`] done for four running lanes at once.

use super::*;
use crate::tasks::Status;
use crate::tasks::sincos::transpose;
use std::arch::x86_64::*;

/// The parameters [`advance`] and [`is_terminal`] read, each in all four lanes.
struct Splat {
    tau: __m256d,
    total_mass: __m256d,
    pml: __m256d,
    gravity: __m256d,
    length: __m256d,
    masspole: __m256d,
    right: __m256d,
    left: __m256d,
    x_limit: __m256d,
    minus_x_limit: __m256d,
    theta_limit: __m256d,
    minus_theta_limit: __m256d,
    semi_implicit: bool,
}

impl Splat {
    #[target_feature(enable = "avx2")]
    fn new(p: &Params) -> Splat {
        let splat = _mm256_set1_pd;
        Splat {
            tau: splat(p.tau),
            total_mass: splat(p.total_mass()),
            pml: splat(p.polemass_length()),
            gravity: splat(p.gravity),
            length: splat(p.length),
            masspole: splat(p.masspole),
            right: splat(p.force_mag),
            left: splat(-p.force_mag),
            x_limit: splat(p.x_threshold),
            minus_x_limit: splat(-p.x_threshold),
            theta_limit: splat(p.theta_threshold_radians),
            minus_theta_limit: splat(-p.theta_threshold_radians),
            semi_implicit: p.integrator == Integrator::SemiImplicitEuler,
        }
    }
}

/// Lanes per chunk. Each pass runs over a whole chunk before the next starts, so that the
/// four dependent divisions of one group of lanes overlap with other groups' in the
/// pipeline; in one pass per group they ran one after another.
const CHUNK: usize = 64;

/// A chunk's values, one array per state value (lanes side by side, as the registers hold
/// them).
#[derive(Clone, Copy)]
struct Columns {
    x: [f64; CHUNK],
    x_dot: [f64; CHUNK],
    theta: [f64; CHUNK],
    theta_dot: [f64; CHUNK],
}

/// [`Dynamics::step_lanes`] for CartPole: [`advance`]'s arithmetic and [`is_terminal`] on
/// four lanes at once, with [`sincos::sin_cos_many`], and the rules of [`Lanes::finish`] and
/// [`Lanes::report`] four lanes at a time, masked to the running ones (`book_four`).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn step_lanes(
    p: &Params,
    mut lanes: Lanes<State>,
    actions: &[usize],
    pushes: Option<&[f64]>,
    mut out: Option<&mut LaneResults>,
) {
    let c = Splat::new(p);
    let n = lanes.len();
    assert!(
        [
            lanes.steps.len(),
            lanes.status.len(),
            lanes.rewards.len(),
            lanes.returns.len()
        ]
        .iter()
        .chain(&[actions.len(), pushes.map_or(n, <[f64]>::len)])
        .all(|&len| len == n),
        "step_lanes needs every lane's values"
    );
    if let Some(out) = out.as_deref() {
        assert!(
            out.obs.len() == 4 * n
                && out.rewards.len() == n
                && out.terminated.len() == n
                && out.truncated.len() == n,
            "step_lanes needs every lane's result slots"
        );
    }
    // CartPole pays the same reward for every step (`reward` reads neither argument).
    let reward = p.reward(&[0.0; 4], false);
    let zeros = [0.0; CHUNK];
    let empty = Columns {
        x: zeros,
        x_dot: zeros,
        theta: zeros,
        theta_dot: zeros,
    };
    let (mut old, mut new) = (empty, empty);
    let mut trig = Trig {
        sin: zeros,
        cos: zeros,
    };
    let mut ends = [0u8; CHUNK / 4];
    let whole = n / 4 * 4;
    for start in (0..whole).step_by(CHUNK) {
        let m = CHUNK.min(whole - start);
        let states = &lanes.states[start..start + m];
        // Pass 1: the states as columns, then their sines and cosines.
        for g in (0..m).step_by(4) {
            // SAFETY: lanes g..g + 4 of the chunk exist; a state is four f64. (No closures
            // here: they would not inherit the target features, and every intrinsic in
            // them would become a call.)
            unsafe {
                let rows = [
                    _mm256_loadu_pd(states[g].as_ptr()),
                    _mm256_loadu_pd(states[g + 1].as_ptr()),
                    _mm256_loadu_pd(states[g + 2].as_ptr()),
                    _mm256_loadu_pd(states[g + 3].as_ptr()),
                ];
                let [x, x_dot, theta, theta_dot] = transpose(rows);
                _mm256_storeu_pd(old.x.as_mut_ptr().add(g), x);
                _mm256_storeu_pd(old.x_dot.as_mut_ptr().add(g), x_dot);
                _mm256_storeu_pd(old.theta.as_mut_ptr().add(g), theta);
                _mm256_storeu_pd(old.theta_dot.as_mut_ptr().add(g), theta_dot);
            }
        }
        sincos::sin_cos_many(&old.theta[..m], &mut trig.sin[..m], &mut trig.cos[..m]);
        // Pass 2: the step.
        for g in (0..m).step_by(4) {
            let i = start + g;
            let (actions, pushes) = (&actions[i..i + 4], pushes.map(|p| &p[i..i + 4]));
            ends[g / 4] = advance4(&c, &old, &trig, g, actions, pushes, &mut new);
        }
        // Pass 3: the bookkeeping and the results.
        for g in (0..m).step_by(4) {
            let i = start + g;
            let terminated = ends[g / 4] as i32;
            // SAFETY: lane g..g + 4 of the chunk's columns exist.
            let rows = unsafe {
                transpose([
                    _mm256_loadu_pd(new.x.as_ptr().add(g)),
                    _mm256_loadu_pd(new.x_dot.as_ptr().add(g)),
                    _mm256_loadu_pd(new.theta.as_ptr().add(g)),
                    _mm256_loadu_pd(new.theta_dot.as_ptr().add(g)),
                ])
            };
            let status = &lanes.status[i..i + 4];
            let running = (0..4)
                .filter(|&k| status[k] == Status::Running)
                .fold(0, |bits, k| bits | 1 << k);
            // SAFETY: lanes i..i + 4 exist in every slice (asserted above).
            unsafe {
                book_four(
                    &mut lanes,
                    i,
                    rows,
                    running,
                    terminated,
                    reward,
                    out.as_deref_mut(),
                )
            };
        }
    }
    for i in whole..n {
        lanes.step_one(p, i, actions[i], pushes.map_or(0.0, |p| p[i]));
        if let Some(out) = out.as_deref_mut() {
            lanes.report(p, i, out);
        }
    }
}

/// [`Lanes::finish`] for the lanes of `i..i + 4` marked in `running` (a bit per lane),
/// which stepped into `rows` (`terminated`: a bit per lane), then [`Lanes::report`] for all
/// four; the others keep their state, count, reward, return and status.
///
/// # Safety
/// Lanes `i..i + 4` exist in every slice of `lanes` and `out`.
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn book_four(
    lanes: &mut Lanes<State>,
    i: usize,
    rows: [__m256d; 4],
    running: i32,
    terminated: i32,
    reward: f64,
    out: Option<&mut LaneResults>,
) {
    let terminated = terminated & running;
    let lane_bits = _mm_setr_epi32(1, 2, 4, 8);
    let run32 = _mm_cmpeq_epi32(_mm_and_si128(_mm_set1_epi32(running), lane_bits), lane_bits);
    let run64 = _mm256_castsi256_pd(_mm256_cvtepi32_epi64(run32));
    // SAFETY: the caller's; a state is four f64 and an observation row four f32.
    unsafe {
        // A running lane's count goes up by one (the mask is -1 there, 0 elsewhere).
        let steps = lanes.steps.as_mut_ptr().add(i) as *mut __m128i;
        let count = _mm_sub_epi32(_mm_loadu_si128(steps), run32);
        _mm_storeu_si128(steps, count);
        let limit = _mm_set1_epi32(lanes.limit as i32);
        let at_limit = _mm_cmpeq_epi32(_mm_max_epu32(count, limit), count);
        let truncated = _mm_movemask_ps(_mm_castsi128_ps(at_limit)) & running & !terminated;
        let mut states = [_mm256_setzero_pd(); 4];
        for (k, row) in rows.iter().enumerate() {
            let state = lanes.states.as_mut_ptr().add(i + k) as *mut f64;
            if running & (1 << k) != 0 {
                _mm256_storeu_pd(state, *row);
                states[k] = *row;
                *lanes.status.get_unchecked_mut(i + k) = if terminated & (1 << k) != 0 {
                    Status::Terminated
                } else if truncated & (1 << k) != 0 {
                    Status::Truncated
                } else {
                    Status::Running
                };
            } else {
                states[k] = _mm256_loadu_pd(state);
            }
        }
        let last = lanes.rewards.as_mut_ptr().add(i);
        let rewards = _mm256_blendv_pd(_mm256_loadu_pd(last), _mm256_set1_pd(reward), run64);
        _mm256_storeu_pd(last, rewards);
        let returns = lanes.returns.as_mut_ptr().add(i);
        let paid = _mm256_and_pd(_mm256_set1_pd(reward), run64);
        _mm256_storeu_pd(returns, _mm256_add_pd(_mm256_loadu_pd(returns), paid));
        if let Some(out) = out {
            // A lane ends only by stepping, so after this step every lane has taken one and
            // reports `observe`, not the reset observation (the same for CartPole anyway).
            for (k, state) in states.iter().enumerate() {
                _mm_storeu_ps(
                    out.obs.as_mut_ptr().add(4 * (i + k)),
                    _mm256_cvtpd_ps(*state),
                );
                let status = *lanes.status.get_unchecked(i + k);
                *out.terminated.get_unchecked_mut(i + k) = status == Status::Terminated;
                *out.truncated.get_unchecked_mut(i + k) = status == Status::Truncated;
            }
            _mm256_storeu_pd(out.rewards.as_mut_ptr().add(i), rewards);
        }
    }
}

/// The sines and cosines of a chunk's pole angles.
struct Trig {
    sin: [f64; CHUNK],
    cos: [f64; CHUNK],
}

/// [`advance`] and [`is_terminal`] for the chunk's lanes `g..g + 4`, with those lanes' four
/// actions and pushes, operation for operation, into `new`; returns a bit per lane that
/// terminates.
#[target_feature(enable = "avx2,fma")]
#[inline]
fn advance4(
    c: &Splat,
    old: &Columns,
    trig: &Trig,
    g: usize,
    actions: &[usize],
    pushes: Option<&[f64]>,
    new: &mut Columns,
) -> u8 {
    assert!(g + 4 <= CHUNK && actions.len() == 4 && pushes.is_none_or(|p| p.len() == 4));
    // SAFETY: lanes g..g + 4 of the columns, four actions (usize is u64 on x86-64) and four
    // pushes (asserted).
    let (x, x_dot, theta, theta_dot, sin, cos, action, push) = unsafe {
        (
            _mm256_loadu_pd(old.x.as_ptr().add(g)),
            _mm256_loadu_pd(old.x_dot.as_ptr().add(g)),
            _mm256_loadu_pd(old.theta.as_ptr().add(g)),
            _mm256_loadu_pd(old.theta_dot.as_ptr().add(g)),
            _mm256_loadu_pd(trig.sin.as_ptr().add(g)),
            _mm256_loadu_pd(trig.cos.as_ptr().add(g)),
            _mm256_loadu_si256(actions.as_ptr() as *const __m256i),
            match pushes {
                Some(pushes) => _mm256_loadu_pd(pushes.as_ptr()),
                None => _mm256_setzero_pd(),
            },
        )
    };
    // action_force: exactly -force_mag or +force_mag by the action's low bit, plus the push
    // (0.0 without one, which leaves the force as it is).
    let one = _mm256_set1_epi64x(1);
    let is_right = _mm256_castsi256_pd(_mm256_cmpeq_epi64(_mm256_and_si256(action, one), one));
    let force = _mm256_add_pd(_mm256_blendv_pd(c.left, c.right, is_right), push);
    let temp = _mm256_div_pd(
        _mm256_add_pd(
            force,
            _mm256_mul_pd(
                _mm256_mul_pd(c.pml, _mm256_mul_pd(theta_dot, theta_dot)),
                sin,
            ),
        ),
        c.total_mass,
    );
    let thetaacc = _mm256_div_pd(
        _mm256_sub_pd(_mm256_mul_pd(c.gravity, sin), _mm256_mul_pd(cos, temp)),
        _mm256_mul_pd(
            c.length,
            _mm256_sub_pd(
                _mm256_set1_pd(4.0 / 3.0),
                _mm256_div_pd(
                    _mm256_mul_pd(c.masspole, _mm256_mul_pd(cos, cos)),
                    c.total_mass,
                ),
            ),
        ),
    );
    let xacc = _mm256_sub_pd(
        temp,
        _mm256_div_pd(
            _mm256_mul_pd(_mm256_mul_pd(c.pml, thetaacc), cos),
            c.total_mass,
        ),
    );
    let tau = c.tau;
    let next = if c.semi_implicit {
        let x_dot = _mm256_add_pd(x_dot, _mm256_mul_pd(tau, xacc));
        let theta_dot = _mm256_add_pd(theta_dot, _mm256_mul_pd(tau, thetaacc));
        [
            _mm256_add_pd(x, _mm256_mul_pd(tau, x_dot)),
            x_dot,
            _mm256_add_pd(theta, _mm256_mul_pd(tau, theta_dot)),
            theta_dot,
        ]
    } else {
        [
            _mm256_add_pd(x, _mm256_mul_pd(tau, x_dot)),
            _mm256_add_pd(x_dot, _mm256_mul_pd(tau, xacc)),
            _mm256_add_pd(theta, _mm256_mul_pd(tau, theta_dot)),
            _mm256_add_pd(theta_dot, _mm256_mul_pd(tau, thetaacc)),
        ]
    };
    // is_terminal: Gymnasium's strict comparisons, false for NaN as there.
    let outside = _mm256_or_pd(
        _mm256_or_pd(
            _mm256_cmp_pd::<_CMP_LT_OQ>(next[0], c.minus_x_limit),
            _mm256_cmp_pd::<_CMP_GT_OQ>(next[0], c.x_limit),
        ),
        _mm256_or_pd(
            _mm256_cmp_pd::<_CMP_LT_OQ>(next[2], c.minus_theta_limit),
            _mm256_cmp_pd::<_CMP_GT_OQ>(next[2], c.theta_limit),
        ),
    );
    // SAFETY: lanes g..g + 4 of the columns (asserted).
    unsafe {
        _mm256_storeu_pd(new.x.as_mut_ptr().add(g), next[0]);
        _mm256_storeu_pd(new.x_dot.as_mut_ptr().add(g), next[1]);
        _mm256_storeu_pd(new.theta.as_mut_ptr().add(g), next[2]);
        _mm256_storeu_pd(new.theta_dot.as_mut_ptr().add(g), next[3]);
    }
    _mm256_movemask_pd(outside) as u8
}
