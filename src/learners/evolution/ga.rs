//! A plain genetic algorithm, as the report's future work means one: a population of weight
//! vectors, the best few kept unchanged (elitism), the rest bred from parents picked by
//! tournament, with uniform crossover and Gaussian mutation. It maximises.

use crate::rng::{self, Rng};

/// How a generation is bred from the last.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Breeding {
    /// The fittest this many pass to the next generation unchanged.
    pub elite: usize,
    /// Each parent is the fittest of this many genomes drawn at random (with replacement).
    pub tournament: usize,
    /// The chance that a child mixes two parents gene by gene (each gene from either with
    /// chance 1/2) rather than copying its first parent.
    pub crossover: f64,
    /// The chance that each gene of a child is mutated ...
    pub mutation_rate: f64,
    /// ... by adding this times a standard normal draw.
    pub mutation_sigma: f64,
}

/// The population between generations.
#[derive(Debug, Clone)]
pub struct Ga {
    genomes: Vec<Vec<f64>>,
    breeding: Breeding,
}

impl Ga {
    /// A GA whose first generation is `genomes`.
    pub fn new(genomes: Vec<Vec<f64>>, breeding: Breeding) -> Ga {
        Ga { genomes, breeding }
    }

    /// This generation's genomes.
    pub fn genomes(&self) -> &[Vec<f64>] {
        &self.genomes
    }

    /// Breeds the next generation from this one's `fitness` (higher is better; ties keep the
    /// population's order), every draw from `rng`.
    pub fn tell(&mut self, fitness: &[f64], rng: &mut Rng) {
        let size = self.genomes.len();
        let mut order: Vec<usize> = (0..size).collect();
        order.sort_by(|&a, &b| fitness[b].total_cmp(&fitness[a]));
        let b = self.breeding;
        let mut next: Vec<Vec<f64>> = order[..b.elite.min(size)]
            .iter()
            .map(|&k| self.genomes[k].clone())
            .collect();
        let pick = |rng: &mut Rng| -> usize {
            (0..b.tournament.max(1))
                .map(|_| rng::below(rng, size))
                .reduce(|x, y| {
                    // The fitter, or on a tie the one earlier in the population.
                    match fitness[y].total_cmp(&fitness[x]) {
                        std::cmp::Ordering::Greater => y,
                        std::cmp::Ordering::Equal => x.min(y),
                        std::cmp::Ordering::Less => x,
                    }
                })
                .expect("a tournament has at least one entrant")
        };
        while next.len() < size {
            let first = &self.genomes[pick(rng)];
            let mut child = first.clone();
            if rng::next_double(rng) < b.crossover {
                let second = &self.genomes[pick(rng)];
                for (gene, other) in child.iter_mut().zip(second) {
                    if rng::next_double(rng) < 0.5 {
                        *gene = *other;
                    }
                }
            }
            for gene in &mut child {
                if rng::next_double(rng) < b.mutation_rate {
                    *gene += b.mutation_sigma * rng::standard_normal(rng);
                }
            }
            next.push(child);
        }
        self.genomes = next;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BREEDING: Breeding = Breeding {
        elite: 2,
        tournament: 3,
        crossover: 0.5,
        mutation_rate: 1.0,
        mutation_sigma: 0.1,
    };

    #[test]
    fn the_elite_pass_unchanged_and_the_population_keeps_its_size() {
        let genomes: Vec<Vec<f64>> = (0..6).map(|i| vec![i as f64; 3]).collect();
        let mut ga = Ga::new(genomes, BREEDING);
        let fitness = [0.0, 5.0, 1.0, 9.0, 2.0, 3.0];
        ga.tell(&fitness, &mut rng::seeded(1));
        assert_eq!(ga.genomes().len(), 6);
        assert_eq!(ga.genomes()[0], vec![3.0; 3]);
        assert_eq!(ga.genomes()[1], vec![1.0; 3]);
    }

    #[test]
    fn it_climbs_a_smooth_hill() {
        let f = |x: &[f64]| -> f64 { -x.iter().map(|v| (v - 2.0).powi(2)).sum::<f64>() };
        let mut rng = rng::seeded(5);
        let genomes = (0..30)
            .map(|_| (0..4).map(|_| rng::standard_normal(&mut rng)).collect())
            .collect();
        let mut ga = Ga::new(genomes, BREEDING);
        for _ in 0..150 {
            let fitness: Vec<f64> = ga.genomes().iter().map(|g| f(g)).collect();
            ga.tell(&fitness, &mut rng);
        }
        let best = ga.genomes()[0].clone();
        assert!(f(&best) > -0.05, "{best:?}");
    }
}
