//! `tlpm design evaluate` and `tlpm design optimize`: the design indices of a task for a list
//! of designs, and the multi-objective search for the best ones ([`tlpm_design`];
//! `docs/design.md`). In process, every core: a design study evaluates thousands of
//! geometries, and a `tlpm-server` serves one.

use crate::csvio::push_f64;
use crate::error::CliError;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use tlpm_core::Geometry;
use tlpm_design::indices::index_names;
use tlpm_design::keys::{apply, check_keys};
use tlpm_design::nsga2::Settings;
use tlpm_design::optimize::{Constraint, DesignResult, Objective, Problem, Run, index_named};
use tlpm_design::{Space, Task};

/// The `tlpm design` commands.
#[derive(clap::Subcommand, Debug)]
pub enum DesignCommand {
    /// The design indices of a task (docs/design.md) for every design of a CSV whose header
    /// names scalar geometry keys (the `sweep` keys); the rest come from --geometry. Writes
    /// the input's columns, a column per index and a `status` (`ok`, or `invalid: …` naming
    /// the key of an impossible design), one row per design in input order.
    Evaluate {
        /// The task file (TOML: kappa_max, the positions and orientations tables; docs/design.md).
        #[arg(long, value_name = "TASK.toml")]
        task: PathBuf,
        /// The designs (CSV; a header of scalar geometry keys, a row per design).
        #[arg(long, value_name = "DESIGNS.csv")]
        input: PathBuf,
        /// The base geometry of every key the CSV does not name (default: the embedded one).
        #[arg(long, value_name = "FILE")]
        geometry: Option<PathBuf>,
        /// Write here instead of standard output.
        #[arg(long, value_name = "FILE")]
        output: Option<PathBuf>,
    },
    /// Searches a design space for the designs best at the objectives under the constraints
    /// (NSGA-II with constraint domination). Writes DIR/front.csv (the feasible Pareto
    /// designs), DIR/history.csv (per generation: hypervolume, feasible count, best of each
    /// objective), DIR/front.png and DIR/best.toml (the knee of the front's designs that beat
    /// the base design in every objective, or of the whole front when none does; the best
    /// design of a single objective: a complete geometry file). The same seed gives the same
    /// files.
    Optimize {
        /// The space file (TOML: an optional base `geometry = "base.toml"`, and a `vary` table of `KEY = [low, high]`).
        #[arg(long, value_name = "SPACE.toml")]
        space: PathBuf,
        /// The task file.
        #[arg(long, value_name = "TASK.toml")]
        task: PathBuf,
        /// An index to minimise (repeatable).
        #[arg(long, value_name = "INDEX")]
        minimize: Vec<String>,
        /// An index to maximise (repeatable).
        #[arg(long, value_name = "INDEX")]
        maximize: Vec<String>,
        /// A constraint `INDEX>=VALUE` or `INDEX<=VALUE` (repeatable).
        #[arg(long, value_name = "INDEX>=VALUE")]
        constraint: Vec<String>,
        /// Designs per generation.
        #[arg(long, default_value_t = 64)]
        population: usize,
        /// Generations after the first.
        #[arg(long, default_value_t = 50)]
        generations: usize,
        /// The search's seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// The folder to write (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// The base geometry, instead of the space file's.
        #[arg(long, value_name = "FILE")]
        geometry: Option<PathBuf>,
    },
}

/// Runs a `tlpm design` command.
pub fn run(cmd: &DesignCommand) -> Result<(), CliError> {
    match cmd {
        DesignCommand::Evaluate { task, input, geometry, output } => {
            evaluate(task, input, geometry.as_deref(), output.as_deref())
        }
        DesignCommand::Optimize {
            space,
            task,
            minimize,
            maximize,
            constraint,
            population,
            generations,
            seed,
            out,
            geometry,
        } => optimize(OptimizeArgs {
            space,
            task,
            minimize,
            maximize,
            constraint,
            population: *population,
            generations: *generations,
            seed: *seed,
            out,
            geometry: geometry.as_deref(),
        }),
    }
}

fn input_err(e: impl std::fmt::Display) -> CliError {
    CliError::Input(e.to_string())
}

/// A CSV field: quoted when it holds a comma, a quote or a line break.
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
}

fn create(path: &Path) -> Result<std::fs::File, CliError> {
    std::fs::File::create(path).map_err(|e| CliError::Input(format!("cannot write {}: {e}", path.display())))
}

fn progress_bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(
        Some(len),
        if std::io::stderr().is_terminal() { ProgressDrawTarget::stderr() } else { ProgressDrawTarget::hidden() },
    );
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{spinner}} {what} {{pos}}/{{len}} [{{bar:40}}] {{elapsed_precise}} (eta {{eta}}) {{msg}}"
        ))
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar
}

/// One input row: its fields as given, and its values or why they cannot be read.
type DesignRow = (Vec<String>, Result<Vec<f64>, String>);

/// `tlpm design evaluate`.
fn evaluate(task: &Path, input: &Path, geometry: Option<&Path>, output: Option<&Path>) -> Result<(), CliError> {
    let base = crate::backend::load_geometry(geometry)?;
    let task = Task::from_file(task).map_err(input_err)?;
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .flexible(true)
        .from_path(input)
        .map_err(|e| CliError::Input(format!("cannot read {}: {e}", input.display())))?;
    let header: Vec<String> = rdr
        .headers()
        .map_err(|e| CliError::Input(format!("{}: cannot read the header: {e}", input.display())))?
        .iter()
        .map(String::from)
        .collect();
    if header.is_empty() || header.iter().all(String::is_empty) {
        return Err(CliError::Input(format!("{}: the header names no key", input.display())));
    }
    let keys = check_keys(&header).map_err(|m| CliError::Input(format!("{}: {m}", input.display())))?;
    // Each row: its fields as given, and its values or why it cannot be read.
    let mut rows: Vec<DesignRow> = vec![];
    for (k, rec) in rdr.records().enumerate() {
        let line = k + 2;
        match rec {
            Err(e) => rows.push((vec![String::new(); header.len()], Err(format!("line {line} cannot be read: {e}")))),
            Ok(r) => {
                let text: Vec<String> = (0..header.len()).map(|c| r.get(c).unwrap_or("").to_string()).collect();
                let vals = text
                    .iter()
                    .zip(&header)
                    .map(|(t, h)| match crate::csvio::parse_f64(t) {
                        Some(x) if x.is_finite() => Ok(x),
                        Some(x) => Err(format!("`{h}` is {x}, not a finite number")),
                        None if t.is_empty() => Err(format!("`{h}` is empty")),
                        None => Err(format!("`{h}`: `{t}` is not a number")),
                    })
                    .collect::<Result<Vec<f64>, String>>();
                rows.push((text, vals));
            }
        }
    }
    let names = index_names(&task);
    let bar = progress_bar(rows.len() as u64, "designs");
    let t0 = std::time::Instant::now();
    let results: Vec<Result<tlpm_design::Indices, String>> = rows
        .par_iter()
        .map(|(_, vals)| {
            let r = match vals {
                Err(e) => Err(e.clone()),
                Ok(v) => {
                    apply(base.params(), &keys, v).map(|g| tlpm_design::evaluate(&g, &task)).map_err(|e| e.to_string())
                }
            };
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    let mut out: Box<dyn Write> = match output {
        Some(p) => Box::new(std::io::BufWriter::new(create(p)?)),
        None => Box::new(std::io::BufWriter::new(std::io::stdout().lock())),
    };
    let mut head: Vec<String> = header.clone();
    head.extend(names.iter().map(|n| n.to_string()));
    head.push("status".into());
    writeln!(out, "{}", head.join(","))?;
    for ((text, _), r) in rows.iter().zip(&results) {
        let mut line: Vec<String> = text.iter().map(|t| field(t)).collect();
        for n in &names {
            let mut s = String::new();
            push_f64(&mut s, r.as_ref().ok().and_then(|ix| ix.get(n)).unwrap_or(f64::NAN));
            line.push(s);
        }
        line.push(match r {
            Ok(_) => "ok".into(),
            Err(e) => field(&format!("invalid: {e}")),
        });
        writeln!(out, "{}", line.join(","))?;
    }
    out.flush()?;
    if output.is_some() {
        let bad = results.iter().filter(|r| r.is_err()).count();
        println!(
            "evaluated {} designs on {} task poses in {secs:.3} s ({:.0} designs/s on {} threads); {bad} invalid",
            rows.len(),
            task.poses.len(),
            rows.len() as f64 / secs.max(1e-9),
            rayon::current_num_threads()
        );
    }
    Ok(())
}

struct OptimizeArgs<'a> {
    space: &'a Path,
    task: &'a Path,
    minimize: &'a [String],
    maximize: &'a [String],
    constraint: &'a [String],
    population: usize,
    generations: usize,
    seed: u64,
    out: &'a Path,
    geometry: Option<&'a Path>,
}

/// The problem of `tlpm design optimize`'s arguments (shared with the Python package's
/// `tlpm.design.optimize`, through the same checks).
pub fn problem(
    space: &Path,
    task: &Path,
    minimize: &[String],
    maximize: &[String],
    constraints: &[String],
    geometry: Option<&Path>,
) -> Result<Problem, CliError> {
    let base = geometry.map(|p| crate::backend::load_geometry(Some(p))).transpose()?;
    let space = Space::from_file(space, base).map_err(input_err)?;
    let task = Task::from_file(task).map_err(input_err)?;
    problem_of(space, task, minimize, maximize, constraints)
}

/// The problem of a space, a task and the objective and constraint arguments (index names,
/// `INDEX>=VALUE`), checked as the command checks them.
pub fn problem_of(
    space: Space,
    task: Task,
    minimize: &[String],
    maximize: &[String],
    constraints: &[String],
) -> Result<Problem, CliError> {
    let avail = index_names(&task);
    let mut objectives = vec![];
    for (list, maximize) in [(minimize, false), (maximize, true)] {
        for name in list {
            let index = index_named(name, &avail).map_err(|m| CliError::Input(format!("objective: {m}")))?;
            objectives.push(Objective { index, maximize });
        }
    }
    let constraints = constraints
        .iter()
        .map(|c| Constraint::parse(c, &avail))
        .collect::<Result<Vec<_>, _>>()
        .map_err(CliError::Input)?;
    Problem::new(space, task, objectives, constraints).map_err(CliError::Input)
}

/// Evaluates a generation's designs on every core (in order).
pub fn evaluate_all(p: &Problem, xs: &[Vec<f64>]) -> Vec<DesignResult> {
    xs.par_iter().map(|x| p.evaluate(x)).collect()
}

/// `tlpm design optimize`.
fn optimize(a: OptimizeArgs<'_>) -> Result<(), CliError> {
    if !(4..=100_000).contains(&a.population) {
        return Err(CliError::Input(format!("--population must be within 4..=100000, found {}", a.population)));
    }
    if a.generations > 100_000 {
        return Err(CliError::Input(format!("--generations must be at most 100000, found {}", a.generations)));
    }
    let problem = problem(a.space, a.task, a.minimize, a.maximize, a.constraint, a.geometry)?;
    std::fs::create_dir_all(a.out).map_err(|e| CliError::Input(format!("cannot create {}: {e}", a.out.display())))?;
    let settings =
        Settings { population: a.population, generations: a.generations, seed: a.seed, ..Settings::default() };
    let mut run = Run::new(problem, settings);
    let bar = progress_bar(a.generations as u64 + 1, "generations");
    let t0 = std::time::Instant::now();
    run.run_with(&mut evaluate_all, &mut |g| {
        bar.set_message(format!("hypervolume {:.4e}, {} feasible", g.hypervolume, g.feasible));
        bar.inc(1);
    });
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    let written = write_run(&run, a.out)?;
    let (knee, g, front, base) = (&written.knee, &written.geometry, &written.front, &written.base);
    let p = &run.problem;
    println!(
        "optimize: {} generations × {} designs = {} evaluated in {secs:.2} s ({:.0} designs/s on {} threads); {} on the front",
        a.generations + 1,
        run.settings().population,
        run.archive.len(),
        run.archive.len() as f64 / secs.max(1e-9),
        rayon::current_num_threads(),
        front.len()
    );
    let names = p.space.names();
    let show = |x: &[f64]| names.iter().zip(x).map(|(k, v)| format!("{k}={v:.4}")).collect::<Vec<_>>().join(", ");
    println!("best.toml: {}", show(&knee.x));
    println!("base design: {}", show(&base.x));
    for o in &p.objectives {
        let get = |r: &DesignResult| r.outcome.as_ref().ok().and_then(|ix| ix.get(o.index)).unwrap_or(f64::NAN);
        println!(
            "  {} {}: {:.6} (base design {:.6})",
            if o.maximize { "maximize" } else { "minimize" },
            o.index,
            get(knee),
            get(base)
        );
    }
    println!(
        "wrote {}/front.csv, history.csv, front.png, best.toml (fingerprint {:016x})",
        a.out.display(),
        g.fingerprint()
    );
    Ok(())
}

/// What [`write_run`] wrote: the knee, its geometry (best.toml), the front and the base
/// design's evaluation.
pub struct Written {
    /// The knee of the front.
    pub knee: DesignResult,
    /// Its complete geometry.
    pub geometry: Geometry,
    /// The front.
    pub front: Vec<DesignResult>,
    /// The base design (the space's base geometry's values of the varied keys), evaluated.
    pub base: DesignResult,
}

/// Writes a finished run's files into `dir` (created if missing): history.csv, and with a
/// feasible design front.csv, best.toml and front.png; without one, exit 1 with the run's
/// infeasibility report (docs/design.md). The command and the Python package's
/// `tlpm.design.optimize(out=…)` both write through it.
pub fn write_run(run: &Run, dir: &Path) -> Result<Written, CliError> {
    std::fs::create_dir_all(dir).map_err(|e| CliError::Input(format!("cannot create {}: {e}", dir.display())))?;
    write_history(&dir.join("history.csv"), run)?;
    let p = &run.problem;
    let base = p.evaluate(&p.base_values());
    let Some(knee) = run.best(&base) else {
        return Err(CliError::Input(run.infeasibility()));
    };
    let front = run.front();
    write_front(&dir.join("front.csv"), run, &front)?;
    let geometry = apply(p.space.base.params(), &p.space.keys, &knee.x).map_err(input_err)?;
    write_best(&dir.join("best.toml"), run, &knee, &geometry)?;
    let title = format!("design front: {} designs of {} evaluated", front.len(), run.archive.len());
    crate::plot::front_png(&dir.join("front.png"), run, &front, &base, &knee, &title)
        .map_err(|e| CliError::Input(format!("cannot draw {}: {e}", dir.join("front.png").display())))?;
    Ok(Written { knee, geometry, front, base })
}

fn write_history(path: &Path, run: &Run) -> Result<(), CliError> {
    let mut w = std::io::BufWriter::new(create(path)?);
    let mut head = vec!["generation".to_string(), "evaluations".into(), "feasible".into(), "hypervolume".into()];
    head.extend(run.problem.objectives.iter().map(|o| format!("best_{}", o.index)));
    writeln!(w, "{}", head.join(","))?;
    for g in &run.history {
        let mut line = format!("{},{},{},", g.generation, g.evaluations, g.feasible);
        push_f64(&mut line, g.hypervolume);
        for b in &g.best {
            line.push(',');
            push_f64(&mut line, *b);
        }
        writeln!(w, "{line}")?;
    }
    Ok(w.flush()?)
}

fn write_front(path: &Path, run: &Run, front: &[DesignResult]) -> Result<(), CliError> {
    let p = &run.problem;
    let names = index_names(&p.task);
    let mut w = std::io::BufWriter::new(create(path)?);
    let mut head: Vec<String> = p.space.names().iter().map(|s| s.to_string()).collect();
    head.extend(names.iter().map(|s| s.to_string()));
    writeln!(w, "{}", head.join(","))?;
    // Sorted by the first objective, best first.
    let key = |r: &DesignResult| p.evaluation(r).objectives[0];
    let mut sorted: Vec<&DesignResult> = front.iter().collect();
    sorted.sort_by(|a, b| key(a).total_cmp(&key(b)));
    for r in sorted {
        let mut line = String::new();
        for (k, x) in r.x.iter().enumerate() {
            if k > 0 {
                line.push(',');
            }
            push_f64(&mut line, *x);
        }
        for n in &names {
            line.push(',');
            push_f64(&mut line, r.outcome.as_ref().ok().and_then(|ix| ix.get(n)).unwrap_or(f64::NAN));
        }
        writeln!(w, "{line}")?;
    }
    Ok(w.flush()?)
}

fn write_best(path: &Path, run: &Run, knee: &DesignResult, g: &Geometry) -> Result<(), CliError> {
    let p = &run.problem;
    let objs: Vec<String> = p
        .objectives
        .iter()
        .map(|o| {
            let v = knee.outcome.as_ref().ok().and_then(|ix| ix.get(o.index)).unwrap_or(f64::NAN);
            format!("{} {} = {v}", if o.maximize { "max" } else { "min" }, o.index)
        })
        .collect();
    let text = format!(
        "# tlpm design optimize: the design to build ({}; seed {}, {} × {} designs)\n{}",
        objs.join(", "),
        run.settings().seed,
        run.settings().generations + 1,
        run.settings().population,
        g.to_toml()
    );
    std::fs::write(path, text).map_err(|e| CliError::Input(format!("cannot write {}: {e}", path.display())))
}
