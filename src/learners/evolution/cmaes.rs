//! CMA-ES, the covariance matrix adaptation evolution strategy, as Hansen's tutorial ("The CMA
//! Evolution Strategy: A Tutorial", 2016, its Figure 6 and Table 1) and his `purecma` module
//! write it: weighted recombination of the best half, cumulative step-size adaptation, rank-one
//! and rank-mu covariance updates, the covariance's eigendecomposition renewed lazily.
//!
//! It is written here rather than taken from a crate because the learner needs three things
//! the crates do not offer together: an ask-and-tell interface (a generation's genomes are
//! evaluated as lanes of one batch), every random draw from the project's own generator (so a
//! seed gives the same run on every platform), and double precision without a linear-algebra
//! dependency. It maximises.

use crate::linalg::symmetric_eigen;
use crate::rng::{self, Rng};

/// The strategy's state between generations.
#[derive(Debug, Clone)]
pub struct CmaEs {
    n: usize,
    lambda: usize,
    /// Recombination weights of the best `weights.len()` genomes, summing to 1.
    weights: Vec<f64>,
    mu_eff: f64,
    cc: f64,
    cs: f64,
    c1: f64,
    cmu: f64,
    damps: f64,
    chi_n: f64,
    mean: Vec<f64>,
    sigma: f64,
    /// The covariance, row-major `[n, n]`.
    c: Vec<f64>,
    /// Its eigenvectors (column `j` is the `j`-th, row-major `[n, n]`) and the square roots of
    /// its eigenvalues.
    b: Vec<f64>,
    d: Vec<f64>,
    pc: Vec<f64>,
    ps: Vec<f64>,
    generation: u64,
    /// The generation at which `b` and `d` were last computed from `c`.
    eigen_generation: u64,
}

impl CmaEs {
    /// A strategy in `mean.len()` dimensions starting at `mean` with step size `sigma`, asking
    /// `lambda` genomes a generation (at least 2).
    pub fn new(mean: Vec<f64>, sigma: f64, lambda: usize) -> CmaEs {
        let n = mean.len();
        let lambda = lambda.max(2);
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln())
            .collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let nf = n as f64;
        let cc = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
        let cs = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let c1 = 2.0 / ((nf + 1.3).powi(2) + mu_eff);
        let cmu =
            (1.0 - c1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff));
        let damps = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + cs;
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        let mut identity = vec![0.0; n * n];
        for i in 0..n {
            identity[i * n + i] = 1.0;
        }
        CmaEs {
            n,
            lambda,
            weights,
            mu_eff,
            cc,
            cs,
            c1,
            cmu,
            damps,
            chi_n,
            mean,
            sigma,
            c: identity.clone(),
            b: identity,
            d: vec![1.0; n],
            pc: vec![0.0; n],
            ps: vec![0.0; n],
            generation: 0,
            eigen_generation: 0,
        }
    }

    /// The distribution's mean: the strategy's best guess (pycma's `xfavorite`).
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// The step size.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Genomes asked per generation.
    pub fn lambda(&self) -> usize {
        self.lambda
    }

    /// This generation's genomes, `mean + sigma * B D z` with `z` standard normal, drawn from
    /// `rng` in order (genome by genome, coordinate by coordinate).
    pub fn ask(&self, rng: &mut Rng) -> Vec<Vec<f64>> {
        let n = self.n;
        (0..self.lambda)
            .map(|_| {
                let z: Vec<f64> = (0..n)
                    .map(|j| self.d[j] * rng::standard_normal(rng))
                    .collect();
                (0..n)
                    .map(|i| {
                        let row = &self.b[i * n..(i + 1) * n];
                        self.mean[i]
                            + self.sigma * row.iter().zip(&z).map(|(b, z)| b * z).sum::<f64>()
                    })
                    .collect()
            })
            .collect()
    }

    /// Updates the distribution from the genomes [`CmaEs::ask`] gave and their fitness (higher
    /// is better; ties keep the asked order).
    pub fn tell(&mut self, genomes: &[Vec<f64>], fitness: &[f64]) {
        let n = self.n;
        let mut order: Vec<usize> = (0..genomes.len()).collect();
        order.sort_by(|&a, &b| fitness[b].total_cmp(&fitness[a]));
        let old = self.mean.clone();
        let best = &order[..self.weights.len()];
        // Steps of the selected genomes from the old mean, in units of sigma.
        let steps: Vec<Vec<f64>> = best
            .iter()
            .map(|&k| {
                (0..n)
                    .map(|i| (genomes[k][i] - old[i]) / self.sigma)
                    .collect()
            })
            .collect();
        let mut y_w = vec![0.0; n];
        for (w, y) in self.weights.iter().zip(&steps) {
            for i in 0..n {
                y_w[i] += w * y[i];
            }
        }
        for i in 0..n {
            self.mean[i] = old[i] + self.sigma * y_w[i];
        }
        // C^(-1/2) y_w = B D^-1 B' y_w.
        let bty: Vec<f64> = (0..n)
            .map(|j| (0..n).map(|i| self.b[i * n + j] * y_w[i]).sum::<f64>() / self.d[j])
            .collect();
        let ks = (self.cs * (2.0 - self.cs) * self.mu_eff).sqrt();
        for i in 0..n {
            let inv_sqrt_y: f64 = (0..n).map(|j| self.b[i * n + j] * bty[j]).sum();
            self.ps[i] = (1.0 - self.cs) * self.ps[i] + ks * inv_sqrt_y;
        }
        self.generation += 1;
        let ps_norm = self.ps.iter().map(|v| v * v).sum::<f64>().sqrt();
        let decay = 1.0 - (1.0 - self.cs).powf(2.0 * self.generation as f64);
        let hsig = ps_norm / decay.sqrt() / self.chi_n < 1.4 + 2.0 / (n as f64 + 1.0);
        let kc = (self.cc * (2.0 - self.cc) * self.mu_eff).sqrt();
        for (pc, y) in self.pc.iter_mut().zip(&y_w) {
            *pc = (1.0 - self.cc) * *pc + if hsig { kc * y } else { 0.0 };
        }
        let lost = if hsig {
            0.0
        } else {
            self.c1 * self.cc * (2.0 - self.cc)
        };
        let keep = 1.0 - self.c1 - self.cmu + lost;
        for i in 0..n {
            for j in 0..=i {
                let rank_mu: f64 = self
                    .weights
                    .iter()
                    .zip(&steps)
                    .map(|(w, y)| w * y[i] * y[j])
                    .sum();
                let v = keep * self.c[i * n + j]
                    + self.c1 * self.pc[i] * self.pc[j]
                    + self.cmu * rank_mu;
                self.c[i * n + j] = v;
                self.c[j * n + i] = v;
            }
        }
        self.sigma *= ((self.cs / self.damps) * (ps_norm / self.chi_n - 1.0)).exp();
        // Renew B and D once the covariance has moved enough that an O(n^3) decomposition pays:
        // every 1 / (10 n (c1 + cmu)) generations at most, as purecma does.
        let lag = 1.0 / ((self.c1 + self.cmu) * n as f64 * 10.0);
        if (self.generation - self.eigen_generation) as f64 > lag {
            self.eigen_generation = self.generation;
            let (values, vectors) = symmetric_eigen(&self.c, n);
            self.d = values.iter().map(|v| v.max(1e-300).sqrt()).collect();
            self.b = vectors;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On the sphere and on an ellipsoid of condition number 1e6 (which takes a learned
    /// covariance: with the step size alone it needs thousands of generations), CMA-ES in 10
    /// dimensions reaches 1e-10 of the optimum within 200 and 800 generations.
    #[test]
    fn it_minimises_the_sphere_and_an_ill_conditioned_ellipsoid() {
        let n = 10;
        let ellipsoid = |x: &[f64]| -> f64 {
            x.iter()
                .enumerate()
                .map(|(i, v)| 1e6f64.powf(i as f64 / (n - 1) as f64) * v * v)
                .sum()
        };
        let sphere = |x: &[f64]| -> f64 { x.iter().map(|v| v * v).sum() };
        for (name, f, limit) in [
            ("sphere", &sphere as &dyn Fn(&[f64]) -> f64, 200),
            ("ellipsoid", &ellipsoid, 800),
        ] {
            let mut es = CmaEs::new(vec![1.0; n], 0.5, 4 + (3.0 * (n as f64).ln()) as usize);
            let mut rng = rng::seeded(7);
            let mut generations = 0;
            while f(es.mean()) > 1e-10 && generations < limit {
                let genomes = es.ask(&mut rng);
                let fitness: Vec<f64> = genomes.iter().map(|g| -f(g)).collect();
                es.tell(&genomes, &fitness);
                generations += 1;
            }
            assert!(
                f(es.mean()) <= 1e-10,
                "{name}: {} after {generations} generations",
                f(es.mean())
            );
        }
    }

    #[test]
    fn a_seed_gives_the_same_generations() {
        let run = || {
            let mut es = CmaEs::new(vec![0.3; 4], 1.0, 8);
            let mut rng = rng::seeded(11);
            for _ in 0..20 {
                let g = es.ask(&mut rng);
                let f: Vec<f64> = g
                    .iter()
                    .map(|x| -x.iter().map(|v| v.abs()).sum::<f64>())
                    .collect();
                es.tell(&g, &f);
            }
            (es.mean().to_vec(), es.sigma())
        };
        assert_eq!(run(), run());
    }
}
