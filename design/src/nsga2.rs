//! NSGA-II (Deb, Pratap, Agarwal, Meyarivan 2002) with constraint domination, as an ask/tell
//! loop: [`Nsga2::ask`] gives the designs to evaluate, [`Nsga2::tell`] takes their
//! evaluations in the same order. Whoever evaluates (a loop, rayon, a Dask cluster), the same
//! seed gives the same populations: every random draw is made here, in order, from one
//! generator, and the evaluations are pure.
//!
//! Variation is the paper's: binary tournaments on (rank, crowding distance), simulated
//! binary crossover (SBX) and polynomial mutation within the bounds. Selection is the
//! elitist merge of parents and offspring by non-dominated fronts and crowding distance.
//! Domination is constrained (Deb 2000): a feasible design beats an infeasible one; two
//! infeasible designs compare by their total constraint violation; two feasible ones by Pareto
//! domination of their objectives (all minimised).

/// A design's evaluation: objectives to minimise (NaN counts as +∞: the worst) and the total
/// violation of the constraints (0 when feasible).
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// The objectives, minimised.
    pub objectives: Vec<f64>,
    /// The sum of the constraints' violations (0: feasible).
    pub violation: f64,
}

impl Evaluation {
    /// Whether every constraint holds.
    pub fn feasible(&self) -> bool {
        self.violation <= 0.0
    }
}

/// The search's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// Designs per generation (rounded up to an even number, at least 4).
    pub population: usize,
    /// Generations after the first (random) one.
    pub generations: usize,
    /// The random generator's seed.
    pub seed: u64,
    /// Probability that a pair of parents is crossed (SBX).
    pub crossover_probability: f64,
    /// SBX distribution index (larger: children closer to their parents).
    pub crossover_eta: f64,
    /// Probability that a variable mutates (default: one over the number of variables).
    pub mutation_probability: Option<f64>,
    /// Polynomial mutation's distribution index.
    pub mutation_eta: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            population: 64,
            generations: 50,
            seed: 1,
            crossover_probability: 0.9,
            crossover_eta: 15.0,
            mutation_probability: None,
            mutation_eta: 20.0,
        }
    }
}

/// A member of the population.
#[derive(Clone, Debug, PartialEq)]
pub struct Individual {
    /// The variables.
    pub x: Vec<f64>,
    /// Its evaluation.
    pub eval: Evaluation,
    /// Its non-dominated front (0: the best).
    pub rank: usize,
    /// Its crowding distance within its front.
    pub crowding: f64,
}

/// The random generator (SplitMix64: small, fast and the same everywhere).
#[derive(Clone, Debug)]
struct Rng(u64);

impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }
}

/// The search: bounds, settings, the population and the generator.
#[derive(Clone, Debug)]
pub struct Nsga2 {
    lower: Vec<f64>,
    upper: Vec<f64>,
    settings: Settings,
    rng: Rng,
    population: Vec<Individual>,
    pending: Option<Vec<Vec<f64>>>,
    generation: usize,
    archive: Vec<Individual>,
}

/// Whether `a` constrained-dominates `b`.
pub fn dominates(a: &Evaluation, b: &Evaluation) -> bool {
    match (a.feasible(), b.feasible()) {
        (true, false) => true,
        (false, true) => false,
        (false, false) => a.violation < b.violation,
        (true, true) => {
            let mut better = false;
            for (x, y) in a.objectives.iter().zip(&b.objectives) {
                let (x, y) = (worst_if_nan(*x), worst_if_nan(*y));
                if x > y {
                    return false;
                }
                if x < y {
                    better = true;
                }
            }
            better
        }
    }
}

fn worst_if_nan(x: f64) -> f64 {
    if x.is_nan() { f64::INFINITY } else { x }
}

/// Fast non-dominated sorting: the fronts, as indices into `evals` (each front in index
/// order).
pub fn fronts(evals: &[&Evaluation]) -> Vec<Vec<usize>> {
    let n = evals.len();
    let mut dominated_by = vec![0usize; n];
    let mut dominates_list: Vec<Vec<usize>> = vec![vec![]; n];
    for i in 0..n {
        for j in i + 1..n {
            if dominates(evals[i], evals[j]) {
                dominates_list[i].push(j);
                dominated_by[j] += 1;
            } else if dominates(evals[j], evals[i]) {
                dominates_list[j].push(i);
                dominated_by[i] += 1;
            }
        }
    }
    let mut out = vec![];
    let mut current: Vec<usize> = (0..n).filter(|&i| dominated_by[i] == 0).collect();
    while !current.is_empty() {
        let mut next = vec![];
        for &i in &current {
            for &j in &dominates_list[i] {
                dominated_by[j] -= 1;
                if dominated_by[j] == 0 {
                    next.push(j);
                }
            }
        }
        next.sort_unstable();
        out.push(current);
        current = next;
    }
    out
}

/// Crowding distances of one front (its members' evaluations), in its order: boundary members
/// of each objective get +∞.
pub fn crowding(front: &[&Evaluation]) -> Vec<f64> {
    let n = front.len();
    let mut d = vec![0.0; n];
    if n == 0 {
        return d;
    }
    let m = front[0].objectives.len();
    let mut idx: Vec<usize> = (0..n).collect();
    for k in 0..m {
        let val = |i: usize| worst_if_nan(front[i].objectives[k]);
        idx.sort_by(|&a, &b| val(a).total_cmp(&val(b)).then(a.cmp(&b)));
        let (lo, hi) = (val(idx[0]), val(idx[n - 1]));
        d[idx[0]] = f64::INFINITY;
        d[idx[n - 1]] = f64::INFINITY;
        let span = hi - lo;
        if !(span.is_finite() && span > 0.0) {
            continue;
        }
        for w in 1..n.saturating_sub(1) {
            let gap = val(idx[w + 1]) - val(idx[w - 1]);
            d[idx[w]] += if gap.is_finite() { gap / span } else { f64::INFINITY };
        }
    }
    d
}

impl Nsga2 {
    /// A search over the box `lower..=upper` (one bound pair per variable, `lower ≤ upper`).
    ///
    /// # Panics
    /// If the bounds differ in length, are empty, or are reversed or not finite.
    pub fn new(lower: Vec<f64>, upper: Vec<f64>, settings: Settings) -> Nsga2 {
        assert_eq!(lower.len(), upper.len(), "one lower and one upper bound per variable");
        assert!(!lower.is_empty(), "at least one variable");
        assert!(lower.iter().zip(&upper).all(|(l, u)| l.is_finite() && u.is_finite() && l <= u), "bounds l ≤ u");
        let mut settings = settings;
        settings.population = settings.population.max(4).div_ceil(2) * 2;
        let rng = Rng(settings.seed ^ 0x005e_ed0f_75a9_u64);
        Nsga2 { lower, upper, settings, rng, population: vec![], pending: None, generation: 0, archive: vec![] }
    }

    /// The settings (the population rounded as used).
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// Generations told so far (0 before the first [`Nsga2::tell`]; the random one is the
    /// first).
    pub fn generation(&self) -> usize {
        self.generation
    }

    /// Whether every generation has been told.
    pub fn done(&self) -> bool {
        self.generation > self.settings.generations
    }

    /// The current population (after the latest [`Nsga2::tell`]), in selection order.
    pub fn population(&self) -> &[Individual] {
        &self.population
    }

    /// The feasible designs no evaluated design dominates: the search's non-dominated archive
    /// over every generation (not only the last population, which keeps a bounded and
    /// crowding-thinned part of it), in the order they were found.
    pub fn front(&self) -> Vec<&Individual> {
        self.archive.iter().collect()
    }

    /// Adds the feasible evaluations of a generation to the archive: each one that no member
    /// dominates (or equals) enters, and the members it dominates leave.
    fn update_archive(&mut self, new: &[Individual]) {
        for ind in new.iter().filter(|i| i.eval.feasible()) {
            let o = &ind.eval.objectives;
            if o.iter().any(|v| v.is_nan()) {
                continue;
            }
            if self.archive.iter().any(|a| dominates(&a.eval, &ind.eval) || a.eval.objectives == *o) {
                continue;
            }
            self.archive.retain(|a| !dominates(&ind.eval, &a.eval));
            self.archive.push(Individual { rank: 0, crowding: 0.0, ..ind.clone() });
        }
    }

    /// The designs to evaluate next: the random first population, then each generation's
    /// offspring. Asking again before telling gives the same designs.
    pub fn ask(&mut self) -> Vec<Vec<f64>> {
        if let Some(p) = &self.pending {
            return p.clone();
        }
        let n = self.settings.population;
        let designs = if self.population.is_empty() {
            // Latin hypercube: each variable's range cut into n strata, one design in each.
            let dims = self.lower.len();
            let mut cols: Vec<Vec<f64>> = Vec::with_capacity(dims);
            for k in 0..dims {
                let mut strata: Vec<usize> = (0..n).collect();
                for i in (1..n).rev() {
                    let j = self.rng.below(i + 1);
                    strata.swap(i, j);
                }
                let (lo, hi) = (self.lower[k], self.upper[k]);
                cols.push(strata.iter().map(|&s| lo + (hi - lo) * (s as f64 + self.rng.unit()) / n as f64).collect());
            }
            (0..n).map(|i| (0..dims).map(|k| cols[k][i]).collect()).collect()
        } else {
            let mut kids = Vec::with_capacity(n);
            while kids.len() < n {
                let a = self.tournament();
                let b = self.tournament();
                let (c, d) = self.crossover(&self.population[a].x.clone(), &self.population[b].x.clone());
                kids.push(self.mutate(c));
                kids.push(self.mutate(d));
            }
            kids.truncate(n);
            kids
        };
        self.pending = Some(designs.clone());
        designs
    }

    /// Takes the evaluations of the designs of the last [`Nsga2::ask`], in its order, and
    /// selects the next population.
    ///
    /// # Panics
    /// If nothing was asked, or the count differs from the designs asked.
    pub fn tell(&mut self, evals: Vec<Evaluation>) {
        let designs = self.pending.take().expect("tell follows ask");
        assert_eq!(designs.len(), evals.len(), "one evaluation per design asked");
        let offspring: Vec<Individual> =
            designs.into_iter().zip(evals).map(|(x, eval)| Individual { x, eval, rank: 0, crowding: 0.0 }).collect();
        self.update_archive(&offspring);
        let mut all: Vec<Individual> = std::mem::take(&mut self.population);
        all.extend(offspring);
        let n = self.settings.population;
        let refs: Vec<&Evaluation> = all.iter().map(|i| &i.eval).collect();
        let fs = fronts(&refs);
        let mut chosen: Vec<(usize, usize, f64)> = Vec::with_capacity(n);
        for (rank, f) in fs.iter().enumerate() {
            let members: Vec<&Evaluation> = f.iter().map(|&i| &all[i].eval).collect();
            let cd = crowding(&members);
            let mut ranked: Vec<(usize, usize, f64)> = f.iter().zip(cd).map(|(&i, d)| (i, rank, d)).collect();
            if chosen.len() + ranked.len() > n {
                // The last front that fits in part: its most spread members.
                ranked.sort_by(|a, b| b.2.total_cmp(&a.2).then(a.0.cmp(&b.0)));
                ranked.truncate(n - chosen.len());
            }
            chosen.extend(ranked);
            if chosen.len() >= n {
                break;
            }
        }
        let mut slots: Vec<Option<Individual>> = all.into_iter().map(Some).collect();
        self.population = chosen
            .into_iter()
            .map(|(i, rank, d)| {
                let mut ind = slots[i].take().expect("chosen once");
                ind.rank = rank;
                ind.crowding = d;
                ind
            })
            .collect();
        self.generation += 1;
    }

    /// Binary tournament on (rank, crowding): the index of the winner.
    fn tournament(&mut self) -> usize {
        let n = self.population.len();
        let (a, b) = (self.rng.below(n), self.rng.below(n));
        let (x, y) = (&self.population[a], &self.population[b]);
        if x.rank < y.rank || (x.rank == y.rank && x.crowding > y.crowding) {
            a
        } else if y.rank < x.rank || (x.rank == y.rank && y.crowding > x.crowding) {
            b
        } else if self.rng.unit() < 0.5 {
            a
        } else {
            b
        }
    }

    /// Simulated binary crossover of two parents within the bounds.
    fn crossover(&mut self, p1: &[f64], p2: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let (mut c1, mut c2) = (p1.to_vec(), p2.to_vec());
        if self.rng.unit() > self.settings.crossover_probability {
            return (c1, c2);
        }
        let eta = self.settings.crossover_eta;
        for k in 0..p1.len() {
            if self.rng.unit() > 0.5 {
                continue;
            }
            let (lo, hi) = (self.lower[k], self.upper[k]);
            let (a, b) = if p1[k] < p2[k] { (p1[k], p2[k]) } else { (p2[k], p1[k]) };
            if (b - a).abs() <= 1e-14 || hi <= lo {
                continue;
            }
            let u = self.rng.unit();
            let child = |beta: f64| {
                let alpha = 2.0 - beta.powf(-(eta + 1.0));
                if u <= 1.0 / alpha {
                    (u * alpha).powf(1.0 / (eta + 1.0))
                } else {
                    (1.0 / (2.0 - u * alpha)).powf(1.0 / (eta + 1.0))
                }
            };
            let bq1 = child(1.0 + 2.0 * (a - lo) / (b - a));
            let bq2 = child(1.0 + 2.0 * (hi - b) / (b - a));
            let y1 = (0.5 * ((a + b) - bq1 * (b - a))).clamp(lo, hi);
            let y2 = (0.5 * ((a + b) + bq2 * (b - a))).clamp(lo, hi);
            if self.rng.unit() <= 0.5 {
                c1[k] = y2;
                c2[k] = y1;
            } else {
                c1[k] = y1;
                c2[k] = y2;
            }
        }
        (c1, c2)
    }

    /// Polynomial mutation within the bounds.
    fn mutate(&mut self, mut x: Vec<f64>) -> Vec<f64> {
        let pm = self.settings.mutation_probability.unwrap_or(1.0 / x.len() as f64);
        let eta = self.settings.mutation_eta;
        for k in 0..x.len() {
            if self.rng.unit() >= pm {
                continue;
            }
            let (lo, hi) = (self.lower[k], self.upper[k]);
            if hi <= lo {
                continue;
            }
            let y = x[k];
            let (d1, d2) = ((y - lo) / (hi - lo), (hi - y) / (hi - lo));
            let u = self.rng.unit();
            let p = 1.0 / (eta + 1.0);
            let dq = if u < 0.5 {
                let v = 2.0 * u + (1.0 - 2.0 * u) * (1.0 - d1).powf(eta + 1.0);
                v.powf(p) - 1.0
            } else {
                let v = 2.0 * (1.0 - u) + 2.0 * (u - 0.5) * (1.0 - d2).powf(eta + 1.0);
                1.0 - v.powf(p)
            };
            x[k] = (y + dq * (hi - lo)).clamp(lo, hi);
        }
        x
    }
}

/// The hypervolume dominated by `points` (objectives minimised) and bounded by `reference`:
/// exact, by slicing along the last objective (fine for the fronts of a search: a few hundred
/// points in two to four objectives). Points not strictly better than the reference in every
/// objective add nothing.
pub fn hypervolume(points: &[Vec<f64>], reference: &[f64]) -> f64 {
    let pts: Vec<&[f64]> = points
        .iter()
        .map(Vec::as_slice)
        .filter(|p| p.iter().zip(reference).all(|(x, r)| x.is_finite() && x < r))
        .collect();
    hv(&pts, reference)
}

fn hv(pts: &[&[f64]], reference: &[f64]) -> f64 {
    let m = reference.len();
    if pts.is_empty() {
        return 0.0;
    }
    if m == 1 {
        return reference[0] - pts.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min);
    }
    if m == 2 {
        let mut s: Vec<&[f64]> = pts.to_vec();
        s.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
        // Sweep: sorted by the first objective, each point adds the strip up to the next
        // point's first objective, below the lowest second objective so far.
        let (mut area, mut best_y) = (0.0, reference[1]);
        for (i, p) in s.iter().enumerate() {
            best_y = best_y.min(p[1]);
            let x_next = if i + 1 < s.len() { s[i + 1][0] } else { reference[0] };
            area += (x_next - p[0]) * (reference[1] - best_y);
        }
        return area;
    }
    // Slices along the last objective: between consecutive values, the (m-1)-dimensional
    // volume of the points at or below the slice.
    let last = m - 1;
    let mut s: Vec<&[f64]> = pts.to_vec();
    s.sort_by(|a, b| a[last].total_cmp(&b[last]));
    let mut vol = 0.0;
    for i in 0..s.len() {
        let top = if i + 1 < s.len() { s[i + 1][last] } else { reference[last] };
        let depth = top - s[i][last];
        if depth <= 0.0 {
            continue;
        }
        let below: Vec<&[f64]> = s[..=i].iter().map(|p| &p[..last]).collect();
        vol += depth * hv(&below, &reference[..last]);
    }
    vol
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(o: &[f64], v: f64) -> Evaluation {
        Evaluation { objectives: o.to_vec(), violation: v }
    }

    #[test]
    fn domination_is_constrained_and_fronts_sort() {
        assert!(dominates(&ev(&[1.0, 1.0], 0.0), &ev(&[2.0, 1.0], 0.0)));
        assert!(!dominates(&ev(&[1.0, 2.0], 0.0), &ev(&[2.0, 1.0], 0.0)));
        assert!(dominates(&ev(&[9.0, 9.0], 0.0), &ev(&[0.0, 0.0], 0.1)));
        assert!(dominates(&ev(&[9.0, 9.0], 0.1), &ev(&[0.0, 0.0], 0.2)));
        assert!(dominates(&ev(&[1.0, 1.0], 0.0), &ev(&[f64::NAN, 1.0], 0.0)));
        let e = [ev(&[1.0, 4.0], 0.0), ev(&[2.0, 2.0], 0.0), ev(&[3.0, 3.0], 0.0), ev(&[0.0, 0.0], 1.0)];
        let refs: Vec<&Evaluation> = e.iter().collect();
        assert_eq!(fronts(&refs), vec![vec![0, 1], vec![2], vec![3]]);
        let f = [ev(&[1.0, 4.0], 0.0), ev(&[2.0, 3.0], 0.0), ev(&[3.0, 1.0], 0.0)];
        let c = crowding(&[&f[0], &f[1], &f[2]]);
        assert!(c[0].is_infinite() && c[2].is_infinite() && c[1].is_finite());
    }

    #[test]
    fn hypervolume_of_known_sets() {
        let r = [1.0, 1.0];
        assert!((hypervolume(&[vec![0.5, 0.5]], &r) - 0.25).abs() < 1e-15);
        let two = hypervolume(&[vec![0.25, 0.75], vec![0.75, 0.25]], &r);
        assert!((two - (0.75 * 0.25 + 0.25 * 0.75 - 0.25 * 0.25)).abs() < 1e-15, "{two}");
        // A dominated point and one beyond the reference add nothing.
        let same = hypervolume(&[vec![0.25, 0.75], vec![0.75, 0.25], vec![0.8, 0.8], vec![1.5, 0.0]], &r);
        assert!((same - two).abs() < 1e-15);
        let cube = hypervolume(&[vec![0.5, 0.5, 0.5]], &[1.0, 1.0, 1.0]);
        assert!((cube - 0.125).abs() < 1e-15);
        let l = hypervolume(&[vec![0.0, 0.5, 0.5], vec![0.5, 0.0, 0.5], vec![0.5, 0.5, 0.0]], &[1.0, 1.0, 1.0]);
        // Three unit-half slabs: 3 × 0.25 − 3 × 0.125 + 0.125.
        assert!((l - 0.5).abs() < 1e-15, "{l}");
    }

    #[test]
    fn the_same_seed_gives_the_same_search_and_bounds_hold() {
        let run = |seed| {
            let mut s = Nsga2::new(
                vec![0.0, -1.0],
                vec![1.0, 1.0],
                Settings { population: 20, generations: 5, seed, ..Settings::default() },
            );
            while !s.done() {
                let xs = s.ask();
                assert!(xs.iter().all(|x| (0.0..=1.0).contains(&x[0]) && (-1.0..=1.0).contains(&x[1])));
                s.tell(xs.iter().map(|x| ev(&[x[0], 1.0 - x[0] + x[1] * x[1]], 0.0)).collect());
            }
            s.population().to_vec()
        };
        assert_eq!(run(3), run(3));
        assert_ne!(run(3), run(4));
    }
}
