//! The search and the indices against known answers: NSGA-II on ZDT1 and ZDT2 (hypervolume of
//! the true front) and on BNH (a constrained problem with a known front); the indices against
//! brute force (the workspace command's usable criterion, pose by pose); the optimiser on one
//! key against a 200-point grid of that key.

use tlpm_core::Geometry;
use tlpm_design::nsga2::{Evaluation, Nsga2, Settings, hypervolume};
use tlpm_design::optimize::{Constraint, Objective, Problem, Run};
use tlpm_design::{Space, Task, evaluate};

fn run_to_end(lower: Vec<f64>, upper: Vec<f64>, s: Settings, f: impl Fn(&[f64]) -> Evaluation) -> Nsga2 {
    let mut search = Nsga2::new(lower, upper, s);
    while !search.done() {
        let xs = search.ask();
        search.tell(xs.iter().map(|x| f(x)).collect());
    }
    search
}

fn zdt(x: &[f64], second: bool) -> Evaluation {
    let g = 1.0 + 9.0 * x[1..].iter().sum::<f64>() / (x.len() - 1) as f64;
    let f1 = x[0];
    let r = f1 / g;
    let h = if second { 1.0 - r * r } else { 1.0 - r.sqrt() };
    Evaluation { objectives: vec![f1, g * h], violation: 0.0 }
}

/// The hypervolume of a front given as a dense sample of `f2(f1)`, f1 in [0, 1].
fn true_hv(f2: impl Fn(f64) -> f64, reference: [f64; 2]) -> f64 {
    let pts: Vec<Vec<f64>> = (0..=20_000).map(|k| k as f64 / 20_000.0).map(|a| vec![a, f2(a)]).collect();
    hypervolume(&pts, &reference)
}

#[test]
fn zdt1_and_zdt2_reach_99_percent_of_the_true_hypervolume() {
    let r = [1.1, 1.1];
    for (second, name) in [(false, "ZDT1"), (true, "ZDT2")] {
        let s = Settings { population: 100, generations: 250, seed: 7, ..Settings::default() };
        let search = run_to_end(vec![0.0; 30], vec![1.0; 30], s, |x| zdt(x, second));
        let front: Vec<Vec<f64>> = search.front().iter().map(|i| i.eval.objectives.clone()).collect();
        let got = hypervolume(&front, &r);
        let want = true_hv(|a| if second { 1.0 - a * a } else { 1.0 - a.sqrt() }, r);
        let ratio = got / want;
        eprintln!("{name}: hypervolume {got:.5} of {want:.5} ({ratio:.4})");
        assert!(ratio >= 0.99, "{name}: {ratio}");
    }
}

/// BNH (Binh and Korn): two objectives, two constraints; its Pareto set is x1 = x2 ∈ [0, 3]
/// then x2 = 3, x1 ∈ [3, 5].
#[test]
fn bnh_front_is_feasible_and_covers_the_known_front() {
    let bnh = |x: &[f64]| {
        let (a, b) = (x[0], x[1]);
        let g1 = ((a - 5.0).powi(2) + b * b - 25.0).max(0.0);
        let g2 = (7.7 - ((a - 8.0).powi(2) + (b + 3.0).powi(2))).max(0.0);
        Evaluation {
            objectives: vec![4.0 * a * a + 4.0 * b * b, (a - 5.0).powi(2) + (b - 5.0).powi(2)],
            violation: g1 + g2,
        }
    };
    let s = Settings { population: 100, generations: 150, seed: 3, ..Settings::default() };
    let search = run_to_end(vec![0.0, 0.0], vec![5.0, 3.0], s, bnh);
    let front = search.front();
    assert!(front.len() >= 50);
    assert!(front.iter().all(|i| i.eval.feasible()));
    let known: Vec<Vec<f64>> = (0..=3000)
        .map(|k| k as f64 / 3000.0 * 5.0)
        .map(|t| if t <= 3.0 { [t, t] } else { [t, 3.0] })
        .map(|x| bnh(&x).objectives)
        .collect();
    let r = [140.0, 50.0];
    let got = hypervolume(&front.iter().map(|i| i.eval.objectives.clone()).collect::<Vec<_>>(), &r);
    let want = hypervolume(&known, &r);
    assert!(got / want >= 0.99, "BNH hypervolume {got} of {want}");
}

fn task(text: &str) -> Task {
    Task::from_toml_str(text, std::path::Path::new(".")).unwrap()
}

/// The coverage index is the workspace command's usable criterion pose by pose: on a task
/// whose positions are the workspace grid's cell centres and whose orientations are its set,
/// a position is usable in the workspace exactly when every one of its task poses is.
#[test]
fn coverage_agrees_with_the_workspace_cells() {
    let g = Geometry::default();
    let params = tlpm_core::workspace::WorkspaceParams {
        resolution: 12,
        orientations: tlpm_core::workspace::tilt_set(8f64.to_radians(), 4),
        kappa_max: 60.0,
        keep_cells: true,
    };
    let rep = tlpm_core::workspace::sample(&g, &params);
    let cells = rep.cells.as_ref().unwrap();
    let grid = rep.grid;
    let half: Vec<f64> = (0..3).map(|k| grid.step()[k] / 2.0).collect();
    let b = grid.bounds;
    let text = format!(
        "kappa_max = 60\n[positions]\nbox = {{ min = [{}, {}, {}], max = [{}, {}, {}], resolution = 12 }}\n[orientations]\ntilt_deg = 8\ntilt_dirs = 4\n",
        b[0][0] + half[0],
        b[1][0] + half[1],
        b[2][0] + half[2],
        b[0][1] - half[0],
        b[1][1] - half[1],
        b[2][1] - half[2]
    );
    let t = task(&text);
    assert_eq!(t.poses.len(), grid.len() * 5);
    // Each position alone, all five orientations: usable in the workspace ⇔ coverage 1.
    let mut agree = 0;
    for (k, chunk) in t.poses.chunks(5).enumerate() {
        let one = Task { poses: chunk.to_vec(), ..t.clone() };
        let ix = evaluate(&g, &one);
        let (ix_x, rest) = (k % 12, k / 12);
        let (iy, iz) = (rest % 12, rest / 12);
        let usable = cells.class[grid.index(ix_x, iy, iz)] & tlpm_core::workspace::class::USABLE != 0;
        assert_eq!(ix.get("task_coverage").unwrap() == 1.0, usable, "cell {ix_x} {iy} {iz}: {ix:?}");
        agree += usable as usize;
    }
    assert!(agree > 20, "some cells are usable");
    // Reach is the IK's status, pose by pose.
    let ix = evaluate(&g, &t);
    let reached = t
        .poses
        .iter()
        .filter(|p| {
            let s = g.ik_array(p).status;
            let bad = tlpm_core::Status(
                tlpm_core::Status::INVALID_INPUT.0
                    | tlpm_core::Status::OUT_OF_STROKE.0
                    | tlpm_core::Status::ANGLE_OUT_OF_RANGE.0
                    | tlpm_core::Status::UNREACHABLE.0,
            );
            !s.intersects(bad) && p[2] > -g.params().h[0]
        })
        .count();
    assert_eq!(ix.get("task_reach").unwrap(), reached as f64 / t.poses.len() as f64);
}

/// The stroke the task needs ignores the stroke limits: the same for a robot whose limits are
/// too short, and the greatest and least IK readings over the task.
#[test]
fn the_needed_stroke_ignores_the_limits() {
    let t = task(
        "[positions]\nbox = { min = [-80, -80, 0], max = [80, 80, 220], resolution = 4 }\n[orientations]\ntilt_deg = 5\ntilt_dirs = 3",
    );
    let g = Geometry::default();
    let short = Geometry::from_toml_str("l_min = -10\nl_max = 10").unwrap();
    let (a, b) = (evaluate(&g, &t), evaluate(&short, &t));
    for k in ["task_l_min", "task_l_max", "stroke"] {
        assert_eq!(a.get(k), b.get(k), "{k}");
    }
    assert!(b.get("task_reach").unwrap() < a.get("task_reach").unwrap());
    let ls: Vec<f64> = t.poses.iter().flat_map(|p| g.ik_array(p).inputs.l).collect();
    let lo = ls.iter().cloned().fold(f64::INFINITY, f64::min);
    assert_eq!(a.get("task_l_min").unwrap(), lo);
    assert!((a.get("footprint_mm").unwrap() - 300.0).abs() < 1e-9);
}

/// The optimiser on one key finds the best of a 200-point grid of that key within 0.5 %.
#[test]
fn one_key_search_matches_a_200_point_grid() {
    let t = task(
        "kappa_max = 100\n[positions]\nbox = { min = [-100, -100, 50], max = [100, 100, 250], resolution = 4 }\n\
         [orientations]\ntilt_deg = 10\ntilt_dirs = 4",
    );
    let space = Space::from_toml_str("[vary]\nalpha2_deg = [60, 120]", std::path::Path::new("."), None).unwrap();
    let objective = "worst_kappa_task";
    let problem = Problem::new(
        space.clone(),
        t.clone(),
        vec![Objective { index: objective, maximize: false }],
        vec![Constraint { index: "task_reach", at_least: true, bound: 0.5 }],
    )
    .unwrap();
    let grid: Vec<(f64, f64)> = (0..200)
        .map(|k| 60.0 + 60.0 * k as f64 / 199.0)
        .filter_map(|a| {
            let r = problem.evaluate(&[a]);
            let e = problem.evaluation(&r);
            e.feasible().then(|| (a, e.objectives[0]))
        })
        .collect();
    let best_grid = grid.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let mut run = Run::new(problem, Settings { population: 20, generations: 30, seed: 2, ..Settings::default() });
    run.run_with(&mut |p, xs| xs.iter().map(|x| p.evaluate(x)).collect(), &mut |_| ());
    let knee = run.knee().unwrap();
    let found = knee.outcome.as_ref().unwrap().get(objective).unwrap();
    eprintln!("grid best {best_grid}, search {found} at alpha2_deg = {}", knee.x[0]);
    assert!(found <= best_grid * 1.005, "search {found} vs grid {best_grid}");
}
