//! `tlpm design evaluate` and `tlpm design optimize` through the real binary: the output
//! contract, invalid designs flagged and the rest answered, the files of a search, the same
//! files whatever the number of threads, best.toml loaded by the other commands, and bad input.

mod common;
use common::*;
use std::path::Path;
use std::process::Command;

const TASK: &str = "kappa_max = 100\n[positions]\nbox = { min = [-100, -100, 50], max = [100, 100, 250], resolution = 4 }\n\
                    [orientations]\ntilt_deg = 10\ntilt_dirs = 4\n";

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

fn rows(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut rdr = csv::ReaderBuilder::new().from_reader(text.as_bytes());
    let head = rdr.headers().unwrap().iter().map(String::from).collect();
    let body = rdr.records().map(|r| r.unwrap().iter().map(String::from).collect()).collect();
    (head, body)
}

#[test]
fn evaluate_answers_every_design_in_order_and_flags_the_impossible() {
    let dir = tempdir("design-evaluate");
    let task = write(&dir, "task.toml", TASK);
    let designs =
        write(&dir, "designs.csv", "L,h,alpha2_deg\n300,590,90\n250,520,95\n-5,590,90\n300,x,90\n280,560,100\n");
    let (code, out, err) = tlpm(&["design", "evaluate", "--task", &task, "--input", &designs], "");
    assert_eq!(code, Some(0), "{err}");
    let (head, body) = rows(&out);
    let want_head: Vec<&str> = ["L", "h", "alpha2_deg"]
        .into_iter()
        .chain(tlpm_design::INDEX_NAMES[..10].iter().copied())
        .chain(["status"])
        .collect();
    assert_eq!(head, want_head);
    assert_eq!(body.len(), 5);
    assert_eq!(body[0][..3], ["300", "590", "90"]);
    assert_eq!(body[0].last().unwrap(), "ok");
    assert!(
        body[2].last().unwrap().starts_with("invalid: ") && body[2].last().unwrap().contains("`L`"),
        "{:?}",
        body[2]
    );
    assert!(body[3].last().unwrap().contains("`h`"), "{:?}", body[3]);
    assert_eq!(body[4].last().unwrap(), "ok");
    // The default design's row equals the library's indices of the embedded geometry.
    let t = tlpm_design::Task::from_toml_str(TASK, Path::new(".")).unwrap();
    let ix = tlpm_design::evaluate(&tlpm_core::Geometry::default(), &t);
    for (k, name) in tlpm_design::INDEX_NAMES[..10].iter().enumerate() {
        let got: f64 = body[0][3 + k].parse().unwrap();
        let want = ix.get(name).unwrap();
        assert!(got == want || (got.is_nan() && want.is_nan()), "{name}: {got} vs {want}");
    }
    // Volumes and the tolerance index on request.
    let task2 =
        write(&dir, "task2.toml", &format!("{TASK}[volumes]\nresolution = 10\n[tolerance]\nmm = 0.02\ndeg = 0.01\n"));
    let (code, out, err) = tlpm(&["design", "evaluate", "--task", &task2, "--input", &designs], "");
    assert_eq!(code, Some(0), "{err}");
    let (head, body) = rows(&out);
    assert!(head.iter().any(|h| h == "usable_volume_m3") && head.iter().any(|h| h == "tolerance_mm_task"));
    let tol: f64 = body[0][head.iter().position(|h| h == "tolerance_mm_task").unwrap()].parse().unwrap();
    assert!(tol > 0.0 && tol < 10.0, "{tol}");
}

#[test]
fn evaluate_refuses_bad_input_with_the_reason() {
    let dir = tempdir("design-evaluate-bad");
    let task = write(&dir, "task.toml", TASK);
    let designs = write(&dir, "d.csv", "L\n300\n");
    for (args, want) in [
        (vec!["--input".to_string(), write(&dir, "q.csv", "Q\n1\n")], "not a geometry key"),
        (vec!["--input".to_string(), write(&dir, "e.csv", "eta1_deg\n1\n")], "not a scalar design key"),
        (vec!["--input".to_string(), write(&dir, "t.csv", "L,L\n1,2\n")], "twice"),
        (vec!["--input".to_string(), dir.join("none.csv").to_string_lossy().into_owned()], "cannot read"),
    ] {
        let mut a = vec!["design", "evaluate", "--task", &task];
        a.extend(args.iter().map(String::as_str));
        let (code, _, err) = tlpm(&a, "");
        assert_eq!(code, Some(1), "{a:?}");
        assert!(err.contains(want), "{a:?}: {err}");
    }
    for (text, key) in [
        ("kappa_max = 100\n", "positions"),
        ("[positions]\nbox = { min = [0, 0, 0], max = [1, 1], resolution = 2 }", "positions.box.max"),
    ] {
        let t = write(&dir, "bad-task.toml", text);
        let (code, _, err) = tlpm(&["design", "evaluate", "--task", &t, "--input", &designs], "");
        assert_eq!(code, Some(1));
        assert!(err.contains(key), "{err}");
    }
}

fn optimize(dir: &Path, out: &str, threads: &str, extra: &[&str]) -> std::process::Output {
    let task = write(dir, "task.toml", TASK);
    let space = write(dir, "space.toml", "[vary]\nL = [220, 380]\nh = [480, 650]\nalpha2_deg = [70, 110]\n");
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_tlpm"));
    cmd.args([
        "design",
        "optimize",
        "--space",
        &space,
        "--task",
        &task,
        "--population",
        "16",
        "--generations",
        "6",
        "--seed",
        "5",
    ])
    .args(["--out", &dir.join(out).to_string_lossy()])
    .args(extra)
    .env("RAYON_NUM_THREADS", threads);
    run(cmd, "")
}

#[test]
fn optimize_writes_its_files_the_same_on_any_number_of_threads() {
    let dir = tempdir("design-optimize");
    let objectives = ["--minimize", "stroke", "--maximize", "gci_task", "--constraint", "task_coverage>=0.5"];
    let one = optimize(&dir, "one", "1", &objectives);
    assert!(one.status.success(), "{}", String::from_utf8_lossy(&one.stderr));
    let two = optimize(&dir, "two", "2", &objectives);
    assert!(two.status.success());
    for f in ["front.csv", "history.csv", "best.toml"] {
        let (a, b) = (std::fs::read(dir.join("one").join(f)).unwrap(), std::fs::read(dir.join("two").join(f)).unwrap());
        assert_eq!(a, b, "{f} differs between 1 and 2 threads");
    }
    let png = std::fs::read(dir.join("one/front.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let (head, body) = rows(&std::fs::read_to_string(dir.join("one/front.csv")).unwrap());
    assert_eq!(head[..3], ["L", "h", "alpha2_deg"]);
    assert!(head.iter().any(|h| h == "stroke") && head.iter().any(|h| h == "gci_task"));
    assert!(!body.is_empty());
    let cov = head.iter().position(|h| h == "task_coverage").unwrap();
    assert!(body.iter().all(|r| r[cov].parse::<f64>().unwrap() >= 0.5), "every front design is feasible");
    let (hh, hist) = rows(&std::fs::read_to_string(dir.join("one/history.csv")).unwrap());
    assert_eq!(hh, ["generation", "evaluations", "feasible", "hypervolume", "best_stroke", "best_gci_task"]);
    assert_eq!(hist.len(), 7);
    let hv: Vec<f64> = hist.iter().map(|r| r[3].parse().unwrap()).collect();
    assert!(hv.windows(2).all(|w| w[1] >= w[0]), "the archive's hypervolume never falls: {hv:?}");
    // best.toml is a complete geometry file the other commands load.
    let best = dir.join("one/best.toml").to_string_lossy().into_owned();
    let (code, out, err) = tlpm(&["ik", "--local", "--geometry", &best], "x,y,z,qw,qx,qy,qz\n0,0,100,1,0,0,0\n");
    assert_eq!(code, Some(0), "{err}");
    assert!(out.lines().nth(1).unwrap().ends_with(",ok"), "{out}");
}

#[test]
fn optimize_refuses_bad_input_and_explains_an_infeasible_space() {
    let dir = tempdir("design-optimize-bad");
    for (extra, want) in [
        (vec!["--minimize", "speed"], "not an index"),
        (vec![], "at least one objective"),
        (vec!["--minimize", "stroke", "--constraint", "reach>=1"], "not an index"),
        (vec!["--minimize", "stroke", "--constraint", "stroke=3"], "INDEX>=VALUE"),
        (vec!["--minimize", "usable_volume_m3"], "[volumes]"),
        (vec!["--minimize", "stroke", "--minimize", "stroke"], "twice"),
    ] {
        let out = optimize(&dir, "bad", "1", &extra);
        assert_eq!(out.status.code(), Some(1), "{extra:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{extra:?}: {err}");
    }
    let task = write(&dir, "task.toml", TASK);
    for (text, want) in [
        ("[vary]\nL = [400, 200]\n", "reversed"),
        ("[vary]\neta1_deg = [0, 10]\n", "not a scalar design key"),
        ("[vary]\nQ = [0, 10]\n", "not a geometry key"),
        ("[vary]\n", "varies no key"),
        ("[vary]\nL = [200, nan]\n", "not finite"),
    ] {
        let space = write(&dir, "space.toml", text);
        let (code, _, err) = tlpm(
            &[
                "design",
                "optimize",
                "--space",
                &space,
                "--task",
                &task,
                "--minimize",
                "stroke",
                "--out",
                &dir.join("o").to_string_lossy(),
            ],
            "",
        );
        assert_eq!(code, Some(1), "{text}");
        assert!(err.contains(want), "{text}: {err}");
    }
    // No feasible design: exit 1 naming the least-violated constraint and the closest designs.
    let out = optimize(
        &dir,
        "infeasible",
        "2",
        &["--minimize", "stroke", "--constraint", "task_coverage>=1.5", "--constraint", "gci_task>=0.2"],
    );
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no feasible design") && err.contains("least-violated constraint is task_coverage>=1.5"),
        "{err}"
    );
    assert!(err.contains("closest designs") && err.contains("L="), "{err}");
}
