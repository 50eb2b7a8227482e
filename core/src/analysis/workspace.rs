//! Workspace analysis (model.md §8): reachable and usable position workspace on a grid, plane
//! maps of conditioning and interference margins, and the global conditioning index.
//!
//! Reachable: every `l_i ∈ [l_min, l_max]` on the up branch (`z > -h`). Usable, for a set of
//! orientations (one stated orientation, or a set of tilts): reachable, and for **every**
//! orientation of the set the orientation is reachable by every limb, the rotary inputs are
//! within range, `κ(J_dir)` and `κ(orientation block)` are at most `kappa_max`, and there is no
//! interference.
//!
//! The kinematics come from a [`Connection`]: [`Local`] runs the batch kernels in process, and
//! the client crates run the same requests through a `tlpm-server`. All see the response
//! layout of the service (columns, then the status as a float), so the analysis is written
//! once and gives the same answer either way.

use crate::conn::{Connection, Local};
use crate::frame::{FrameMap, map_pose_columns};
use crate::geometry::Geometry;
use crate::status::Status;
use nalgebra::{UnitQuaternion, Vector3};

/// A regular grid of cell centres over an axis-aligned box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Grid {
    /// `[[x_min, x_max], [y_min, y_max], [z_min, z_max]]` in mm.
    pub bounds: [[f64; 2]; 3],
    /// Cells per axis.
    pub n: [usize; 3],
}

impl Grid {
    /// `resolution³` cells over [`bounding_box`] of `g`.
    pub fn cube(g: &Geometry, resolution: usize) -> Grid {
        Grid { bounds: bounding_box(g), n: [resolution.max(1); 3] }
    }

    /// Cell size per axis in mm.
    pub fn step(&self) -> [f64; 3] {
        [0, 1, 2].map(|k| (self.bounds[k][1] - self.bounds[k][0]) / self.n[k] as f64)
    }

    /// The centre of cell `i` along axis `k`.
    pub fn coord(&self, k: usize, i: usize) -> f64 {
        self.bounds[k][0] + (i as f64 + 0.5) * self.step()[k]
    }

    /// Number of cells.
    pub fn len(&self) -> usize {
        self.n[0] * self.n[1] * self.n[2]
    }

    /// Whether the grid has no cells.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Linear index of cell `(ix, iy, iz)` (x fastest).
    pub fn index(&self, ix: usize, iy: usize, iz: usize) -> usize {
        (iz * self.n[1] + iy) * self.n[0] + ix
    }

    /// Volume of one cell in mm³.
    pub fn cell_volume_mm3(&self) -> f64 {
        self.step().iter().product()
    }
}

/// The axis-aligned box that holds the reachable set: the intersection of the boxes around
/// the three balls `|p - q_i| ≤ l_i0 + l_max`, and `z` above the lowest base point.
pub fn bounding_box(g: &Geometry) -> [[f64; 2]; 3] {
    let q = g.base_points();
    let rmax = g.l0().map(|l0| l0 + g.params().l_max);
    let mut b = [[f64::NEG_INFINITY, f64::INFINITY]; 3];
    for i in 0..3 {
        for k in 0..3 {
            b[k][0] = b[k][0].max(q[i][k] - rmax[i]);
            b[k][1] = b[k][1].min(q[i][k] + rmax[i]);
        }
    }
    let low = g.base_points().iter().map(|q| q[2]).fold(f64::INFINITY, f64::min);
    b[2][0] = b[2][0].max(low);
    b
}

/// The identity and `dirs` tilts of `tilt` rad about horizontal axes at azimuths
/// `2πk/dirs` (the platform normal leans by `tilt` toward every side). `tilt == 0` or
/// `dirs == 0` gives the identity alone.
pub fn tilt_set(tilt: f64, dirs: usize) -> Vec<UnitQuaternion<f64>> {
    let mut out = vec![UnitQuaternion::identity()];
    if tilt != 0.0 {
        for k in 0..dirs {
            let a = std::f64::consts::TAU * k as f64 / dirs as f64;
            out.push(UnitQuaternion::from_scaled_axis(Vector3::new(a.cos(), a.sin(), 0.0) * tilt));
        }
    }
    out
}

/// What to sample.
#[derive(Clone, Debug, PartialEq)]
pub struct WorkspaceParams {
    /// Grid points per axis over the bounding box of the reachable set.
    pub resolution: usize,
    /// Platform orientations that must all be usable (at least one).
    pub orientations: Vec<UnitQuaternion<f64>>,
    /// Largest condition number of `J_dir` and of the orientation block that counts as usable.
    pub kappa_max: f64,
    /// Keep the per-cell classification ([`WorkspaceReport::cells`]) for pictures and CSV.
    pub keep_cells: bool,
}

/// The default resolution: 100 cells per axis (10⁶ cells; the reachable volume then agrees
/// with a Monte Carlo estimate within 1 %).
pub const DEFAULT_RESOLUTION: usize = 100;

impl Default for WorkspaceParams {
    fn default() -> Self {
        WorkspaceParams {
            resolution: DEFAULT_RESOLUTION,
            orientations: vec![UnitQuaternion::identity()],
            kappa_max: 100.0,
            keep_cells: false,
        }
    }
}

/// Per-cell classification bits of [`Cells::class`].
pub mod class {
    /// Every stroke within range, up branch.
    pub const REACHABLE: u8 = 1;
    /// Reachable and passing every criterion for every orientation.
    pub const USABLE: u8 = 2;
    /// Some orientation of the set is unreachable by some limb.
    pub const UNREACHABLE: u8 = 4;
    /// Some rotary input is out of range.
    pub const ANGLE_RANGE: u8 = 8;
    /// Some condition number exceeds the bound (or is singular / not finite).
    pub const CONDITIONING: u8 = 16;
    /// Some orientation interferes.
    pub const INTERFERENCE: u8 = 32;
}

/// Per-cell results of a sample (x fastest, see [`Grid::index`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Cells {
    /// [`class`] bits per cell.
    pub class: Vec<u8>,
    /// `κ(J_dir)` per cell (NaN where not reachable).
    pub kappa_jdir: Vec<f64>,
    /// The largest `κ(orientation block)` over the orientation set (NaN where not reachable).
    pub kappa_orient: Vec<f64>,
}

/// Volumes, bounds and what each criterion removed.
#[derive(Clone, Debug, PartialEq)]
pub struct WorkspaceReport {
    /// The sampled grid.
    pub grid: Grid,
    /// Reachable volume in m³.
    pub reachable_volume_m3: f64,
    /// Usable volume in m³.
    pub usable_volume_m3: f64,
    /// Bounds `[[x_min, x_max], [y_min, y_max], [z_min, z_max]]` of the reachable cell
    /// centres (mm; NaN when there are none).
    pub reachable_bounds_mm: [[f64; 2]; 3],
    /// Bounds of the usable cell centres (NaN when there are none).
    pub usable_bounds_mm: [[f64; 2]; 3],
    /// Global conditioning index: mean of `1/κ(J_dir)` over the usable cells.
    pub gci: f64,
    /// Mean of `1/κ(orientation block)` over the usable cells and the orientation set.
    pub gci_orient: f64,
    /// Position accuracy index ([`accuracy_indices`], mm per unit input error, the worst of
    /// the orientation set at each cell): `[mean, worst]` over the usable cells.
    pub accuracy_position: [f64; 2],
    /// Orientation accuracy index (deg per unit input error): `[mean, worst]`.
    pub accuracy_orientation: [f64; 2],
    /// Grid cells evaluated.
    pub points: usize,
    /// Reachable cells.
    pub reachable_points: usize,
    /// Usable cells.
    pub usable_points: usize,
    /// Reachable cells failing each criterion, [`class`] order: orientation unreachable,
    /// rotary range, conditioning, interference (a cell can fail several).
    pub removed: [usize; 4],
    /// Reachable cells failing only that criterion.
    pub removed_only: [usize; 4],
    /// Volume of one grid cell in mm³.
    pub cell_volume_mm3: f64,
    /// Per-cell classification, when asked for.
    pub cells: Option<Cells>,
}

/// Names of the criteria in [`WorkspaceReport::removed`].
pub const CRITERIA: [&str; 4] = ["orientation_unreachable", "rotary_range", "conditioning", "interference"];

fn empty_bounds() -> [[f64; 2]; 3] {
    [[f64::INFINITY, f64::NEG_INFINITY]; 3]
}

fn grow(b: &mut [[f64; 2]; 3], p: [f64; 3]) {
    for k in 0..3 {
        b[k][0] = b[k][0].min(p[k]);
        b[k][1] = b[k][1].max(p[k]);
    }
}

fn finish_bounds(b: &mut [[f64; 2]; 3], count: usize) {
    if count == 0 {
        *b = [[f64::NAN; 2]; 3];
    }
}

/// Reachable (model.md §8): strictly above the base plane (`z > -h` on a level base) and every
/// model stroke `l_i + l_offset_i ∈ [l_min, l_max]` (NaN is not).
fn stroke_reachable(g: &Geometry, p: [f64; 3], l: [f64; 3]) -> bool {
    let (n, d) = g.base_plane();
    n[0] * p[0] + n[1] * p[1] + n[2] * p[2] > d && (0..3).all(|i| g.in_stroke(i, l[i]))
}

/// Largest batch [`sample_with`] sends in one call (the service's batch limit).
pub const CHUNK: usize = 65_536;

/// Fills SoA pose columns for positions `pos` (3 columns of `n`) at orientation `q`.
/// The poses of the platform points `pos` (3 columns of `n`) at orientation `q` in the base
/// frame, as SoA columns for the operations: turned into world TCP poses when the geometry has
/// frames, so that the operations (which take the TCP in the world frame) compute at them. The
/// workspace stays the base frame's.
fn poses_at(pos: &[f64], n: usize, q: &UnitQuaternion<f64>, frames: &FrameMap, out: &mut Vec<f64>) {
    out.clear();
    out.extend_from_slice(&pos[..3 * n]);
    let q = q.quaternion();
    for v in [q.w, q.i, q.j, q.k] {
        out.extend(std::iter::repeat_n(v, n));
    }
    if !frames.is_identity() {
        map_pose_columns(out, n, 0..n, |p| frames.world_from_platform(p));
    }
}

/// Samples the workspace in process (see [`sample_with`]).
///
/// ```
/// use tlpm_core::{Geometry, workspace::{sample, WorkspaceParams}};
/// let r = sample(&Geometry::default(), &WorkspaceParams { resolution: 20, ..Default::default() });
/// assert!(r.reachable_volume_m3 > 0.0 && r.usable_volume_m3 <= r.reachable_volume_m3);
/// ```
pub fn sample(g: &Geometry, params: &WorkspaceParams) -> WorkspaceReport {
    match sample_with(&mut Local::new(g.clone()), params, &mut |_, _| ()) {
        Ok(r) => r,
        Err(e) => match e {},
    }
}

/// Samples the workspace on a `resolution³` grid of cell centres over [`bounding_box`],
/// evaluating through `ev` in batches of at most [`CHUNK`] poses. `progress(done, total)` is
/// called after each batch of cells.
pub fn sample_with<C: Connection + ?Sized>(
    ev: &mut C,
    params: &WorkspaceParams,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<WorkspaceReport, C::Error> {
    let g = ev.geometry().clone();
    let frames = *g.frames();
    let grid = Grid::cube(&g, params.resolution);
    let [nx, ny, nz] = grid.n;
    let slice = nx * ny;
    let slices_per_chunk = (CHUNK / slice).max(1);
    let identity = [UnitQuaternion::identity()];
    let orientations: &[UnitQuaternion<f64>] =
        if params.orientations.is_empty() { &identity } else { &params.orientations };
    let total = grid.len();
    let mut rep = WorkspaceReport {
        grid,
        reachable_volume_m3: 0.0,
        usable_volume_m3: 0.0,
        reachable_bounds_mm: empty_bounds(),
        usable_bounds_mm: empty_bounds(),
        gci: f64::NAN,
        gci_orient: f64::NAN,
        accuracy_position: [f64::NAN; 2],
        accuracy_orientation: [f64::NAN; 2],
        points: total,
        reachable_points: 0,
        usable_points: 0,
        removed: [0; 4],
        removed_only: [0; 4],
        cell_volume_mm3: grid.cell_volume_mm3(),
        cells: params.keep_cells.then(|| Cells {
            class: vec![0; total],
            kappa_jdir: vec![f64::NAN; total],
            kappa_orient: vec![f64::NAN; total],
        }),
    };
    let (mut pos, mut poses, mut out_ik, mut out_jac, mut out_chk) = (vec![], vec![], vec![], vec![], vec![]);
    let (mut reach_pos, mut reach_idx) = (vec![], vec![]);
    let (mut inv_kj_sum, mut inv_ko_sum) = (0.0, 0.0);
    let (mut acc_p, mut acc_o) = ([0.0, f64::NEG_INFINITY], [0.0, f64::NEG_INFINITY]);
    let mut z0 = 0;
    while z0 < nz {
        let z1 = (z0 + slices_per_chunk).min(nz);
        // Cells of slices z0..z1: positions, then IK at the identity (reachability is a matter
        // of position alone).
        let n = (z1 - z0) * slice;
        pos.clear();
        pos.resize(3 * n, 0.0);
        for iz in z0..z1 {
            for iy in 0..ny {
                for ix in 0..nx {
                    let r = (iz - z0) * slice + iy * nx + ix;
                    pos[r] = grid.coord(0, ix);
                    pos[n + r] = grid.coord(1, iy);
                    pos[2 * n + r] = grid.coord(2, iz);
                }
            }
        }
        poses_at(&pos, n, &identity[0], &frames, &mut poses);
        let vi = ev.ik(&poses[..7 * n], n, &mut out_ik)?;
        reach_pos.clear();
        reach_idx.clear();
        for r in 0..n {
            if stroke_reachable(&g, [pos[r], pos[n + r], pos[2 * n + r]], vi.l.map(|l| l[r])) {
                reach_idx.push(z0 * slice + r);
            }
        }
        let m = reach_idx.len();
        for k in 0..3 {
            reach_pos.extend(reach_idx.iter().map(|&i| pos[k * n + i - z0 * slice]));
        }
        // Every orientation of the set at the reachable cells.
        let mut fails = vec![0u8; m];
        let mut kj = vec![f64::NAN; m];
        let mut ko_max = vec![f64::NEG_INFINITY; m];
        let mut ko_inv_sum = vec![0.0; m];
        let mut acc = vec![[f64::NEG_INFINITY; 2]; m];
        if m > 0 {
            for q in orientations {
                poses_at(&reach_pos, m, q, &frames, &mut poses);
                let vj = ev.jacobian(&poses[..7 * m], m, &mut out_jac)?;
                let vc = ev.check(&poses[..7 * m], m, &mut out_chk)?;
                for r in 0..m {
                    let st = vj.status(r);
                    let k_j = vj.cond_jdir[r];
                    let k_o = vj.cond_orient[r];
                    let interf = vc.status(r).contains(Status::INTERFERENCE);
                    let mut f = 0;
                    if st.contains(Status::UNREACHABLE) {
                        f |= class::UNREACHABLE;
                    }
                    if st.contains(Status::ANGLE_OUT_OF_RANGE) {
                        f |= class::ANGLE_RANGE;
                    }
                    if !(k_j <= params.kappa_max && k_o <= params.kappa_max) {
                        f |= class::CONDITIONING;
                    }
                    if interf {
                        f |= class::INTERFERENCE;
                    }
                    fails[r] |= f;
                    kj[r] = k_j;
                    ko_max[r] = if k_o.is_nan() || ko_max[r].is_nan() { f64::NAN } else { ko_max[r].max(k_o) };
                    ko_inv_sum[r] += 1.0 / k_o;
                    let jr = vj.j_row_major(r);
                    let (ap, ao) = accuracy_indices(&jr);
                    acc[r] = [acc[r][0].max(ap), acc[r][1].max(ao)];
                }
            }
        }
        for r in 0..m {
            let idx = reach_idx[r];
            let p = [reach_pos[r], reach_pos[m + r], reach_pos[2 * m + r]];
            rep.reachable_points += 1;
            grow(&mut rep.reachable_bounds_mm, p);
            let f = fails[r];
            for (c, bit) in [class::UNREACHABLE, class::ANGLE_RANGE, class::CONDITIONING, class::INTERFERENCE]
                .into_iter()
                .enumerate()
            {
                rep.removed[c] += (f & bit != 0) as usize;
                rep.removed_only[c] += (f == bit) as usize;
            }
            let mut cl = class::REACHABLE | f;
            if f == 0 {
                cl |= class::USABLE;
                rep.usable_points += 1;
                inv_kj_sum += 1.0 / kj[r];
                inv_ko_sum += ko_inv_sum[r] / orientations.len() as f64;
                acc_p = [acc_p[0] + acc[r][0], acc_p[1].max(acc[r][0])];
                acc_o = [acc_o[0] + acc[r][1], acc_o[1].max(acc[r][1])];
                grow(&mut rep.usable_bounds_mm, p);
            }
            if let Some(cells) = rep.cells.as_mut() {
                cells.class[idx] = cl;
                cells.kappa_jdir[idx] = kj[r];
                cells.kappa_orient[idx] = ko_max[r];
            }
        }
        progress(z1 * slice, total);
        z0 = z1;
    }
    let cell_m3 = rep.cell_volume_mm3 * 1e-9;
    rep.reachable_volume_m3 = rep.reachable_points as f64 * cell_m3;
    rep.usable_volume_m3 = rep.usable_points as f64 * cell_m3;
    if rep.usable_points > 0 {
        rep.gci = inv_kj_sum / rep.usable_points as f64;
        rep.gci_orient = inv_ko_sum / rep.usable_points as f64;
        let n = rep.usable_points as f64;
        rep.accuracy_position = [acc_p[0] / n, acc_p[1]];
        rep.accuracy_orientation = [acc_o[0] / n, acc_o[1]];
    }
    finish_bounds(&mut rep.reachable_bounds_mm, rep.reachable_points);
    finish_bounds(&mut rep.usable_bounds_mm, rep.usable_points);
    Ok(rep)
}

/// The index a [`PlaneMap`] colours by.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MapIndex {
    /// `κ(J_dir)`.
    KappaJdir,
    /// Position accuracy: mm of platform motion per unit input error ([`accuracy_indices`]).
    AccuracyPosition,
    /// Orientation accuracy: degrees of platform rotation per unit input error.
    AccuracyOrientation,
    /// `κ(orientation block)`.
    KappaOrient,
    /// Dexterity `1/κ(J_dir)` (its mean over the usable workspace is the GCI).
    Dexterity,
    /// Smallest margin of the R1 angles `θ_i1` to their open interval, degrees.
    MarginTheta1,
    /// Smallest margin of the R2 angles `θ_i2` to their open interval, degrees.
    MarginTheta2,
    /// Smallest link distance minus the link side `a`, mm (the least of the three below).
    MarginDistance,
    /// Smallest tube–tube distance `D_z` minus `a`, mm.
    MarginDz,
    /// Smallest link–link distance `D_s` (the `L_i3`) minus `a`, mm.
    MarginDs,
    /// Smallest tube–link distance `D_zs` minus `a`, mm.
    MarginDzs,
}

impl MapIndex {
    /// Every index, in the order of [`MapIndex::name`].
    pub const ALL: [MapIndex; 11] = [
        MapIndex::KappaJdir,
        MapIndex::AccuracyPosition,
        MapIndex::AccuracyOrientation,
        MapIndex::KappaOrient,
        MapIndex::Dexterity,
        MapIndex::MarginTheta1,
        MapIndex::MarginTheta2,
        MapIndex::MarginDistance,
        MapIndex::MarginDz,
        MapIndex::MarginDs,
        MapIndex::MarginDzs,
    ];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            MapIndex::KappaJdir => "kappa-jdir",
            MapIndex::AccuracyPosition => "accuracy-position",
            MapIndex::AccuracyOrientation => "accuracy-orientation",
            MapIndex::KappaOrient => "kappa-orient",
            MapIndex::Dexterity => "dexterity",
            MapIndex::MarginTheta1 => "margin-theta1",
            MapIndex::MarginTheta2 => "margin-theta2",
            MapIndex::MarginDistance => "margin-distance",
            MapIndex::MarginDz => "margin-dz",
            MapIndex::MarginDs => "margin-ds",
            MapIndex::MarginDzs => "margin-dzs",
        }
    }

    /// From the command-line name.
    pub fn parse(s: &str) -> Option<MapIndex> {
        MapIndex::ALL.into_iter().find(|i| i.name() == s)
    }

    /// What the value means, with its unit.
    pub fn label(self) -> &'static str {
        match self {
            MapIndex::KappaJdir => "condition number of J_dir",
            MapIndex::AccuracyPosition => "position error per unit input error (mm per mm or deg)",
            MapIndex::AccuracyOrientation => "orientation error per unit input error (deg per mm or deg)",
            MapIndex::KappaOrient => "condition number of the orientation block",
            MapIndex::Dexterity => "dexterity 1/κ(J_dir)",
            MapIndex::MarginTheta1 => "R1 angle margin (deg)",
            MapIndex::MarginTheta2 => "R2 angle margin (deg)",
            MapIndex::MarginDistance => "link distance margin (mm)",
            MapIndex::MarginDz => "tube-tube distance margin D_z - a (mm)",
            MapIndex::MarginDs => "link-link distance margin D_s - a (mm)",
            MapIndex::MarginDzs => "tube-link distance margin D_zs - a (mm)",
        }
    }
}

/// A plane through the workspace: the axis it is normal to and its offset (mm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plane {
    /// 0 (`x = value`, a y–z map), 1 (`y = value`, x–z) or 2 (`z = value`, x–y).
    pub axis: usize,
    /// The offset along `axis`, mm.
    pub value: f64,
}

impl Plane {
    /// The two in-plane axes `(horizontal, vertical)`.
    pub fn axes(&self) -> (usize, usize) {
        match self.axis {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        }
    }
}

/// A cell of a [`PlaneMap`]: `(horizontal, vertical)` indices.
pub type Cell = (usize, usize);

/// One plane of the workspace at one orientation, `n × n` cells, every index per cell.
#[derive(Clone, Debug, PartialEq)]
pub struct PlaneMap {
    /// The plane.
    pub plane: Plane,
    /// Cells per in-plane axis.
    pub n: usize,
    /// `[[h_min, h_max], [v_min, v_max]]` of the in-plane axes, mm.
    pub bounds: [[f64; 2]; 2],
    /// Per cell (horizontal index fastest): reachable.
    pub reachable: Vec<bool>,
    /// Per cell: usable at this orientation.
    pub usable: Vec<bool>,
    /// Per cell, the values of [`MapIndex::ALL`] (NaN where not computable).
    pub values: [Vec<f64>; 11],
    /// Per cell, `det D` (orientation direct singularity where it changes sign).
    pub det_d: Vec<f64>,
    /// Per cell, `det B` (inverse singularity where it changes sign).
    pub det_b: Vec<f64>,
    /// Per cell, the status of the Jacobian and check evaluations combined.
    pub status: Vec<u32>,
    /// Mean `1/κ(J_dir)` over the usable cells of the plane.
    pub gci: f64,
}

impl PlaneMap {
    /// The centre of cell `i` along in-plane axis `a` (0 horizontal, 1 vertical).
    pub fn coord(&self, a: usize, i: usize) -> f64 {
        let b = self.bounds[a];
        b[0] + (i as f64 + 0.5) * (b[1] - b[0]) / self.n as f64
    }

    /// The values of `index`.
    pub fn values_of(&self, index: MapIndex) -> &[f64] {
        let k = MapIndex::ALL.iter().position(|&i| i == index).expect("every index is in ALL");
        &self.values[k]
    }

    /// The orientation and inverse singular curves, as the cells `(horizontal, vertical)` that
    /// have a neighbour (right or up) across the curve.
    ///
    /// Orientation singular (`det D = 0`): `det D` changes sign between the two cells and the
    /// smaller of the two magnitudes is under 5 % of the plane's largest (a jump of the IK
    /// branch flips the sign without passing through zero, and is not a singularity). Inverse
    /// singular (`b_i = 0`, where the two IK branches meet): `det B` is finite in one cell and
    /// not in the other, the edge of the orientation's reachability, or changes sign.
    pub fn singular_cells(&self) -> (Vec<Cell>, Vec<Cell>) {
        let n = self.n;
        let dmax = self.det_d.iter().filter(|v| v.is_finite()).fold(0.0f64, |a, &b| a.max(b.abs()));
        let crossing = |a: usize, b: usize| {
            let (x, y) = (self.det_d[a], self.det_d[b]);
            x.is_finite() && y.is_finite() && x.signum() != y.signum() && x.abs().min(y.abs()) < 0.05 * dmax
        };
        let edge = |a: usize, b: usize| {
            let (x, y) = (self.det_b[a], self.det_b[b]);
            if x.is_finite() && y.is_finite() { x.signum() != y.signum() } else { x.is_finite() != y.is_finite() }
        };
        let (mut orient, mut inverse) = (vec![], vec![]);
        for j in 0..n {
            for i in 0..n {
                let a = j * n + i;
                let nb = [(i + 1 < n).then_some(a + 1), (j + 1 < n).then_some(a + n)];
                if nb.iter().flatten().any(|&b| crossing(a, b)) {
                    orient.push((i, j));
                }
                if nb.iter().flatten().any(|&b| edge(a, b)) {
                    inverse.push((i, j));
                }
            }
        }
        (orient, inverse)
    }
}

/// Accuracy indices of a forward Jacobian `J` (row-major 6 × 6 at `j[0..36]`, input rates
/// `l̇` mm, `φ̇` rad → twist `ṗ` mm, `ω` rad): `(position, orientation)`, the largest singular
/// value of `J`'s position rows and of its orientation rows, with the inputs in mm and
/// degrees and the rotation in degrees: how far the platform moves (mm, deg) per unit input
/// error (1 mm or 1°, in the worst combination). NaN where `J` is not finite.
pub fn accuracy_indices(j: &[f64]) -> (f64, f64) {
    let d = std::f64::consts::PI / 180.0;
    let block = |rows: usize, row_scale: f64| {
        let m = nalgebra::SMatrix::<f64, 3, 6>::from_fn(|r, c| {
            j[(rows + r) * 6 + c] * row_scale * if c >= 3 { d } else { 1.0 }
        });
        if !m.iter().all(|x| x.is_finite()) {
            return f64::NAN;
        }
        let mmt = m * m.transpose();
        mmt.symmetric_eigenvalues().iter().cloned().fold(0.0f64, f64::max).sqrt()
    };
    (block(0, 1.0), block(3, 1.0 / d))
}

fn interval_margin(x: f64, lo: f64, hi: f64) -> f64 {
    (x - lo).min(hi - x)
}

/// Maps the plane `plane` at orientation `q` on `n × n` cells over the bounding box's extent
/// in the two in-plane axes, evaluating through `ev`.
pub fn map_plane<C: Connection + ?Sized>(
    ev: &mut C,
    plane: Plane,
    n: usize,
    q: &UnitQuaternion<f64>,
    kappa_max: f64,
) -> Result<PlaneMap, C::Error> {
    let g = ev.geometry().clone();
    let frames = *g.frames();
    let gp = g.params();
    let bb = bounding_box(&g);
    let (ha, va) = plane.axes();
    let n = n.max(1);
    let bounds = [bb[ha], bb[va]];
    let total = n * n;
    let mut map = PlaneMap {
        plane,
        n,
        bounds,
        reachable: vec![false; total],
        usable: vec![false; total],
        values: std::array::from_fn(|_| vec![f64::NAN; total]),
        det_d: vec![f64::NAN; total],
        det_b: vec![f64::NAN; total],
        status: vec![0; total],
        gci: f64::NAN,
    };
    let coord = |a: usize, i: usize| bounds[a][0] + (i as f64 + 0.5) * (bounds[a][1] - bounds[a][0]) / n as f64;
    let (mut poses, mut out_ik, mut out_jac, mut out_chk) = (vec![], vec![], vec![], vec![]);
    let (mut sum, mut count) = (0.0, 0usize);
    let rows_per_chunk = (CHUNK / n).max(1);
    let mut j0 = 0;
    while j0 < n {
        let j1 = (j0 + rows_per_chunk).min(n);
        let m = (j1 - j0) * n;
        let mut pos = vec![0.0; 3 * m];
        for j in j0..j1 {
            for i in 0..n {
                let r = (j - j0) * n + i;
                pos[plane.axis * m + r] = plane.value;
                pos[ha * m + r] = coord(0, i);
                pos[va * m + r] = coord(1, j);
            }
        }
        poses_at(&pos, m, q, &frames, &mut poses);
        let vi = ev.ik(&poses[..7 * m], m, &mut out_ik)?;
        let vj = ev.jacobian(&poses[..7 * m], m, &mut out_jac)?;
        let vc = ev.check(&poses[..7 * m], m, &mut out_chk)?;
        for r in 0..m {
            let c = j0 * n + r;
            let reachable = stroke_reachable(&g, [pos[r], pos[m + r], pos[2 * m + r]], vi.l.map(|l| l[r]));
            let (st_j, st_c) = (vj.status(r), vc.status(r));
            let (kj, ko) = (vj.cond_jdir[r], vj.cond_orient[r]);
            let usable = reachable
                && !st_j.intersects(Status(Status::UNREACHABLE.0 | Status::ANGLE_OUT_OF_RANGE.0))
                && kj <= kappa_max
                && ko <= kappa_max
                && !st_c.contains(Status::INTERFERENCE);
            let th1 = (0..3)
                .map(|i| interval_margin(vc.theta1[i][r], gp.theta1_min, gp.theta1_max))
                .fold(f64::INFINITY, f64::min);
            let th2 = (0..3)
                .map(|i| interval_margin(vc.theta2[i][r], gp.theta2_min, gp.theta2_max))
                .fold(f64::INFINITY, f64::min);
            let least = |d: [&[f64]; 3]| d.iter().map(|l| l[r]).fold(f64::INFINITY, f64::min) - gp.a;
            let (dz, ds, dzs) = (least(vc.dz), least(vc.ds), least(vc.dzs));
            let dist = dz.min(ds).min(dzs);
            let nan_if = |v: f64| if v.is_finite() { v } else { f64::NAN };
            let jr = vj.j_row_major(r);
            let (ap, ao) = accuracy_indices(&jr);
            let vals = [
                kj,
                ap,
                ao,
                ko,
                1.0 / kj,
                nan_if(th1.to_degrees()),
                nan_if(th2.to_degrees()),
                nan_if(dist),
                nan_if(dz),
                nan_if(ds),
                nan_if(dzs),
            ];
            for (k, v) in vals.into_iter().enumerate() {
                map.values[k][c] = v;
            }
            map.reachable[c] = reachable;
            map.usable[c] = usable;
            map.det_d[c] = vj.det_d[r];
            map.det_b[c] = vj.det_b[r];
            map.status[c] = st_j.0 | st_c.0;
            if usable {
                sum += 1.0 / kj;
                count += 1;
            }
        }
        j0 = j1;
    }
    if count > 0 {
        map.gci = sum / count as f64;
    }
    Ok(map)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::Pose;
    use crate::sample::SplitMix;

    /// A non-symmetric geometry (`α1, α2 ≠ π/2`, rotated platform azimuths): the parameters of
    /// the `alt` reference vectors, for tests that must not lean on the default's symmetry.
    fn alt_geometry() -> crate::Geometry {
        let d = |x: f64| x.to_radians();
        // The limits, link sizes and modes are the defaults'.
        crate::Geometry::new(crate::GeometryParams {
            l_base: [250.0; 3],
            h: [520.0; 3],
            eta2: [d(20.0), d(140.0), d(260.0)],
            alpha1: [d(80.0); 3],
            alpha2: [d(100.0); 3],
            beta2: [d(35.0); 3],
            l_min: -120.0,
            l_max: 200.0,
            ..crate::GeometryParams::default()
        })
        .expect("a valid geometry")
    }

    /// Monte Carlo over the bounding box, testing the stroke condition directly from
    /// `|p - q_i|` (no kernel involved): `(volume m³, standard error m³)`.
    fn monte_carlo_reachable(g: &Geometry, samples: usize, seed: u64) -> (f64, f64) {
        let bb = bounding_box(g);
        let vol_box: f64 = (0..3).map(|k| bb[k][1] - bb[k][0]).product::<f64>() * 1e-9;
        let mut rng = SplitMix(seed);
        let mut hit = 0usize;
        for _ in 0..samples {
            let p = [0, 1, 2].map(|k| rng.uniform(bb[k][0], bb[k][1]));
            let ok = (0..3).all(|i| {
                let q = g.base_points()[i];
                let rho = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
                let l = rho - g.l0()[i];
                l >= g.params().l_min && l <= g.params().l_max
            });
            hit += ok as usize;
        }
        let f = hit as f64 / samples as f64;
        (f * vol_box, (f * (1.0 - f) / samples as f64).sqrt() * vol_box)
    }

    #[test]
    fn default_resolution_reachable_volume_agrees_with_monte_carlo_within_one_percent() {
        for g in [Geometry::default(), alt_geometry()] {
            let rep = sample(&g, &WorkspaceParams::default());
            let (mc, se) = monte_carlo_reachable(&g, 4_000_000, 11);
            let rel = (rep.reachable_volume_m3 - mc).abs() / mc;
            assert!(se / mc < 0.002, "Monte Carlo too coarse: {se} of {mc}");
            assert!(rel < 0.01, "grid {} m³ vs Monte Carlo {mc} m³ ({rel})", rep.reachable_volume_m3);
            assert!(rep.usable_points > 0 && rep.usable_points < rep.reachable_points);
            assert!(rep.gci > 0.0 && rep.gci <= 1.0);
        }
    }

    /// The per-pose API on the same grid, written independently of [`sample_with`].
    fn per_pose_grid(g: &Geometry, resolution: usize, qs: &[UnitQuaternion<f64>], kmax: f64) -> (usize, usize, f64) {
        let grid = Grid::cube(g, resolution);
        let (mut reach, mut usable, mut sum) = (0, 0, 0.0);
        for iz in 0..resolution {
            for iy in 0..resolution {
                for ix in 0..resolution {
                    let p = Vector3::new(grid.coord(0, ix), grid.coord(1, iy), grid.coord(2, iz));
                    let l = g.ik(&Pose::new(p, UnitQuaternion::identity())).inputs.l;
                    if !(stroke_reachable(g, [p.x, p.y, p.z], l)) {
                        continue;
                    }
                    reach += 1;
                    let mut ok = true;
                    let mut kj = 0.0;
                    for q in qs {
                        let pose = Pose::new(p, *q);
                        let j = g.jacobian(&pose);
                        let c = g.check(&pose);
                        kj = j.cond_jdir;
                        ok &= !j.status.contains(Status::UNREACHABLE)
                            && !j.status.contains(Status::ANGLE_OUT_OF_RANGE)
                            && j.cond_jdir <= kmax
                            && j.cond_orient <= kmax
                            && c.angle_ok
                            && c.distance_ok;
                    }
                    if ok {
                        usable += 1;
                        sum += 1.0 / kj;
                    }
                }
            }
        }
        (reach, usable, sum / usable as f64)
    }

    #[test]
    fn the_batch_sample_equals_the_per_pose_classification_cell_by_cell_totals() {
        let g = Geometry::default();
        let qs = tilt_set(10f64.to_radians(), 4);
        let params = WorkspaceParams { resolution: 24, orientations: qs.clone(), kappa_max: 20.0, keep_cells: true };
        let rep = sample(&g, &params);
        let (reach, usable, gci) = per_pose_grid(&g, 24, &qs, 20.0);
        assert_eq!(rep.reachable_points, reach);
        assert_eq!(rep.usable_points, usable);
        assert!((rep.gci - gci).abs() <= 1e-12 * gci, "{} vs {gci}", rep.gci);
        let cells = rep.cells.unwrap();
        assert_eq!(cells.class.iter().filter(|&&c| c & class::USABLE != 0).count(), usable);
        // Tilts only remove cells.
        let one = sample(&g, &WorkspaceParams { resolution: 24, kappa_max: 20.0, ..Default::default() });
        assert_eq!(one.reachable_points, rep.reachable_points);
        assert!(one.usable_points > rep.usable_points);
    }

    #[test]
    fn usable_volume_and_gci_agree_with_a_per_pose_monte_carlo() {
        let g = Geometry::default();
        let rep = sample(&g, &WorkspaceParams::default());
        let bb = bounding_box(&g);
        let vol_box: f64 = (0..3).map(|k| bb[k][1] - bb[k][0]).product::<f64>() * 1e-9;
        let mut rng = SplitMix(5);
        let (mut hit, mut sum, total) = (0usize, 0.0, 200_000usize);
        for _ in 0..total {
            let p = Vector3::new(
                rng.uniform(bb[0][0], bb[0][1]),
                rng.uniform(bb[1][0], bb[1][1]),
                rng.uniform(bb[2][0], bb[2][1]),
            );
            let pose = Pose::new(p, UnitQuaternion::identity());
            let ik = g.ik(&pose);
            let reach = stroke_reachable(&g, [p.x, p.y, p.z], ik.inputs.l);
            let j = g.jacobian(&pose);
            let c = g.check(&pose);
            if reach
                && ik.status.is_ok()
                && j.cond_jdir <= 100.0
                && j.cond_orient <= 100.0
                && c.angle_ok
                && c.distance_ok
            {
                hit += 1;
                sum += 1.0 / j.cond_jdir;
            }
        }
        let f = hit as f64 / total as f64;
        let mc = f * vol_box;
        let se = (f * (1.0 - f) / total as f64).sqrt() * vol_box;
        assert!(
            (rep.usable_volume_m3 - mc).abs() < 4.0 * se + 0.01 * mc,
            "grid {} vs MC {mc} ± {se}",
            rep.usable_volume_m3
        );
        let gci = sum / hit as f64;
        assert!((rep.gci - gci).abs() < 0.01 * gci, "grid GCI {} vs MC {gci}", rep.gci);
    }

    #[test]
    fn plane_map_values_equal_the_per_pose_path() {
        let g = alt_geometry();
        let q = UnitQuaternion::from_euler_angles(0.1, -0.05, 0.2);
        let map = map_plane(&mut Local::new(g.clone()), Plane { axis: 1, value: 20.0 }, 30, &q, 100.0).unwrap();
        let gp = g.params();
        for (i, j) in [(3, 4), (15, 15), (20, 25), (29, 0)] {
            let c = j * 30 + i;
            let pose = Pose::new(Vector3::new(map.coord(0, i), 20.0, map.coord(1, j)), q);
            let jac = g.jacobian(&pose);
            let chk = g.check(&pose);
            let same = |a: f64, b: f64| a == b || (a.is_nan() && b.is_nan());
            assert!(same(map.values_of(MapIndex::KappaJdir)[c], jac.cond_jdir));
            assert!(same(map.values_of(MapIndex::KappaOrient)[c], jac.cond_orient));
            assert!(same(map.det_d[c], jac.det_d));
            let m1 =
                chk.theta1.iter().map(|&t| (t - gp.theta1_min).min(gp.theta1_max - t)).fold(f64::INFINITY, f64::min);
            assert!(same(
                map.values_of(MapIndex::MarginTheta1)[c],
                if m1.is_finite() { m1.to_degrees() } else { f64::NAN }
            ));
            let dmin = chk.dz.iter().chain(&chk.ds).chain(&chk.dzs).fold(f64::INFINITY, |a, &b| a.min(b));
            let md = map.values_of(MapIndex::MarginDistance)[c];
            assert!(same(md, if dmin.is_finite() { dmin - gp.a } else { f64::NAN }));
            let ds_min = chk.ds.iter().fold(f64::INFINITY, |a, &b| a.min(b));
            let got = map.values_of(MapIndex::MarginDs)[c];
            assert!(same(got, if ds_min.is_finite() { ds_min - gp.a } else { f64::NAN }));
            assert_eq!(map.usable[c] && map.reachable[c], map.usable[c]);
        }
        assert!(map.reachable.iter().any(|&r| r) && map.usable.iter().any(|&u| u));
        assert!(map.gci > 0.0 && map.gci <= 1.0);
    }

    #[test]
    fn a_tilted_plane_shows_an_orientation_singular_curve() {
        let g = Geometry::default();
        let q = UnitQuaternion::from_scaled_axis(Vector3::new(0.0, 0.6, 0.0));
        let map = map_plane(&mut Local::new(g.clone()), Plane { axis: 1, value: 0.0 }, 60, &q, 100.0).unwrap();
        let (orient, _) = map.singular_cells();
        assert!(!orient.is_empty(), "no orientation singular curve at a 34° tilt");
        // On the non-symmetric geometry a tilt about x leaves the orientation unreachable in
        // part of the plane: an inverse-singular edge.
        let steep = UnitQuaternion::from_scaled_axis(Vector3::new(0.6, 0.0, 0.0));
        let alt = alt_geometry();
        let edge = map_plane(&mut Local::new(alt.clone()), Plane { axis: 1, value: 0.0 }, 60, &steep, 100.0).unwrap();
        let (_, inverse) = edge.singular_cells();
        assert!(!inverse.is_empty(), "no edge of the orientation's reachability of the alt geometry at 34° about x");
        for &(i, j) in &inverse {
            let c = j * 60 + i;
            let nb = [c + 1, c + 60].map(|b| edge.det_b.get(b).copied().unwrap_or(0.0));
            assert!(edge.det_b[c].is_nan() || nb.iter().any(|v| v.is_nan()));
        }
        // Independently: somewhere along the orientation curve, a fine search along the line
        // between the two cells finds |det D| near zero with the per-pose Jacobian.
        let g = Geometry::default();
        let mut best = f64::INFINITY;
        for &(i, j) in orient.iter().take(20) {
            let a = Vector3::new(map.coord(0, i), 0.0, map.coord(1, j));
            for b in [
                Vector3::new(map.coord(0, i + 1), 0.0, map.coord(1, j)),
                Vector3::new(map.coord(0, i), 0.0, map.coord(1, j + 1)),
            ] {
                for t in 0..=100 {
                    let p = a + (b - a) * (t as f64 / 100.0);
                    best = best.min(g.jacobian(&Pose::new(p, q)).det_d.abs());
                }
            }
        }
        assert!(best < 1e-3, "closest |det D| along the curve: {best}");
    }
}
