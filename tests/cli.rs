//! Process tests of the `tlpm` binary: the contract's CSV in and out, flagged bad rows,
//! exit codes, and the reference vectors through `tlpm verify`.

use std::process::{Command, Output};

mod common;
use common::{run, vectors_dir};

fn tlpm() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tlpm"))
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}

#[test]
fn ik_flags_bad_rows_and_answers_the_rest() {
    let input = "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\nnan,0,0,1,0,0,0\n0,0,0,2,0,0,0\n0,0,600,1,0,0,0\n0,0,inf,1,0,0,0\n";
    let mut cmd = tlpm();
    cmd.args(["ik", "--local"]);
    let o = run(cmd, input);
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let out = stdout(&o);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines[0], "l1,l2,l3,phi1,phi2,phi3,status");
    assert_eq!(lines.len(), 6);
    assert!(lines[1].ends_with(",ok") && lines[1].starts_with("0.0,0.0,0.0,"), "{}", lines[1]);
    assert_eq!(lines[2], "nan,nan,nan,nan,nan,nan,invalid_input");
    assert_eq!(lines[3], "nan,nan,nan,nan,nan,nan,invalid_input");
    assert!(lines[4].ends_with(",out_of_stroke"), "{}", lines[4]);
    assert!(lines[5].ends_with(",invalid_input"));
}

#[test]
fn unreadable_input_exits_1_naming_line_and_column() {
    let mut cmd = tlpm();
    cmd.args(["ik", "--local"]);
    let o = run(cmd, "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n0,0,zz,1,0,0,0\n");
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("line 3") && err.contains("column 3"), "{err}");
    let mut cmd = tlpm();
    cmd.args(["fk", "--local"]);
    let o = run(cmd, "l1,l2\n0,0\n");
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("l3"));
}

#[test]
fn a_bad_geometry_file_exits_1_naming_the_key() {
    let dir = std::env::temp_dir().join(format!("tlpm-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("g.toml");
    std::fs::write(&path, "L = 300\nl_min = 500\n").unwrap();
    let mut cmd = tlpm();
    cmd.args(["ik", "--local", "--geometry"]).arg(&path);
    let o = run(cmd, "x,y,z,qw,qx,qy,qz\n");
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("l_min"));
    let mut cmd = tlpm();
    cmd.args(["ik", "--local", "--geometry"]).arg(&dir);
    let o = run(cmd, "x,y,z,qw,qx,qy,qz\n");
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a regular file"));
}

#[test]
fn without_a_server_the_service_mode_exits_2_clearly() {
    for args in [vec!["ik"], vec!["ik", "--service", "nobody-here"]] {
        let mut cmd = tlpm();
        cmd.args(&args);
        let o = run(cmd, "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n");
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(String::from_utf8_lossy(&o.stderr).contains("no tlpm-server answers"));
    }
}

#[test]
fn fk_writes_every_mode_and_tracks_from_hints() {
    // Table 1: the lengths of (100, 100, 100) with R = I.
    let mut cmd = tlpm();
    cmd.args(["ik", "--local"]);
    let ik = stdout(&run(cmd, "x,y,z,qw,qx,qy,qz\n100,100,100,1,0,0,0\n"));
    let row = ik.lines().nth(1).unwrap();
    let inputs: Vec<&str> = row.split(',').take(6).collect();
    let fk_in = format!("l1,l2,l3,phi1,phi2,phi3\n{}\n-500,0,0,0,0,0\n", inputs.join(","));
    let mut cmd = tlpm();
    cmd.args(["fk", "--local"]);
    let out = stdout(&run(cmd, &fk_in));
    let rows: Vec<Vec<&str>> = out.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let first: Vec<_> = rows.iter().filter(|r| r[0] == "0").collect();
    assert!(first.len() >= 2 && first.len() <= 16);
    let near = |r: &Vec<&str>, z: f64| {
        (r[2].parse::<f64>().unwrap() - 100.0).abs() < 1e-9 && (r[4].parse::<f64>().unwrap() - z).abs() < 1e-9
    };
    assert!(first.iter().any(|r| r[1] == "up" && near(r, 100.0)));
    assert!(first.iter().any(|r| r[1] == "down" && near(r, -1280.0)));
    let second: Vec<_> = rows.iter().filter(|r| r[0] == "1").collect();
    assert_eq!(second.len(), 1);
    assert_eq!(*second[0].last().unwrap(), "out_of_stroke|no_assembly");

    let dir = std::env::temp_dir().join(format!("tlpm-cli-hint-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let hint = dir.join("hint.csv");
    std::fs::write(&hint, "x,y,z,qw,qx,qy,qz\n99,101,100,0.99995,0.01,0,0\n0,0,0,1,0,0,0\n").unwrap();
    let mut cmd = tlpm();
    cmd.args(["fk", "--local", "--hint"]).arg(&hint);
    let out = stdout(&run(cmd, &fk_in));
    let rows: Vec<Vec<&str>> = out.lines().skip(1).map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 2);
    assert!(near(&rows[0], 100.0) && rows[0][9] == "ok", "{:?}", rows[0]);
    // Position exists but no orientation closes: tracking must say it did not converge.
    assert_eq!(rows[1][9], "out_of_stroke|not_converged");
    assert_eq!(rows[1][2], "nan");
}

#[test]
fn jacobian_and_check_write_the_contract_columns() {
    let mut cmd = tlpm();
    cmd.args(["jacobian", "--local"]);
    let out = stdout(&run(cmd, "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n0,0,-590,1,0,0,0\n"));
    let mut lines = out.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 42);
    assert_eq!(header[0], "j11");
    assert_eq!(header[35], "j66");
    assert_eq!(&header[36..], ["det_jdir", "det_d", "det_b", "cond_jdir", "cond_orient", "status"]);
    let home: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(home[41], "ok");
    let singular: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(singular[0], "nan");
    assert!(singular[41].contains("position_singular"), "{}", singular[41]);

    let mut cmd = tlpm();
    cmd.args(["check", "--local"]);
    let out = stdout(&run(cmd, "x,y,z,qw,qx,qy,qz\n0,0,0,1,0,0,0\n"));
    let row: Vec<&str> = out.lines().nth(1).unwrap().split(',').collect();
    assert_eq!(row.len(), 18);
    assert_eq!(&row[15..], ["true", "true", "ok"]);
}

#[test]
fn check_vectors_pass_on_both_public_sets_through_the_cli() {
    for set in ["default", "alt", "perlimb"] {
        let o = tlpm().arg("verify").arg(vectors_dir(set)).output().unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{set}: {text}{}", String::from_utf8_lossy(&o.stderr));
        assert!(text.contains("4/4 ops match"), "{text}");
    }
}

/// The checker can fail: a vector set with one IK length, one FK solution, one Jacobian
/// entry and one link distance altered is reported op by op, with exit 1.
#[test]
fn verify_reports_a_corrupted_vector_set() {
    let dir = std::env::temp_dir().join(format!("tlpm-cli-corrupt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let read = |file: &str| std::fs::read_to_string(vectors_dir("default").join(file)).unwrap();
    let replace = |text: String, from: &str, to: &str| {
        assert!(text.contains(from), "no `{from}`");
        text.replacen(from, to, 1)
    };
    // The first det_D, shifted by 0.5.
    let jac = read("jacobian.json");
    let k = jac.find("\"det_D\": ").unwrap() + "\"det_D\": ".len();
    let end = k + jac[k..].find([',', '\n']).unwrap();
    let det: f64 = jac[k..end].trim().parse().unwrap();
    let jac = format!("{}{:?}{}", &jac[..k], det + 0.5, &jac[end..]);
    for (file, text) in [
        ("ik.json", replace(read("ik.json"), "63.436282496627086", "63.436283496627086")),
        ("fk.json", replace(read("fk.json"), "-1180.0", "-1179.999")),
        ("jacobian.json", jac),
        ("interference.json", replace(read("interference.json"), "\"distance_ok\": true", "\"distance_ok\": false")),
    ] {
        std::fs::write(dir.join(file), text).unwrap();
    }
    let o = tlpm().arg("verify").arg(&dir).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{text}");
    for op in ["ik", "fk", "jacobian", "check"] {
        assert!(text.lines().any(|l| l.starts_with(&format!("{op}: 1 mismatches"))), "{op}: {text}");
    }
    assert!(text.contains("0/4 ops match"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The batch commands stream in chunks: an input larger than one chunk (and than one server
/// request) gives one output row per input row, with rows numbered across chunks.
#[test]
fn batch_commands_answer_inputs_larger_than_a_chunk() {
    let rows = 70_000;
    let mut input = String::from("x,y,z,qw,qx,qy,qz\n");
    for i in 0..rows {
        input.push_str(&format!("{},{},10,1,0,0,0\n", i % 200, (i / 200) % 100));
    }
    let mut cmd = tlpm();
    cmd.args(["ik", "--local"]);
    let out = stdout(&run(cmd, &input));
    assert_eq!(out.lines().count(), rows + 1);
    let line = |k: usize| out.lines().nth(k + 1).unwrap().to_string();
    // Rows on both sides of the chunk boundary (65 536) equal their single-row answers.
    for k in [0, 65_535, 65_536, rows - 1] {
        let one = format!("x,y,z,qw,qx,qy,qz\n{},{},10,1,0,0,0\n", k % 200, (k / 200) % 100);
        let mut cmd = tlpm();
        cmd.args(["ik", "--local"]);
        assert_eq!(stdout(&run(cmd, &one)).lines().nth(1).unwrap(), line(k), "row {k}");
    }
    let mut fk_in = String::from("l1,l2,l3,phi1,phi2,phi3\n");
    for i in 0..5000 {
        fk_in.push_str(&format!("{},0,0,0,0,0\n", (i % 50) as f64));
    }
    let mut cmd = tlpm();
    cmd.args(["fk", "--local"]);
    let out = stdout(&run(cmd, &fk_in));
    let last_row: usize = out.lines().last().unwrap().split(',').next().unwrap().parse().unwrap();
    assert_eq!(last_row, 4999);
    // Inputs repeat every 50 rows: row 4096 (second chunk) answers as row 3596 (first chunk).
    let answer = |r: usize| -> Vec<String> {
        let rows = out.lines().filter(|l| l.split(',').next() == Some(&r.to_string()));
        rows.map(|l| l.split_once(',').unwrap().1.to_string()).collect()
    };
    assert_eq!(answer(4096).len(), 16);
    assert_eq!(answer(4096), answer(3596), "rows across the chunk boundary");
}

#[test]
fn demo_prints_table_1_with_both_branches() {
    let mut cmd = tlpm();
    cmd.args(["demo", "--local"]);
    let o = run(cmd, "");
    assert_eq!(o.status.code(), Some(0));
    let out = stdout(&o);
    assert!(out.contains("Table 1"));
    assert!(out.contains("-1280.000"), "{out}");
    assert!(out.contains("<- the IK pose"));
}

/// Geometry paths that are not a readable regular file of sensible size, given to both
/// binaries: exit 1 with a message that names the problem, never a hang (a FIFO or a device
/// would block or never end if read).
#[test]
fn a_geometry_path_that_is_not_a_regular_file_is_a_clear_error_for_both_binaries() {
    let dir = std::env::temp_dir().join(format!("tlpm-cli-paths-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("fifo.toml");
    let _ = std::fs::remove_file(&fifo);
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let big = dir.join("big.toml");
    std::fs::write(&big, "#".repeat(2 << 20)).unwrap();
    let cases: [(std::path::PathBuf, &str); 5] = [
        (dir.clone(), "not a regular file"),
        ("/dev/zero".into(), "not a regular file"),
        (fifo, "not a regular file"),
        (dir.join("missing.toml"), "cannot read"),
        (big, "at most"),
    ];
    for (path, want) in &cases {
        for bin in [env!("CARGO_BIN_EXE_tlpm"), env!("CARGO_BIN_EXE_tlpm-server")] {
            let mut cmd = Command::new(bin);
            if bin.ends_with("tlpm") {
                cmd.args(["ik", "--local"]);
            } else {
                cmd.args(["--service", &format!("paths-{}", std::process::id())]);
            }
            cmd.arg("--geometry").arg(path);
            let o = run(cmd, "x,y,z,qw,qx,qy,qz\n");
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(1), "{bin} {}: {err}", path.display());
            assert!(err.contains(want), "{bin} {}: {err}", path.display());
        }
    }
}

/// Service names are checked before anything touches iceoryx2: a `/`, a control character or
/// an over-long name is exit 1 naming the problem, for the CLI and the server.
#[test]
fn bad_service_names_are_refused_by_both_binaries() {
    for name in ["a/b", "../etc", "x\ny", "", "-dash", &"n".repeat(65)] {
        let mut cmd = tlpm();
        cmd.args(["ik", &format!("--service={name}")]);
        let o = run(cmd, "x,y,z,qw,qx,qy,qz\n");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{name:?}: {err}");
        assert!(err.contains("service name"), "{name:?}: {err}");
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_tlpm-server"));
        cmd.arg(format!("--service={name}"));
        let o = run(cmd, "");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "server {name:?}: {err}");
        assert!(err.contains("service name"), "server {name:?}: {err}");
    }
}

/// `tlpm bench --kernels --json` times every in-process kernel at 4096 rows, without a server.
#[test]
fn bench_kernels_lists_every_kernel() {
    let o = tlpm().args(["bench", "--kernels", "--json", "--scale", "0.02"]).output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let names: Vec<&str> = v.as_array().unwrap().iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["kernel-ik", "kernel-fk_all", "kernel-fk_track", "kernel-jacobian", "kernel-check"]);
    for c in v.as_array().unwrap() {
        assert_eq!(c["batch"], 4096);
        assert!(c["poses_per_s"].as_f64().unwrap() > 0.0, "{c}");
    }
}

/// iceoryx2's own log level follows `IOX2_LOG_LEVEL` (any level, or none), and neither binary
/// ever prints iceoryx2's warning that it runs without a config file (tlpm runs on iceoryx2's
/// defaults by design).
#[test]
fn iceoryx2_logs_obey_iox2_log_level_and_never_warn_of_a_missing_config() {
    let service = format!("nosuch-log-{}", std::process::id());
    for level in [None, Some("Error"), Some("warn"), Some("Info"), Some("Debug")] {
        let mut cmd = tlpm();
        cmd.args(["ik", "--service", &service]);
        let mut server = Command::new(env!("CARGO_BIN_EXE_tlpm-server"));
        // A name the server refuses after it has set up iceoryx2's logging and configuration.
        server.args(["--service", "no/slash"]);
        for c in [&mut cmd, &mut server] {
            c.env_remove("IOX2_LOG_LEVEL");
            if let Some(l) = level {
                c.env("IOX2_LOG_LEVEL", l);
            }
        }
        for (what, o) in [("tlpm", run(cmd, "x,y,z,qw,qx,qy,qz\n")), ("tlpm-server", run(server, ""))] {
            let err = String::from_utf8_lossy(&o.stderr);
            assert!(!err.contains("No config file was loaded"), "{what} at {level:?}: {err}");
            // iceoryx2 tags its lines `N [W]`, `N [D]`, …
            let tagged = |t: &str| err.lines().any(|l| l.split_whitespace().nth(1) == Some(t));
            match level {
                None | Some("Error") => {
                    assert!(!tagged("[W]") && !tagged("[I]") && !tagged("[D]"), "{what} at {level:?}: {err}")
                }
                // (The client's failed open always logs at debug level; the server's start may not.)
                Some("Debug") => {
                    assert!(what != "tlpm" || tagged("[D]"), "{what}: IOX2_LOG_LEVEL=Debug not honoured: {err}")
                }
                _ => assert!(!tagged("[D]"), "{what} at {level:?}: {err}"),
            }
        }
    }
}

/// A reader that goes away (`tlpm info | head -1`) is no crash: every command that prints
/// to a closed pipe exits 0 without a panic.
#[test]
fn a_closed_standard_output_is_not_a_crash() {
    let set = vectors_dir("default");
    let set = set.to_str().unwrap();
    for args in [&["info", "--local"][..], &["info", "--local", "--json"], &["verify", "--print-geometry", set]] {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let mut child = tlpm().args(args).stdout(writer).stderr(std::process::Stdio::piped()).spawn().unwrap();
        let t0 = std::time::Instant::now();
        while child.try_wait().unwrap().is_none() {
            if t0.elapsed() > std::time::Duration::from_secs(20) {
                let _ = child.kill();
                panic!("{args:?} hung");
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        let o = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

/// Each binary's help describes that binary, not the application package (the clap `about`
/// attribute without a value took the package's description: issue 41).
#[test]
fn every_binary_describes_itself_in_its_help() {
    for (bin, words) in [
        (env!("CARGO_BIN_EXE_tlpm"), "kinematics of the TLPM parallel robot"),
        (env!("CARGO_BIN_EXE_tlpm-server"), "Shared-memory kinematics server"),
        (env!("CARGO_BIN_EXE_tlpm-gateway"), "Zenoh gateway to a tlpm-server"),
        (env!("CARGO_BIN_EXE_tlpm-rogue"), "hostile"),
    ] {
        let mut cmd = Command::new(bin);
        cmd.arg("--help");
        let o = run(cmd, "");
        let text = stdout(&o);
        assert_eq!(o.status.code(), Some(0), "{bin}: {}", String::from_utf8_lossy(&o.stderr));
        let first = text.lines().next().unwrap_or_default();
        assert!(first.contains(words), "{bin} --help opens with {first:?}");
        assert!(!text.contains("The tlpm application"), "{bin} --help: {text}");
    }
}

/// `ik --modes` takes the three working modes in each documented spelling, and refuses a
/// wrong count or value with exit 1.
#[test]
fn ik_modes_take_every_spelling_and_refuse_bad_ones() {
    let pose = "x,y,z,qw,qx,qy,qz\n20,-10,30,1,0,0,0\n";
    let want = common::tlpm(&["ik", "--local", "--modes=1,-1,1"], pose);
    assert_eq!(want.0, Some(0), "{}", want.2);
    for spelling in [&["--modes", "1,-1,1"][..], &["--modes", "1", "-1", "1"][..]] {
        let got = common::tlpm(&[&["ik", "--local"][..], spelling].concat(), pose);
        assert_eq!((got.0, &got.1), (Some(0), &want.1), "{spelling:?}: {}", got.2);
    }
    for (bad, says) in [("--modes=1,1", "three values"), ("--modes=1,0,1", "1 or -1"), ("--modes=1,1,1,1", "")] {
        let got = common::tlpm(&["ik", "--local", bad], pose);
        assert!(matches!(got.0, Some(1) | Some(2)) && got.2.contains(says), "{bad}: {got:?}");
    }
}
