//! World and tool frames through the operations (model.md §2): every op with random frames
//! against the base-frame computation, the Jacobian against differences of tracking FK, and the
//! geometry file's `[frame]` table.

use tlpm_core::conn::{Connection, Local};
use tlpm_core::frame::{FrameMap, Frames, IDENTITY};
use tlpm_core::ops::{Kernel, Options, Scratch};
use tlpm_core::sample::{pose_columns, sample_frames, sample_poses};
use tlpm_core::{Geometry, GeometryParams, Pose};

const N: usize = 37;

fn framed(seed: u64) -> Geometry {
    Geometry::new(GeometryParams { frames: sample_frames(seed), ..GeometryParams::default() }).unwrap()
}

fn run(g: &Geometry, k: Kernel, n: usize, input: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; k.output_len(n)];
    k.run(g, n, input, &mut out, &mut Scratch::default());
    out
}

/// Rows of `n` column-major columns.
fn row(cols: &[f64], n: usize, r: usize, first: usize, len: usize) -> Vec<f64> {
    (first..first + len).map(|c| cols[c * n + r]).collect()
}

/// Platform poses in the base frame and the world TCP poses `B · P · T` of them.
fn poses(g: &Geometry, seed: u64) -> (Vec<Pose>, Vec<f64>) {
    let p = sample_poses(N, seed, 120.0, 0.3);
    let w: Vec<Pose> = p.iter().map(|p| g.frames().world_tcp_pose(p)).collect();
    (p, pose_columns(&w))
}

/// IK, interference and the Jacobian's mechanism measures of `T_world = B · P · T` equal the
/// base-frame results of `P` (to rounding: `P` comes back through both maps), and bit for bit
/// the per-pose code on the mapped pose.
#[test]
fn world_frame_ik_and_check_equal_the_base_frame_ones() {
    let plain = Geometry::default();
    for seed in 1..9 {
        let g = framed(seed);
        let (p, w) = poses(&g, seed);
        let base = pose_columns(&p);
        for k in [Kernel::Ik, Kernel::Check, Kernel::Jacobian] {
            let (a, b) = (run(&g, k, N, &w), run(&plain, k, N, &base));
            let cols = k.output_per_row();
            // The Jacobian's first 36 values are frame-dependent; its measures and status are not.
            let from = if k == Kernel::Jacobian { 36 } else { 0 };
            for c in from..cols {
                for r in 0..N {
                    let (x, y) = (a[c * N + r], b[c * N + r]);
                    assert!((x - y).abs() <= 1e-8 * (1.0 + y.abs()), "{k:?} seed {seed} row {r} col {c}: {x} vs {y}");
                }
            }
        }
        let ik = run(&g, Kernel::Ik, N, &w);
        for r in 0..N {
            let wr: [f64; 7] = row(&w, N, r, 0, 7).try_into().unwrap();
            let s = g.ik_array(&g.frames().platform_from_world(&wr));
            let want: Vec<u64> = s.inputs.to_array().iter().map(|x| x.to_bits()).collect();
            let got: Vec<u64> = row(&ik, N, r, 0, 6).iter().map(|x| x.to_bits()).collect();
            assert_eq!(got, want, "seed {seed} row {r}: batch and per-pose differ");
            assert_eq!(ik[6 * N + r], s.status.0 as f64);
        }
    }
}

/// All-solution FK of the IK of a world TCP pose returns that pose among its solutions, and
/// tracking FK from a world hint returns it, in the world frame.
#[test]
fn fk_returns_the_world_tcp_pose() {
    for seed in 1..6 {
        let g = framed(seed);
        let (_, w) = poses(&g, seed);
        let ik = run(&g, Kernel::Ik, N, &w);
        let inputs = &ik[..6 * N];
        let all = run(&g, Kernel::FkAll, N, inputs);
        let slots = 16 * N;
        let mut track_in = inputs.to_vec();
        track_in.extend_from_slice(&w);
        let track = run(&g, Kernel::FkTrack, N, &track_in);
        let mut checked = 0;
        for r in (0..N).filter(|&r| ik[6 * N + r] == 0.0) {
            checked += 1;
            let want = row(&w, N, r, 0, 7);
            let near = |got: &[f64]| {
                let dq = (want[3] * got[3] + want[4] * got[4] + want[5] * got[5] + want[6] * got[6]).abs();
                (0..3).all(|k| (got[k] - want[k]).abs() < 1e-7) && (1.0 - dq) < 1e-12
            };
            let found = (0..16).any(|s| near(&row(&all, slots, 16 * r + s, 0, 7)));
            assert!(found, "seed {seed} row {r}: the world TCP pose is not among the FK solutions");
            assert_eq!(track[7 * N + r], 0.0, "seed {seed} row {r}: tracking FK failed");
            assert!(near(&row(&track, N, r, 0, 7)), "seed {seed} row {r}: tracking FK went elsewhere");
            assert!(track[3 * N + r] >= 0.0, "qw >= 0");
        }
        assert!(checked > N / 2, "seed {seed}: only {checked} poses reachable");
    }
}

/// The Jacobian maps input rates to the TCP's twist in the world frame: its columns equal
/// central differences of tracking FK's world TCP pose (velocity of the TCP, angular velocity
/// from the quaternion's change, both in world axes).
#[test]
fn the_jacobian_gives_the_tcp_twist_in_the_world_frame() {
    for seed in 1..6 {
        let g = framed(seed);
        let (_, w) = poses(&g, seed + 100);
        let ik = run(&g, Kernel::Ik, N, &w);
        let jac = run(&g, Kernel::Jacobian, N, &w);
        for r in (0..N).filter(|&r| ik[6 * N + r] == 0.0 && jac[41 * N + r] == 0.0) {
            let q0 = row(&ik, N, r, 0, 6);
            let hint = row(&w, N, r, 0, 7);
            let fk = |dq: &[f64]| {
                let mut input: Vec<f64> = q0.iter().zip(dq).map(|(a, b)| a + b).collect();
                input.extend_from_slice(&hint);
                let out = run(&g, Kernel::FkTrack, 1, &input);
                assert_eq!(out[7], 0.0);
                out[..7].to_vec()
            };
            for c in 0..6 {
                let h = if c < 3 { 1e-4 } else { 1e-6 };
                let mut e = [0.0; 6];
                e[c] = h;
                let plus = fk(&e);
                e[c] = -h;
                let minus = fk(&e);
                let v: Vec<f64> = (0..3).map(|k| (plus[k] - minus[k]) / (2.0 * h)).collect();
                // ω ≈ 2 (q+ ⊗ q-*)_vec / 2h.
                let (a, b) = (&plus[3..], &minus[3..]);
                let s = if a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] < 0.0 { -1.0 } else { 1.0 };
                let bc = [s * b[0], -s * b[1], -s * b[2], -s * b[3]];
                let d = [
                    a[0] * bc[1] + a[1] * bc[0] + a[2] * bc[3] - a[3] * bc[2],
                    a[0] * bc[2] - a[1] * bc[3] + a[2] * bc[0] + a[3] * bc[1],
                    a[0] * bc[3] + a[1] * bc[2] - a[2] * bc[1] + a[3] * bc[0],
                ];
                let omega: Vec<f64> = d.iter().map(|x| x / h).collect();
                let j: Vec<f64> = (0..6).map(|k| jac[(6 * k + c) * N + r]).collect();
                let scale = 1.0 + j.iter().map(|x| x.abs()).fold(0.0, f64::max);
                for k in 0..3 {
                    assert!(
                        (j[k] - v[k]).abs() < 1e-5 * scale,
                        "seed {seed} row {r} col {c}: ṫ{k} {} vs {}",
                        j[k],
                        v[k]
                    );
                    assert!((j[3 + k] - omega[k]).abs() < 1e-5 * scale, "seed {seed} row {r} col {c}: ω{k}");
                }
            }
        }
    }
}

/// A geometry file with identity frames written out computes the same bits as one without,
/// and keeps its fingerprint; frames round-trip through the file and change the fingerprint.
#[test]
fn identity_frames_change_nothing_and_frames_round_trip() {
    let plain = Geometry::default();
    let text = "[frame]\nbase_in_world = { position = [0, 0, 0], orientation = [1, 0, 0, 0] }\ntool = { position = [0.0, 0.0, 0.0], orientation = [1, 0, 0, 0] }\n";
    let ident = Geometry::from_toml_str(text).unwrap();
    assert!(ident.frames().is_identity());
    assert_eq!(ident.fingerprint(), plain.fingerprint());
    let p = pose_columns(&sample_poses(N, 4, 120.0, 0.3));
    for k in [Kernel::Ik, Kernel::Jacobian, Kernel::Check] {
        let (a, b) = (run(&ident, k, N, &p), run(&plain, k, N, &p));
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "{k:?}");
    }
    let g = framed(7);
    let back = Geometry::from_toml_str(&g.to_toml()).unwrap();
    assert_eq!(back.params().frames, g.params().frames);
    assert_eq!(back.fingerprint(), g.fingerprint());
    assert_ne!(g.fingerprint(), plain.fingerprint());
    assert!(!plain.to_toml().contains("[frame]"));
    // Only the tool given: the base stays the identity.
    let tool = Geometry::from_toml_str("[frame]\ntool = { position = [0, 0, 80] }\n").unwrap();
    assert_eq!(tool.params().frames, Frames { base_in_world: IDENTITY, tool: [0.0, 0.0, 80.0, 1.0, 0.0, 0.0, 0.0] });
    let m = FrameMap::new(&tool.params().frames);
    assert_eq!(m.world_from_platform(&IDENTITY), [0.0, 0.0, 80.0, 1.0, 0.0, 0.0, 0.0]);
}

/// Bad `[frame]` tables are geometry errors naming the key.
#[test]
fn bad_frames_are_refused_with_the_key_named() {
    for (text, key) in [
        ("[frame]\ntool = { orientation = [1, 0, 0, 1e-4] }", "frame.tool.orientation"),
        ("[frame]\ntool = { orientation = [1.000000002, 0, 0, 0] }", "frame.tool.orientation"),
        ("[frame]\nbase_in_world = { position = [0, nan, 0] }", "frame.base_in_world.position"),
        ("[frame]\nbase_in_world = { position = [0, 0] }", "frame.base_in_world.position"),
        ("[frame]\nbase_in_world = { position = [0, 0, \"a\"] }", "frame.base_in_world.position"),
        ("[frame]\nbase_in_world = { where = [0, 0, 0] }", "frame.base_in_world.where"),
        ("[frame]\nworld = { position = [0, 0, 0] }", "frame.world"),
        ("[frame]\ntool = 3", "frame.tool"),
        ("frame = 3", "frame"),
    ] {
        let e = Geometry::from_toml_str(text).unwrap_err();
        assert_eq!(e.key, key, "{text}: {e}");
    }
    // A quaternion unit within 1e-9 is taken (and normalised for the arithmetic).
    assert!(Geometry::from_toml_str("[frame]\ntool = { orientation = [1.0000000005, 0, 0, 0] }").is_ok());
}

/// The workspace stays the base frame's: with frames it is the same cells as without (its
/// poses go to the operations as world TCP poses and come back to the base frame within
/// rounding).
#[test]
fn the_workspace_stays_in_the_base_frame() {
    use tlpm_core::workspace::{WorkspaceParams, sample};
    let params = WorkspaceParams { resolution: 16, ..Default::default() };
    let plain = sample(&Geometry::default(), &params);
    for seed in [2, 5] {
        let framed = sample(&framed(seed), &params);
        assert_eq!(framed.reachable_volume_m3, plain.reachable_volume_m3, "seed {seed}");
        assert_eq!(framed.usable_volume_m3, plain.usable_volume_m3, "seed {seed}");
    }
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 24, ..Default::default() })]

    /// The class of the `--modes` bug (a path that reached a kernel around the frames): every
    /// op with every option it takes, through [`Connection::run_with`] (the road every caller
    /// uses), on random frames, equals the same op and option in the base frame: the same
    /// inputs, statuses and mechanism measures to rounding, and poses mapped by the frames.
    #[test]
    fn every_op_and_option_honours_random_frames(seed in 1u64..1_000_000, pose_seed in 1u64..1_000) {
        let g = framed(seed);
        let plain = Geometry::default();
        let p = sample_poses(N, pose_seed, 120.0, 0.3);
        let world: Vec<Pose> = p.iter().map(|p| g.frames().world_tcp_pose(p)).collect();
        let (w, base) = (pose_columns(&world), pose_columns(&p));
        let (mut in_world, mut in_base) = (Local::new(g.clone()), Local::new(plain.clone()));
        let close = |x: f64, y: f64| (x.is_nan() && y.is_nan()) || (x - y).abs() <= 1e-7 * (1.0 + y.abs());
        let mut ik = Vec::new();
        in_base.run_vec(Kernel::Ik, N, &base, &mut ik).unwrap();
        let inputs = ik[..6 * N].to_vec();
        for k in Kernel::ALL {
            for opts in Options::each().filter(|o| k.accepts(o)) {
                let (wi, bi) = match k {
                    Kernel::Ik | Kernel::Jacobian | Kernel::Check => (w.clone(), base.clone()),
                    Kernel::FkAll => (inputs.clone(), inputs.clone()),
                    Kernel::FkTrack => ([&inputs[..], &w].concat(), [&inputs[..], &base].concat()),
                };
                let (mut a, mut b) = (Vec::new(), Vec::new());
                in_world.run_vec_with(k, &opts, N, &wi, &mut a).unwrap();
                in_base.run_vec_with(k, &opts, N, &bi, &mut b).unwrap();
                // The base frame's poses taken to the world frame, the rest as it is.
                let (pose_rows, first_other) = match k {
                    Kernel::FkAll => (16 * N, 7 * 16 * N),
                    Kernel::FkTrack => (N, 7 * N),
                    _ => (0, 0),
                };
                for r in 0..pose_rows {
                    let bp: [f64; 7] = std::array::from_fn(|c| b[c * pose_rows + r]);
                    if bp.iter().all(|v| v.is_finite()) {
                        let wp = g.frames().world_from_platform(&bp);
                        for c in 0..7 {
                            b[c * pose_rows + r] = wp[c];
                        }
                    }
                }
                // The Jacobian's matrix is frame-dependent (its own test checks it).
                let from = if k == Kernel::Jacobian { 36 * N } else { 0 };
                for i in from..a.len() {
                    let (x, y) = (a[i], b[i]);
                    if i < first_other && pose_rows > 0 {
                        // Quaternion signs: compare poses up to q ~ -q below.
                        continue;
                    }
                    proptest::prop_assert!(close(x, y), "{:?} {:?} value {}: {} vs {}", k, opts, i, x, y);
                }
                for r in 0..pose_rows {
                    let pa: Vec<f64> = (0..7).map(|c| a[c * pose_rows + r]).collect();
                    let pb: Vec<f64> = (0..7).map(|c| b[c * pose_rows + r]).collect();
                    if pa.iter().chain(&pb).any(|v| !v.is_finite()) {
                        proptest::prop_assert_eq!(pa.iter().all(|v| v.is_finite()), pb.iter().all(|v| v.is_finite()));
                        continue;
                    }
                    let dot: f64 = (3..7).map(|c| pa[c] * pb[c]).sum();
                    proptest::prop_assert!((0..3).all(|c| close(pa[c], pb[c])) && 1.0 - dot.abs() < 1e-10,
                        "{:?} pose row {}: {:?} vs {:?}", k, r, pa, pb);
                }
            }
        }
    }
}
