//! A design optimisation: objectives and constraints over the design indices of a task, the
//! search ([`crate::nsga2`]), its history and its result (the feasible Pareto designs and the
//! knee). Evaluation is a pure function of a design ([`Problem::evaluate`]), so the caller may
//! run each generation's designs anywhere (a loop, rayon, a cluster) and get the same search.

use crate::indices::{INDEX_NAMES, Indices, evaluate, index_names};
use crate::keys::{DesignError, apply};
use crate::nsga2::{Evaluation, Nsga2, Settings, dominates, hypervolume};
use crate::space::Space;
use crate::task::Task;

/// An index to minimise or maximise.
#[derive(Clone, Debug, PartialEq)]
pub struct Objective {
    /// The index's name ([`INDEX_NAMES`]).
    pub index: &'static str,
    /// Maximise (else minimise).
    pub maximize: bool,
}

/// `index >= bound` or `index <= bound`.
#[derive(Clone, Debug, PartialEq)]
pub struct Constraint {
    /// The index's name.
    pub index: &'static str,
    /// `>=` (else `<=`).
    pub at_least: bool,
    /// The bound.
    pub bound: f64,
}

impl Constraint {
    /// Parses `K>=V` or `K<=V` (spaces allowed); `available` are the indices the task gives.
    pub fn parse(text: &str, available: &[&'static str]) -> Result<Constraint, String> {
        let (at_least, (k, v)) = if let Some(kv) = text.split_once(">=") {
            (true, kv)
        } else if let Some(kv) = text.split_once("<=") {
            (false, kv)
        } else {
            return Err(format!("constraint `{text}`: write INDEX>=VALUE or INDEX<=VALUE"));
        };
        let index = index_named(k.trim(), available).map_err(|m| format!("constraint `{text}`: {m}"))?;
        let bound: f64 =
            v.trim().parse().map_err(|_| format!("constraint `{text}`: `{}` is not a number", v.trim()))?;
        if !bound.is_finite() {
            return Err(format!("constraint `{text}`: the bound must be finite"));
        }
        Ok(Constraint { index, at_least, bound })
    }

    /// The violation of a value (0 when met; relative to the bound's size, at least 1; 10⁶
    /// for NaN: the index is not defined for that design).
    pub fn violation(&self, x: f64) -> f64 {
        if x.is_nan() {
            return 1e6;
        }
        let gap = if self.at_least { self.bound - x } else { x - self.bound };
        gap.max(0.0) / self.bound.abs().max(1.0)
    }
}

impl std::fmt::Display for Constraint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}{}{}", self.index, if self.at_least { ">=" } else { "<=" }, self.bound)
    }
}

/// The index named `name` among `available` (the task's); else why not.
pub fn index_named(name: &str, available: &[&'static str]) -> Result<&'static str, String> {
    match INDEX_NAMES.iter().find(|n| **n == name) {
        None => Err(format!("`{name}` is not an index (one of {})", INDEX_NAMES.join(", "))),
        Some(n) if !available.contains(n) => Err(format!(
            "`{name}` needs the task to ask for it ({} in the task file)",
            if n.contains("volume") { "[volumes] resolution = …" } else { "[tolerance] mm = …, deg = …" }
        )),
        Some(n) => Ok(n),
    }
}

/// One evaluated design: its variables and its indices, or why it is not a robot.
#[derive(Clone, Debug, PartialEq)]
pub struct DesignResult {
    /// The varied keys' values (file units).
    pub x: Vec<f64>,
    /// The indices, or the design's error.
    pub outcome: Result<Indices, DesignError>,
}

/// What to optimise: a space, a task, objectives and constraints.
#[derive(Clone, Debug)]
pub struct Problem {
    /// The design space.
    pub space: Space,
    /// The task.
    pub task: Task,
    /// The objectives (at least one).
    pub objectives: Vec<Objective>,
    /// The constraints.
    pub constraints: Vec<Constraint>,
}

/// The violation of a design that is not a robot (worse than any robot's).
pub const INVALID_VIOLATION: f64 = 1e12;

impl Problem {
    /// Checks the objectives: at least one, each an index the task gives, none twice.
    pub fn new(
        space: Space,
        task: Task,
        objectives: Vec<Objective>,
        constraints: Vec<Constraint>,
    ) -> Result<Problem, String> {
        if objectives.is_empty() {
            return Err("give at least one objective (--minimize INDEX or --maximize INDEX)".into());
        }
        let avail = index_names(&task);
        for (k, o) in objectives.iter().enumerate() {
            index_named(o.index, &avail)?;
            if objectives[..k].iter().any(|p| p.index == o.index) {
                return Err(format!("`{}` is an objective twice", o.index));
            }
        }
        for c in &constraints {
            index_named(c.index, &avail)?;
        }
        Ok(Problem { space, task, objectives, constraints })
    }

    /// The base geometry's values of the varied keys (file units): the design one has.
    pub fn base_values(&self) -> Vec<f64> {
        self.space.keys.iter().map(|k| crate::keys::value_of(self.space.base.params(), k)).collect()
    }

    /// Evaluates one design (pure: the same design gives the same result anywhere).
    pub fn evaluate(&self, x: &[f64]) -> DesignResult {
        let outcome = apply(self.space.base.params(), &self.space.keys, x).map(|g| evaluate(&g, &self.task));
        DesignResult { x: x.to_vec(), outcome }
    }

    /// The search's view of a result: the objectives minimised (a maximised one negated; NaN
    /// the worst) and the total violation.
    pub fn evaluation(&self, r: &DesignResult) -> Evaluation {
        match &r.outcome {
            Err(_) => {
                Evaluation { objectives: vec![f64::INFINITY; self.objectives.len()], violation: INVALID_VIOLATION }
            }
            Ok(ix) => Evaluation {
                objectives: self
                    .objectives
                    .iter()
                    .map(|o| {
                        let v = ix.get(o.index).unwrap_or(f64::NAN);
                        if v.is_nan() {
                            f64::INFINITY
                        } else if o.maximize {
                            -v
                        } else {
                            v
                        }
                    })
                    .collect(),
                violation: self.constraints.iter().map(|c| c.violation(ix.get(c.index).unwrap_or(f64::NAN))).sum(),
            },
        }
    }
}

/// One generation of the history.
#[derive(Clone, Debug, PartialEq)]
pub struct Generation {
    /// 0 for the random first population.
    pub generation: usize,
    /// Designs evaluated so far.
    pub evaluations: usize,
    /// Feasible designs in the population.
    pub feasible: usize,
    /// Hypervolume of the feasible first front (minimised objectives; against the reference
    /// point fixed at the first generation with a feasible design: each objective's worst
    /// feasible value then, plus a tenth of its range).
    pub hypervolume: f64,
    /// The best feasible value of each objective (its own sense and units; NaN without a
    /// feasible design).
    pub best: Vec<f64>,
}

/// Evaluates a generation's designs (each the varied keys' values), returning their results
/// in order.
pub type Evaluator<'a> = dyn FnMut(&Problem, &[Vec<f64>]) -> Vec<DesignResult> + 'a;

/// A running optimisation: the search, every design evaluated, the history.
pub struct Run {
    /// The problem.
    pub problem: Problem,
    search: Nsga2,
    /// Every evaluated design, in evaluation order.
    pub archive: Vec<DesignResult>,
    /// One entry per generation told.
    pub history: Vec<Generation>,
    reference: Option<Vec<f64>>,
}

impl Run {
    /// A run of `problem` with `settings`.
    pub fn new(problem: Problem, settings: Settings) -> Run {
        let search = Nsga2::new(problem.space.lower.clone(), problem.space.upper.clone(), settings);
        Run { problem, search, archive: vec![], history: vec![], reference: None }
    }

    /// The search's settings.
    pub fn settings(&self) -> &Settings {
        self.search.settings()
    }

    /// Whether every generation has run.
    pub fn done(&self) -> bool {
        self.search.done()
    }

    /// The next generation's designs.
    pub fn ask(&mut self) -> Vec<Vec<f64>> {
        self.search.ask()
    }

    /// Takes the results of the designs of the last [`Run::ask`], in its order.
    pub fn tell(&mut self, results: Vec<DesignResult>) {
        let evals: Vec<Evaluation> = results.iter().map(|r| self.problem.evaluation(r)).collect();
        self.archive.extend(results);
        self.search.tell(evals);
        let pop = self.search.population();
        let feasible: Vec<&Evaluation> = pop.iter().map(|i| &i.eval).filter(|e| e.feasible()).collect();
        if self.reference.is_none() && !feasible.is_empty() {
            let m = self.problem.objectives.len();
            self.reference = Some(
                (0..m)
                    .map(|k| {
                        let vals = feasible.iter().map(|e| e.objectives[k]).filter(|v| v.is_finite());
                        let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
                        if lo > hi { f64::INFINITY } else { hi + 0.1 * (hi - lo).max(hi.abs() * 1e-3).max(1e-12) }
                    })
                    .collect(),
            );
        }
        let front: Vec<Vec<f64>> = self.search.front().iter().map(|i| i.eval.objectives.clone()).collect();
        let hv = self.reference.as_ref().map_or(0.0, |r| hypervolume(&front, r));
        let best = self
            .problem
            .objectives
            .iter()
            .enumerate()
            .map(|(k, o)| {
                let b = feasible.iter().map(|e| e.objectives[k]).fold(f64::INFINITY, f64::min);
                if b.is_finite() { if o.maximize { -b } else { b } } else { f64::NAN }
            })
            .collect();
        self.history.push(Generation {
            generation: self.search.generation() - 1,
            evaluations: self.archive.len(),
            feasible: feasible.len(),
            hypervolume: hv,
            best,
        });
    }

    /// Runs every remaining generation, each generation's designs evaluated by `eval` (which
    /// returns their results in order); `progress(generation)` after each.
    pub fn run_with(&mut self, eval: &mut Evaluator<'_>, progress: &mut dyn FnMut(&Generation)) {
        while !self.done() {
            let xs = self.ask();
            let results = eval(&self.problem, &xs);
            self.tell(results);
            progress(self.history.last().expect("a generation was told"));
        }
    }

    /// The feasible Pareto designs of the final population, distinct, in population order.
    pub fn front(&self) -> Vec<DesignResult> {
        let mut out: Vec<DesignResult> = vec![];
        for ind in self.search.front() {
            if out.iter().any(|d| d.x == ind.x) {
                continue;
            }
            let r = self.archive.iter().rev().find(|r| r.x == ind.x).expect("every member was evaluated");
            out.push(r.clone());
        }
        out
    }

    /// The knee of the front: with one objective its best design; else the design nearest
    /// the ideal point of the front with each objective scaled to [0, 1] over the front.
    /// `None` without a feasible design.
    pub fn knee(&self) -> Option<DesignResult> {
        self.knee_of(self.front())
    }

    /// The design to build instead of `base`: the knee ([`Run::knee`]) of the front's designs
    /// that dominate `base` (better or equal in every objective, better in one; every
    /// feasible design dominates an infeasible base), or of the whole front when none does.
    pub fn best(&self, base: &DesignResult) -> Option<DesignResult> {
        let front = self.front();
        let b = self.problem.evaluation(base);
        let better: Vec<DesignResult> =
            front.iter().filter(|r| dominates(&self.problem.evaluation(r), &b)).cloned().collect();
        self.knee_of(if better.is_empty() { front } else { better })
    }

    /// [`Run::best`] over the base design ([`Problem::base_values`]): what best.toml holds.
    pub fn best_design(&self) -> Option<DesignResult> {
        self.best(&self.problem.evaluate(&self.problem.base_values()))
    }

    fn knee_of(&self, front: Vec<DesignResult>) -> Option<DesignResult> {
        let objs: Vec<Vec<f64>> = front.iter().map(|r| self.problem.evaluation(r).objectives).collect();
        let m = self.problem.objectives.len();
        let lo: Vec<f64> = (0..m).map(|k| objs.iter().map(|o| o[k]).fold(f64::INFINITY, f64::min)).collect();
        let hi: Vec<f64> = (0..m).map(|k| objs.iter().map(|o| o[k]).fold(f64::NEG_INFINITY, f64::max)).collect();
        let dist = |o: &[f64]| -> f64 {
            (0..m)
                .map(|k| {
                    let span = hi[k] - lo[k];
                    if span > 0.0 { ((o[k] - lo[k]) / span).powi(2) } else { 0.0 }
                })
                .sum()
        };
        let best = (0..front.len()).min_by(|&a, &b| dist(&objs[a]).total_cmp(&dist(&objs[b])).then(a.cmp(&b)))?;
        Some(front[best].clone())
    }

    /// Why no design is feasible: the least-violated constraint (the one whose best value
    /// over every valid design evaluated came nearest its bound, among those never met) and
    /// the three designs of least total violation, with their constraint values.
    pub fn infeasibility(&self) -> String {
        let valid: Vec<(&DesignResult, &Indices)> =
            self.archive.iter().filter_map(|r| r.outcome.as_ref().ok().map(|ix| (r, ix))).collect();
        if valid.is_empty() {
            let why =
                self.archive.iter().find_map(|r| r.outcome.as_ref().err()).map(|e| e.to_string()).unwrap_or_default();
            return format!("no design of the space is a robot ({} evaluated; for example: {why})", self.archive.len());
        }
        let mut msg = format!("no feasible design in {} evaluated", self.archive.len());
        let never: Vec<(&Constraint, f64)> = self
            .problem
            .constraints
            .iter()
            .map(|c| {
                (
                    c,
                    valid
                        .iter()
                        .map(|(_, ix)| c.violation(ix.get(c.index).unwrap_or(f64::NAN)))
                        .fold(f64::INFINITY, f64::min),
                )
            })
            .filter(|(_, v)| *v > 0.0)
            .collect();
        if let Some((c, _)) = never.iter().min_by(|a, b| a.1.total_cmp(&b.1)) {
            let best = valid.iter().map(|(_, ix)| ix.get(c.index).unwrap_or(f64::NAN)).filter(|v| !v.is_nan()).fold(
                if c.at_least { f64::NEG_INFINITY } else { f64::INFINITY },
                |a, v| {
                    if c.at_least { a.max(v) } else { a.min(v) }
                },
            );
            msg.push_str(&format!("; the least-violated constraint is {c} (best value {best})"));
        }
        let mut by: Vec<(f64, &DesignResult, &Indices)> =
            valid.iter().map(|(r, ix)| (self.problem.evaluation(r).violation, *r, *ix)).collect();
        by.sort_by(|a, b| a.0.total_cmp(&b.0));
        let names = self.problem.space.names();
        msg.push_str("; the closest designs:");
        for (_, r, ix) in by.iter().take(3) {
            let keys: Vec<String> = names.iter().zip(&r.x).map(|(k, v)| format!("{k}={v:.6}")).collect();
            let cons: Vec<String> = self
                .problem
                .constraints
                .iter()
                .map(|c| format!("{} = {:.6}", c.index, ix.get(c.index).unwrap_or(f64::NAN)))
                .collect();
            msg.push_str(&format!("\n  {}: {}", keys.join(", "), cons.join(", ")));
        }
        msg
    }
}
