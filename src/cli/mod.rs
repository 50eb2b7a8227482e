//! The `tlpm` command line (cli-contract.md): batch commands over CSV, a demo and info.
//!
//! Exit codes: 0 done (even with flagged rows), 1 the input (CSV, geometry, arguments) could
//! not be read or parsed, 2 no server / server gone / service mismatch.

pub mod analysis;
mod args;
pub mod batch;
pub mod bench;
pub mod calibrate;
pub mod demo;
pub mod design;
mod draw;
pub mod soak;
pub mod verify;

use crate::backend::{DEFAULT_SERVICE, load_geometry};
use crate::child::ChildServer;
use crate::error::CliError;
use args::{BatchArgs, ConnArgs};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use tlpm_client::Client;
use tlpm_wire::MAX_BATCH;

/// `tlpm`: kinematics of the TLPM parallel robot, in process (`--local`) or through a
/// `tlpm-server`. (`tlpm serve …` runs a server: see `tlpm serve --help`.)
#[derive(Parser, Debug)]
#[command(name = "tlpm", version)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Runs a tlpm-server in this process (the flags of `tlpm-server`): how `tlpm demo` and
    /// `tlpm bench` start a private one.
    Serve(crate::daemon::server::ServerArgs),
    /// Inverse kinematics: CSV x,y,z,qw,qx,qy,qz → l1,l2,l3,phi1,phi2,phi3,status.
    Ik {
        #[command(flatten)]
        io: BatchArgs,
        /// Working modes σ_i (IK branches), e.g. `--modes=1,-1,1` (or `--modes 1,-1,1`, `--modes 1
        /// -1 1`); default: the geometry's.
        #[arg(long, value_delimiter = ',', num_args = 1..=3, allow_negative_numbers = true)]
        modes: Option<Vec<i8>>,
    },
    /// Forward kinematics: CSV l1,l2,l3,phi1,phi2,phi3 → row,branch,x,y,z,qw,qx,qy,qz,status.
    Fk {
        #[command(flatten)]
        io: BatchArgs,
        /// Write every real assembly mode (the default).
        #[arg(long, conflicts_with = "hint")]
        all: bool,
        /// Track from hint poses instead (CSV x,y,z,qw,qx,qy,qz, one per input row).
        #[arg(long, value_name = "FILE")]
        hint: Option<PathBuf>,
    },
    /// Jacobian J = A⁻¹B, determinants and condition numbers per pose.
    Jacobian {
        #[command(flatten)]
        io: BatchArgs,
    },
    /// Joint-angle and link-distance interference per pose.
    Check {
        #[command(flatten)]
        io: BatchArgs,
    },
    /// IK, FK and Jacobians for a few poses (the paper's Table 1 among them) and a short latency
    /// run. Without `--local` or `--service` it starts a private `tlpm-server`, uses it and
    /// stops it.
    Demo {
        #[command(flatten)]
        conn: ConnArgs,
    },
    /// IK round trips through a server (p50/p99/p99.9/max, poses/s) next to a raw iceoryx2
    /// echo, a Unix-socket echo of the same bytes and the in-process kernel. Without
    /// `--service` it starts a private `tlpm-server` for the run.
    Bench {
        /// The service to measure (default: a private server).
        #[arg(long)]
        service: Option<String>,
        /// Measure the `tlpm-gateway` at this Zenoh endpoint instead (remote IK round trips
        /// next to a TCP echo of the same bytes and the local path to the same service).
        #[arg(long, value_name = "ENDPOINT")]
        remote: Option<String>,
        /// Batch sizes.
        #[arg(long, value_delimiter = ',', default_value = "1,64,4096,65536")]
        sizes: Vec<usize>,
        /// Scale the iteration counts (e.g. 0.1 for a quick run).
        #[arg(long, default_value_t = 1.0)]
        scale: f64,
        /// Only the in-process kernels (one thread, 4096 rows each): `kernel-ik`,
        /// `kernel-fk_all`, `kernel-fk_track`, `kernel-jacobian`, `kernel-check`; no server.
        #[arg(long)]
        kernels: bool,
        /// Periodic callers: one single-pose IK call every P µs, for each P (0: none).
        #[arg(long, value_delimiter = ',', default_value = "1000,2000,10000")]
        period_us: Vec<u64>,
        /// Calls per periodic case (after 50 to let the server learn the rhythm).
        #[arg(long, default_value_t = 5000)]
        calls: usize,
        /// Concurrent back-to-back callers, single pose and 4096-pose batches, for each count
        /// (0: none).
        #[arg(long, value_delimiter = ',', default_value = "8,16")]
        clients: Vec<usize>,
        /// Seconds per concurrent case.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// Print a JSON list of `{name, batch, clients, period_us, p50_ns, p99_ns, p999_ns,
        /// max_ns, poses_per_s, server_cpu_pct, slowest_over_fastest}`.
        #[arg(long)]
        json: bool,
    },
    /// Load run against a server: every response checked against the in-process core.
    Soak {
        /// The service to load.
        #[arg(long, default_value = DEFAULT_SERVICE)]
        service: String,
        /// Load it through the `tlpm-gateway` at this Zenoh endpoint.
        #[arg(long, value_name = "ENDPOINT")]
        remote: Option<String>,
        /// Client threads, each with its own connection.
        #[arg(long, default_value_t = 1)]
        clients: usize,
        /// Requests per client (ignored with --seconds).
        #[arg(long, default_value_t = 10_000)]
        requests: u64,
        /// Run for this long instead of a request count.
        #[arg(long)]
        seconds: Option<f64>,
        /// Seed of the random requests.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Compare every N-th response with the in-process core (every response is checked by
        /// sequence id, op, count and length).
        #[arg(long, default_value_t = 1)]
        sample: u64,
        /// Print the figures as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Reachable and usable workspace on a grid: volumes, bounds, what each criterion removes,
    /// the GCI; `--json`, a PNG (3-D view and z-slices), a CSV of the cells.
    Workspace {
        #[command(flatten)]
        conn: ConnArgs,
        #[command(flatten)]
        sample: analysis::SampleArgs,
        /// Print `{reachable_volume_m3, usable_volume_m3, gci, bounds_mm, …}` as JSON.
        #[arg(long)]
        json: bool,
        /// Draw a 3-D view and z-slices to this PNG.
        #[arg(long, value_name = "FILE.png")]
        out: Option<PathBuf>,
        /// Write the reachable cells (x,y,z,usable,kappa_jdir,kappa_orient,fails) to this CSV.
        #[arg(long, value_name = "FILE")]
        csv: Option<PathBuf>,
        /// z-slices in the picture.
        #[arg(long, default_value_t = 6)]
        slices: usize,
        /// Picture size.
        #[arg(long, default_value = "1800x1000", value_parser = analysis::parse_size)]
        size: (u32, u32),
    },
    /// A plane slice at one orientation coloured by an index (κ of J_dir, κ of the orientation
    /// block, dexterity, interference margins), with the singular curves; prints the GCI.
    Map {
        #[command(flatten)]
        conn: ConnArgs,
        #[command(flatten)]
        orient: analysis::OrientationArgs,
        /// The plane: x=VALUE, y=VALUE or z=VALUE (mm).
        #[arg(long, default_value = "y=0", value_parser = analysis::parse_plane)]
        plane: tlpm_core::workspace::Plane,
        /// Cells per in-plane axis.
        #[arg(long, default_value_t = 200)]
        resolution: usize,
        /// kappa-jdir, accuracy-position, accuracy-orientation, kappa-orient, dexterity,
        /// margin-theta1, margin-theta2, margin-distance,
        /// margin-dz, margin-ds, margin-dzs.
        #[arg(long, default_value = "dexterity", value_parser = analysis::parse_index)]
        index: tlpm_core::workspace::MapIndex,
        /// Grid per axis of the 3-D sample behind the workspace GCI.
        #[arg(long, default_value_t = 50)]
        gci_resolution: usize,
        /// Print the figures as JSON.
        #[arg(long)]
        json: bool,
        /// Draw the map to this PNG.
        #[arg(long, value_name = "FILE.png")]
        out: Option<PathBuf>,
        /// Write every cell's indices to this CSV.
        #[arg(long, value_name = "FILE")]
        csv: Option<PathBuf>,
        /// Picture size.
        #[arg(long, default_value = "1100x900", value_parser = analysis::parse_size)]
        size: (u32, u32),
    },
    /// Renders a configuration (base, limbs, R1/R2 axes, links, platform) from two viewpoints;
    /// with `--fk`, every assembly mode of the inputs side by side.
    Draw {
        #[command(flatten)]
        conn: ConnArgs,
        /// The pose x,y,z,qw,qx,qy,qz (default: home).
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true, conflicts_with = "fk")]
        pose: Option<Vec<f64>>,
        /// Inputs l1,l2,l3,phi1,phi2,phi3 (mm, rad): draw every assembly mode.
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        fk: Option<Vec<f64>>,
        /// The PNG to write.
        #[arg(long, value_name = "FILE.png", default_value = "tlpm-draw.png")]
        out: PathBuf,
        /// Picture size.
        #[arg(long, default_value = "1600x800", value_parser = analysis::parse_size)]
        size: (u32, u32),
    },
    /// Design study: varies geometry keys over ranges and writes reachable and usable volume and
    /// GCI per design as CSV (in process: a server serves one fixed geometry).
    Sweep {
        /// The base design (geometry TOML; default: the defaults).
        #[arg(long, value_name = "FILE")]
        geometry: Option<PathBuf>,
        /// Computes in this process (the only way a sweep runs; accepted for symmetry).
        #[arg(long)]
        local: bool,
        /// Not supported: a server serves one geometry, a sweep needs many.
        #[arg(long, value_name = "NAME", hide = true)]
        service: Option<String>,
        /// KEY=START:STOP:COUNT or KEY=V1,V2,… over a scalar geometry key (repeatable).
        #[arg(long, value_name = "KEY=RANGE", value_parser = analysis::parse_vary)]
        vary: Vec<analysis::Vary>,
        #[command(flatten)]
        sample: analysis::SampleArgs,
        /// The CSV to write (default: standard output).
        #[arg(long, value_name = "FILE")]
        output: Option<PathBuf>,
        /// Refuse sweeps of more designs than this.
        #[arg(long, default_value_t = 10_000)]
        max_designs: usize,
    },
    /// Identifies the robot's per-limb geometry and encoder offsets from measured poses and
    /// joint readings (Levenberg–Marquardt, faer least squares), or with `--plan N` chooses
    /// where to measure. In process. See docs/calibration.md.
    Calibrate(calibrate::CalibrateArgs),
    /// Optimal design: the design indices of a task for given designs (`evaluate`), and the
    /// multi-objective search of a design space for the best (`optimize`); docs/design.md.
    Design {
        #[command(subcommand)]
        command: design::DesignCommand,
    },
    /// Checks ik, fk, jacobian and check against a directory of reference vectors (such as
    /// `tests/vectors/default`), in process or through a server whose geometry is the
    /// vectors'. Exit 1 when an op does not match.
    Verify {
        /// The vector directory (`ik.json`, `fk.json`, `jacobian.json`, `interference.json`).
        dir: PathBuf,
        #[command(flatten)]
        conn: ConnArgs,
        /// Only these ops (ik, fk, jacobian, check).
        #[arg(long, value_delimiter = ',')]
        ops: Vec<String>,
        /// Print the vectors' geometry as a geometry file and stop.
        #[arg(long)]
        print_geometry: bool,
    },
    /// Prints the geometry (as TOML), its fingerprint and the kernels' instruction set.
    Info {
        #[command(flatten)]
        conn: ConnArgs,
        /// One JSON object: the geometry (TOML text and fingerprint), the kernels' instruction
        /// set, and the protocol's tables (ops with their columns and service cost, error
        /// codes, status flags, header sizes): the source other languages' tables are checked
        /// against.
        #[arg(long)]
        json: bool,
    },
}

/// A client of `service`, or, without one, of a private server started as a child process
/// (stopped when the returned [`ChildServer`] is dropped: drop the client first).
fn connect_or_start(service: Option<&str>) -> Result<(Client, Option<ChildServer>), CliError> {
    let child = match service {
        Some(_) => None,
        None => Some(ChildServer::start()?),
    };
    let name = child.as_ref().map_or_else(|| service.unwrap_or_default().to_string(), |c| c.service.clone());
    Ok((Client::connect(&name)?, child))
}

/// Runs the command line with `args` (including the program name); returns the exit code.
pub fn main_with_args(args: impl IntoIterator<Item = std::ffi::OsString>) -> i32 {
    let cli = match crate::daemon::parse::<Cli>(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    match run(cli) {
        Ok(()) => 0,
        Err(CliError::Exit(code)) => code,
        Err(e) => {
            eprintln!("tlpm: {e}");
            e.exit_code()
        }
    }
}

fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Serve(server) => match server.serve() {
            0 => Ok(()),
            code => Err(CliError::Exit(code)),
        },
        Command::Ik { io, modes } => {
            let mut b = io.conn.backend()?;
            let opts = match modes {
                None => tlpm_core::ops::Options::NONE,
                Some(m) => {
                    let m: [i8; 3] = m.try_into().map_err(|m: Vec<i8>| {
                        CliError::Input(format!("--modes takes three values (1 or -1), found {}", m.len()))
                    })?;
                    tlpm_core::ops::Options::with_modes(m).map_err(|e| CliError::Input(format!("--modes: {e}")))?
                }
            };
            batch::ik(&mut b, &io, &opts)
        }
        Command::Fk { io, hint, .. } => {
            let mut b = io.conn.backend()?;
            match hint {
                Some(h) => batch::fk_track(&mut b, &io, &h),
                None => batch::fk_all(&mut b, &io),
            }
        }
        Command::Jacobian { io } => batch::jacobian(&mut io.conn.backend()?, &io),
        Command::Check { io } => batch::check(&mut io.conn.backend()?, &io),
        Command::Demo { conn } => {
            if conn.local {
                return demo::run(conn.backend()?.geometry());
            }
            let (mut client, child) = connect_or_start(conn.service.as_deref())?;
            let text = demo::report_service(&mut client)?;
            drop(client);
            drop(child);
            crate::text::print(&text)
        }
        Command::Bench { kernels: true, scale, json, .. } => {
            bench::print(&bench::kernel_cases(4096, scale), json);
            Ok(())
        }
        Command::Bench { service, remote, sizes, scale, period_us, calls, clients, seconds, json, .. } => {
            if let Some(&big) = sizes.iter().find(|&&n| n == 0 || n > MAX_BATCH) {
                return Err(CliError::Input(format!("--sizes: {big} is outside 1..={MAX_BATCH}")));
            }
            if let Some(endpoint) = remote {
                let name = service.as_deref().unwrap_or(DEFAULT_SERVICE);
                let mut r = tlpm_remote::RemoteClient::connect(&endpoint, name)?;
                // The local path to the same server, when it runs on this machine.
                let mut local = Client::connect(name).ok();
                let cases = bench::run_remote(&mut r, local.as_mut(), &sizes, scale, calls)?;
                bench::print(&cases, json);
                return Ok(());
            }
            let (mut client, child) = connect_or_start(service.as_deref())?;
            let plan = bench::BenchPlan { sizes, scale, period_us, calls, clients, seconds };
            let cases = bench::run(&mut client, &plan)?;
            drop(client);
            drop(child);
            bench::print(&cases, json);
            Ok(())
        }
        Command::Soak { service, remote, clients, requests, seconds, seed, sample, json } => {
            if sample == 0 {
                return Err(CliError::Input("--sample must be at least 1".into()));
            }
            let target = soak::Target { service, remote };
            soak::run(&target, clients.max(1), requests, seconds, seed, sample, json)
        }
        Command::Workspace { conn, sample, json, out, csv, slices, size } => {
            let mut b = conn.backend()?;
            let via = b.describe();
            analysis::cmd_workspace(&mut b, &sample, json, out.as_deref(), csv.as_deref(), slices, size, &via)
        }
        Command::Map { conn, orient, plane, resolution, index, gci_resolution, json, out, csv, size } => {
            let mut b = conn.backend()?;
            analysis::cmd_map(
                &mut b,
                &orient,
                plane,
                resolution,
                index,
                gci_resolution,
                json,
                out.as_deref(),
                csv.as_deref(),
                size,
            )
        }
        Command::Draw { conn, pose, fk, out, size } => draw::draw(&mut conn.backend()?, pose, fk, &out, size),
        Command::Sweep { geometry, local: _, service, vary, sample, output, max_designs } => {
            if let Some(name) = service {
                return Err(CliError::Input(format!(
                    "sweep does not run through a server (`--service {name}`): a tlpm-server serves one fixed \
                     geometry and a sweep evaluates many; it runs in process on every core. Drop --service and \
                     give the base design with --geometry"
                )));
            }
            analysis::cmd_sweep(&load_geometry(geometry.as_deref())?, &vary, &sample, output.as_ref(), max_designs)
        }
        Command::Calibrate(a) => calibrate::run(&a),
        Command::Design { command } => design::run(&command),
        Command::Verify { dir, conn, ops, print_geometry } => {
            if let Some(bad) = ops.iter().find(|o| !verify::OPS.iter().any(|(name, _)| name == o)) {
                return Err(CliError::Input(format!("--ops: `{bad}` is not one of ik, fk, jacobian, check")));
            }
            verify::run(&dir, &conn, &ops, print_geometry)
        }
        Command::Info { conn, json: true } => {
            let b = conn.backend()?;
            crate::text::print(&format!("{}\n", info_json(b.geometry())))
        }
        Command::Info { conn, json: false } => {
            let b = conn.backend()?;
            let g = b.geometry();
            let mut text = format!(
                "# tlpm geometry, fingerprint {:016x}\n# kernels: {}\n",
                g.fingerprint(),
                tlpm_core::batch::instruction_set()
            );
            for op in tlpm_wire::Op::ALL {
                if let Some(k) = op.kernel() {
                    text += &format!(
                        "# op {} = {}: {} input values, {} output values per row\n",
                        k.name(),
                        op as u32,
                        k.input_cols(),
                        k.output_per_row()
                    );
                }
            }
            text += &g.to_toml();
            crate::text::print(&text)
        }
    }
}

/// `tlpm info --json`: the geometry and the protocol's tables, from the wire crate (the Python
/// package reads its tables from the same function, through its native module).
pub fn info_json(g: &tlpm_core::Geometry) -> serde_json::Value {
    use serde_json::json;
    let ops: Vec<serde_json::Value> = tlpm_wire::Op::ALL
        .iter()
        .map(|&op| {
            let k = op.kernel();
            json!({
                "name": k.map_or("info", |k| k.name()),
                "value": op as u32,
                "input_cols": op.input_cols(),
                "output_per_row": k.map_or(0, |k| k.output_per_row()),
                "output_len_1": op.output_len(1),
                "ns_per_row": k.map_or(0, |k| k.ns_per_row()),
            })
        })
        .collect();
    let codes: Vec<serde_json::Value> = tlpm_wire::ErrorCode::ALL
        .iter()
        .map(|&c| json!({"name": snake(&format!("{c:?}")), "value": c as u32}))
        .collect();
    let flags: Vec<serde_json::Value> =
        tlpm_core::Status::NAMES.iter().map(|(s, name)| json!({"name": name, "value": s.0})).collect();
    json!({
        "fingerprint": format!("{:016x}", g.fingerprint()),
        "instruction_set": tlpm_core::batch::instruction_set(),
        "geometry_toml": g.to_toml(),
        "protocol": {
            "magic": tlpm_wire::MAGIC,
            "version": tlpm_wire::PROTOCOL_VERSION,
            "max_batch": MAX_BATCH,
            "fk_slots": tlpm_core::batch::FK_SLOTS,
            "info_len": tlpm_wire::INFO_LEN,
            "request_header_bytes": tlpm_wire::REQUEST_HEADER_BYTES,
            "response_header_bytes": tlpm_wire::RESPONSE_HEADER_BYTES,
            "yield_early_ns": tlpm_client::YIELD_EARLY_FROM.as_nanos() as u64,
            "ops": ops,
            "error_codes": codes,
            "status_flags": flags,
        },
    })
}

/// `BadMagic` → `bad_magic`.
fn snake(camel: &str) -> String {
    let mut out = String::new();
    for (i, ch) in camel.chars().enumerate() {
        if ch.is_ascii_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(ch.to_ascii_lowercase());
    }
    out
}
