use tlpm_core::Geometry;
use tlpm_core::calib::CalOptions;
use tlpm_core::calib::plan::random_usable_poses;
use tlpm_core::calib::tracker::{Probe, ResidualKind, Target, TrackerOptions, calibrate_tracker, simulate_tracker};
fn main() {
    let truth_s = include_str!("../../examples/calibration/truth.toml");
    let mut p = Geometry::from_toml_str(truth_s).unwrap().params().clone();
    p.frames = tlpm_core::sample::sample_frames(5);
    let truth = Geometry::new(p).unwrap();
    let drawing = [("t1", [80.0, 0.0, 25.0]), ("t2", [-40.0, 69.3, 25.0]), ("t3", [-40.0, -69.3, 30.0])]
        .map(|(n, p)| Target { name: n.into(), position: p });
    let tt: Vec<Target> =
        drawing.iter().map(|t| Target { name: t.name.clone(), position: t.position.map(|v| v + 0.29) }).collect();
    let n: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(10000);
    let kind = std::env::args().nth(2).unwrap_or("targets".into());
    let poses = random_usable_poses(&truth, n, 0.5, 6);
    let (probe, tp, res) = match kind.as_str() {
        "targets" => (Probe::Targets(drawing.to_vec()), Probe::Targets(tt), ResidualKind::Forward),
        "inverse" => (Probe::Pose, Probe::Pose, ResidualKind::Inverse),
        _ => (Probe::Pose, Probe::Pose, ResidualKind::Forward),
    };
    let meas = simulate_tracker(&truth, &tp, &poses, 0.01, 0.001, 7);
    let t = std::time::Instant::now();
    let cal = calibrate_tracker(
        &Geometry::default(),
        &probe,
        &meas,
        &TrackerOptions { cal: CalOptions::default(), residual: res },
    )
    .unwrap();
    println!("{} rows {} it {:?} in {:?}", cal.rows_used, cal.iterations, cal.rms_after, t.elapsed());
}
