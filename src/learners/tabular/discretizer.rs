//! Cutting a continuous observation into buckets, as the report's code does.

use serde::{Deserialize, Serialize};

/// The most bucketed states a table may have.
pub const MAX_STATES: usize = 10_000_000;

/// Per-dimension bucket counts and bounds. A value at or beyond a bound goes to the end bucket;
/// inside, `index = round(scaling * value - offset)` with `scaling = (n - 1) / (hi - lo)` and
/// `offset = (n - 1) * lo / (hi - lo)`, rounding half to even as Python's `round` does. The
/// `f32` observation is widened to `f64` first, as NumPy 1.x did in the report's code. A
/// dimension with one bucket is ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "DiscretizerSpec", into = "DiscretizerSpec")]
pub struct Discretizer {
    /// Per dimension: its buckets and bounds, and what [`Discretizer::index`] needs, worked out
    /// once.
    cuts: Vec<Cut>,
}

/// One dimension's cut: its bounds and buckets, `scaling` and `offset` as the report's code
/// computes them (the same operations in the same order, so the same bits as computing them at
/// every step), and the dimension's stride in a row-major table.
#[derive(Debug, Clone, PartialEq)]
struct Cut {
    buckets: usize,
    lo: f64,
    hi: f64,
    scaling: f64,
    offset: f64,
    stride: usize,
}

impl Cut {
    #[inline]
    fn bucket(&self, value: f64) -> usize {
        if self.buckets == 1 || value <= self.lo {
            0
        } else if value >= self.hi {
            self.buckets - 1
        } else {
            round_ties_even(self.scaling * value - self.offset) as usize
        }
    }
}

/// `x.round_ties_even()`, bit for bit, without the call to libm's `rint` that baseline x86-64
/// (no SSE4.1 `roundsd`) compiles it to, a call in the innermost loop of tabular training
/// (`perf record` of `cartpole sweep configs/sweep-q-learning-rate.toml --threads 1` shows its
/// share). Below 2^52, adding and
/// subtracting 2^52 rounds to an integer under the default round-to-nearest-even mode; at or
/// above it every float is an integer already (and NaN and the infinities pass through).
#[inline]
fn round_ties_even(x: f64) -> f64 {
    const TWO_52: f64 = 4_503_599_627_370_496.0;
    let a = x.abs();
    if a < TWO_52 {
        ((a + TWO_52) - TWO_52).copysign(x)
    } else {
        x
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DiscretizerSpec {
    buckets: Vec<usize>,
    lower_bounds: Vec<f64>,
    upper_bounds: Vec<f64>,
}

impl TryFrom<DiscretizerSpec> for Discretizer {
    type Error = DiscretizerError;
    fn try_from(s: DiscretizerSpec) -> Result<Self, Self::Error> {
        Discretizer::new(&s.buckets, &s.lower_bounds, &s.upper_bounds)
    }
}

impl From<Discretizer> for DiscretizerSpec {
    fn from(d: Discretizer) -> Self {
        DiscretizerSpec {
            buckets: d.buckets(),
            lower_bounds: d.cuts.iter().map(|c| c.lo).collect(),
            upper_bounds: d.cuts.iter().map(|c| c.hi).collect(),
        }
    }
}

/// Buckets or bounds that cannot make a table.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DiscretizerError {
    #[error("buckets[{dim}] is 0; every dimension needs at least 1 bucket")]
    ZeroBuckets { dim: usize },
    #[error("buckets {buckets:?} make more than 10,000,000 states; use fewer buckets")]
    TooMany { buckets: Vec<usize> },
    #[error(
        "bounds for dimension {dim} are [{lo}, {hi}]; lower_bounds[{dim}] must be finite and below upper_bounds[{dim}]"
    )]
    Bounds { dim: usize, lo: f64, hi: f64 },
    #[error(
        "buckets has {buckets} values, lower_bounds {lower} and upper_bounds {upper}; give one of each per observed value"
    )]
    Lengths {
        buckets: usize,
        lower: usize,
        upper: usize,
    },
    #[error(
        "buckets has {given} values but the task observes {width} ({names}); give one per observed value"
    )]
    Width {
        given: usize,
        width: usize,
        names: String,
    },
}

impl Discretizer {
    /// Checks and builds a discretizer.
    pub fn new(
        buckets: &[usize],
        lower: &[f64],
        upper: &[f64],
    ) -> Result<Discretizer, DiscretizerError> {
        if lower.len() != buckets.len() || upper.len() != buckets.len() {
            return Err(DiscretizerError::Lengths {
                buckets: buckets.len(),
                lower: lower.len(),
                upper: upper.len(),
            });
        }
        let mut states = 1usize;
        for dim in 0..buckets.len() {
            if buckets[dim] == 0 {
                return Err(DiscretizerError::ZeroBuckets { dim });
            }
            let (lo, hi) = (lower[dim], upper[dim]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(DiscretizerError::Bounds { dim, lo, hi });
            }
            states = states
                .checked_mul(buckets[dim])
                .filter(|s| *s <= MAX_STATES)
                .ok_or_else(|| DiscretizerError::TooMany {
                    buckets: buckets.to_vec(),
                })?;
        }
        let mut cuts = Vec::with_capacity(buckets.len());
        let mut stride = states;
        for (dim, &n) in buckets.iter().enumerate() {
            let (lo, hi) = (lower[dim], upper[dim]);
            let width = hi - lo;
            stride /= n;
            cuts.push(Cut {
                buckets: n,
                lo,
                hi,
                scaling: (n - 1) as f64 / width,
                offset: (n - 1) as f64 * lo / width,
                stride,
            });
        }
        Ok(Discretizer { cuts })
    }

    /// Buckets per dimension.
    pub fn buckets(&self) -> Vec<usize> {
        self.cuts.iter().map(|c| c.buckets).collect()
    }

    /// Observed values it cuts.
    pub fn dims(&self) -> usize {
        self.cuts.len()
    }

    /// Number of bucketed states.
    pub fn states(&self) -> usize {
        self.cuts.iter().map(|c| c.buckets).product()
    }

    /// The bucket of one dimension's value.
    #[inline]
    pub fn bucket(&self, dim: usize, value: f64) -> usize {
        self.cuts[dim].bucket(value)
    }

    /// The row of an observation in a row-major table.
    #[inline]
    pub fn index(&self, observation: &[f32]) -> usize {
        self.cuts
            .iter()
            .zip(observation)
            .map(|(cut, &value)| cut.bucket(f64::from(value)) * cut.stride)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_equals_round_ties_even_bit_for_bit() {
        let mut special = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            2.5,
            -2.5,
            0.49999999999999994,
            -0.49999999999999994,
            4_503_599_627_370_495.5,
            4_503_599_627_370_496.0,
            -4_503_599_627_370_495.5,
            9_007_199_254_740_993.0,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            5e-324,
            f64::MAX,
            f64::MIN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for k in 0..64 {
            let p = 2f64.powi(k);
            special.extend([p - 0.5, p + 0.5, -(p + 0.5), p.next_up(), p.next_down()]);
        }
        let mut rng = crate::rng::seeded(7);
        for _ in 0..1_000_000 {
            let bits: u64 = rand::RngExt::random(&mut rng);
            special.push(f64::from_bits(bits));
            let small: f64 = rand::RngExt::random(&mut rng);
            special.push((small - 0.25) * 40.0);
        }
        for x in special {
            if x.is_nan() {
                // A NaN's payload may differ (rint quiets a signalling one); as an index both
                // give 0.
                assert!(round_ties_even(x).is_nan());
                assert_eq!(round_ties_even(x) as usize, 0);
                continue;
            }
            assert_eq!(
                round_ties_even(x).to_bits(),
                x.round_ties_even().to_bits(),
                "{x:e}"
            );
        }
    }

    fn report() -> Discretizer {
        let r = 50f64.to_radians();
        Discretizer::new(
            &[1, 1, 6, 3],
            &[-2.4, -0.5, -0.41887902047863906, -r],
            &[2.4, 0.5, 0.41887902047863906, r],
        )
        .unwrap()
    }

    #[test]
    fn values_at_or_beyond_bounds_go_to_the_end_buckets() {
        let d = report();
        assert_eq!(d.bucket(2, -0.41887902047863906), 0);
        assert_eq!(d.bucket(2, -1.0), 0);
        assert_eq!(d.bucket(2, 0.41887902047863906), 5);
        assert_eq!(d.bucket(3, 10.0), 2);
        assert_eq!(d.bucket(0, 100.0), 0, "one bucket ignores the dimension");
    }

    #[test]
    fn inside_it_rounds_half_to_even_like_python() {
        // theta_dot with 3 buckets over +-r: scaling*v - offset = (v + r) / r, so v = -r/2 is 0.5.
        let r = 50f64.to_radians();
        let d = report();
        assert_eq!(d.bucket(3, 0.0), 1);
        assert_eq!(d.bucket(3, -r / 2.0), 0, "round(0.5) is 0 in Python");
        assert_eq!(d.bucket(3, r / 2.0), 2, "round(1.5) is 2 in Python");
        // theta with 6 buckets: 0 is exactly 2.5 -> 2.
        assert_eq!(d.bucket(2, 0.0), 2);
    }

    #[test]
    fn index_is_row_major_over_all_dimensions() {
        let d = report();
        assert_eq!(d.states(), 18);
        assert_eq!(d.index(&[0.0, 0.0, 0.3, 0.9]), 4 * 3 + 2);
        let two = Discretizer::new(&[4, 5], &[-1.0, -1.0], &[1.0, 1.0]).unwrap();
        assert_eq!(two.states(), 20);
        assert_eq!(two.index(&[1.0, -1.0]), 3 * 5);
    }

    #[test]
    fn bad_buckets_and_bounds_are_refused() {
        assert!(Discretizer::new(&[1, 0, 6, 3], &[-1.0; 4], &[1.0; 4]).is_err());
        let e = Discretizer::new(
            &[1, 1, 6, 3],
            &[-1.0, -1.0, 1.0, -1.0],
            &[1.0, 1.0, -1.0, 1.0],
        )
        .unwrap_err();
        assert!(e.to_string().contains("dimension 2"), "{e}");
        let e = Discretizer::new(&[1, 1], &[-1.0; 3], &[1.0; 2]).unwrap_err();
        assert!(e.to_string().contains("one of each"), "{e}");
    }
}
