//! PNG pictures of the analysis commands, drawn with plotters on its bitmap backend. Text uses
//! DejaVu Sans embedded in the binary (the `dejavu` crate), so no system font is needed.

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use std::path::Path;
use std::sync::Once;
use tlpm_core::workspace::{MapIndex, PlaneMap, WorkspaceReport, class};
use tlpm_core::{Geometry, Pose};

/// Why a picture could not be written.
pub type PlotError = Box<dyn std::error::Error + Send + Sync>;

const FONT: &str = "sans-serif";

/// Registers the embedded font under plotters' `sans-serif` (once per process).
fn init_fonts() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // The embedded file is a valid TrueType font; a failure here would show as
            // missing text, never as a crash.
            let _ = plotters::style::register_font(FONT, style, dejavu::sans::regular());
        }
    });
}

fn err<E: std::fmt::Display>(e: E) -> PlotError {
    e.to_string().into()
}

/// Colour of a cell that is reachable but not usable, by the first criterion it fails.
fn reason_colour(cl: u8) -> RGBColor {
    if cl & class::UNREACHABLE != 0 {
        RGBColor(244, 178, 178)
    } else if cl & class::ANGLE_RANGE != 0 {
        RGBColor(247, 205, 160)
    } else if cl & class::CONDITIONING != 0 {
        RGBColor(214, 190, 235)
    } else {
        RGBColor(178, 205, 240)
    }
}

fn viridis(t: f64) -> RGBColor {
    ViridisRGB.get_color(t.clamp(0.0, 1.0) as f32)
}

/// The workspace: a 3-D view of the reachable and usable cells' surfaces, and `slices`
/// z-slices coloured by class (usable cells by dexterity `1/κ(J_dir)`).
pub fn workspace_png(
    path: &Path,
    size: (u32, u32),
    rep: &WorkspaceReport,
    slices: usize,
    title: &str,
) -> Result<(), PlotError> {
    init_fonts();
    let cells = rep.cells.as_ref().ok_or("the report has no per-cell data")?;
    let grid = rep.grid;
    let [nx, ny, nz] = grid.n;
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, (FONT, 22)).map_err(err)?;
    let (left, right) = root.split_horizontally(size.0 * 45 / 100);
    let (view, legend) = left.split_vertically(size.1.saturating_sub(170));
    // Surface cells: in the set, with a neighbour outside it.
    let inside = |bit: u8, ix: isize, iy: isize, iz: isize| {
        if ix < 0 || iy < 0 || iz < 0 || ix >= nx as isize || iy >= ny as isize || iz >= nz as isize {
            return false;
        }
        cells.class[grid.index(ix as usize, iy as usize, iz as usize)] & bit != 0
    };
    let mut reach_surface = vec![];
    let mut usable_surface = vec![];
    for iz in 0..nz {
        for iy in 0..ny {
            for ix in 0..nx {
                let (x, y, z) = (ix as isize, iy as isize, iz as isize);
                let nbs = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)];
                let p = (grid.coord(0, ix), grid.coord(2, iz), grid.coord(1, iy));
                for (bit, out) in [(class::REACHABLE, &mut reach_surface), (class::USABLE, &mut usable_surface)] {
                    if inside(bit, x, y, z) && nbs.iter().any(|&(a, b, c)| !inside(bit, x + a, y + b, z + c)) {
                        out.push(p);
                    }
                }
            }
        }
    }
    let thin = |v: Vec<(f64, f64, f64)>, max: usize| {
        let step = v.len().div_ceil(max).max(1);
        v.into_iter().step_by(step).collect::<Vec<_>>()
    };
    let reach_surface = thin(reach_surface, 30_000);
    let usable_surface = thin(usable_surface, 30_000);
    let b = grid.bounds;
    let mut chart = ChartBuilder::on(&view)
        .caption("3-D view: reachable (grey) and usable (by height) surfaces", (FONT, 16))
        .margin(10)
        .build_cartesian_3d(b[0][0]..b[0][1], b[2][0]..b[2][1], b[1][0]..b[1][1])
        .map_err(err)?;
    chart.with_projection(|mut p| {
        p.yaw = 0.6;
        p.pitch = 0.35;
        p.scale = 0.85;
        p.into_matrix()
    });
    chart.configure_axes().x_labels(5).y_labels(5).z_labels(5).label_style((FONT, 11)).draw().map_err(err)?;
    chart
        .draw_series(reach_surface.iter().map(|&p| Circle::new(p, 1, RGBColor(190, 190, 190).filled())))
        .map_err(err)?;
    let (zlo, zhi) = (b[2][0], b[2][1]);
    chart
        .draw_series(
            usable_surface.iter().map(|&p| Circle::new(p, 1, viridis((p.1 - zlo) / (zhi - zlo).max(1e-9)).filled())),
        )
        .map_err(err)?;
    draw_class_legend(&legend)?;
    // z-slices through the middle of the reachable height range.
    let slices = slices.clamp(1, 12);
    let cols = if slices <= 3 { slices } else { slices.div_ceil(2) };
    let rows = slices.div_ceil(cols);
    let panels = right.split_evenly((rows, cols));
    let (zr0, zr1) = (rep.reachable_bounds_mm[2][0], rep.reachable_bounds_mm[2][1]);
    let (zr0, zr1) = if zr0.is_finite() { (zr0, zr1) } else { (b[2][0], b[2][1]) };
    let usable_kj: Vec<f64> =
        (0..grid.len()).filter(|&c| cells.class[c] & class::USABLE != 0).map(|c| 1.0 / cells.kappa_jdir[c]).collect();
    let dmin = usable_kj.iter().cloned().fold(f64::INFINITY, f64::min);
    let dmax = usable_kj.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    if dmin.is_finite() {
        draw_colour_bar(&legend, (430, 8), "usable cells in the slices: dexterity 1/κ(J_dir)", dmin, dmax)?;
    }
    let step = grid.step();
    for (s, panel) in panels.iter().enumerate().take(slices) {
        let z = zr0 + (s as f64 + 0.5) * (zr1 - zr0) / slices as f64;
        let iz = (((z - b[2][0]) / step[2]) as usize).min(nz - 1);
        let zc = grid.coord(2, iz);
        let mut c = ChartBuilder::on(panel)
            .caption(format!("z = {zc:.0} mm"), (FONT, 14))
            .margin(6)
            .x_label_area_size(34)
            .y_label_area_size(48)
            .build_cartesian_2d(b[0][0]..b[0][1], b[1][0]..b[1][1])
            .map_err(err)?;
        c.configure_mesh()
            .disable_mesh()
            .x_labels(4)
            .y_labels(4)
            .x_desc("x (mm)")
            .y_desc("y (mm)")
            .label_style((FONT, 10))
            .axis_desc_style((FONT, 11))
            .draw()
            .map_err(err)?;
        let mut rects = Vec::new();
        for iy in 0..ny {
            for ix in 0..nx {
                let k = grid.index(ix, iy, iz);
                let cl = cells.class[k];
                if cl & class::REACHABLE == 0 {
                    continue;
                }
                let colour = if cl & class::USABLE != 0 {
                    viridis((1.0 / cells.kappa_jdir[k] - dmin) / (dmax - dmin).max(1e-12))
                } else {
                    reason_colour(cl)
                };
                let (x0, y0) = (b[0][0] + ix as f64 * step[0], b[1][0] + iy as f64 * step[1]);
                rects.push(Rectangle::new([(x0, y0), (x0 + step[0], y0 + step[1])], colour.filled()));
            }
        }
        c.draw_series(rects).map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// A horizontal viridis colour bar at `at` (pixels in `area`) from `lo` to `hi`, with its
/// title above and the end values and midpoint below.
fn draw_colour_bar(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    at: (i32, i32),
    title: &str,
    lo: f64,
    hi: f64,
) -> Result<(), PlotError> {
    let (x0, y0) = at;
    let (w, h) = (300, 18);
    area.draw(&Text::new(title, (x0, y0), (FONT, 14).into_font())).map_err(err)?;
    for k in 0..w {
        let c = viridis(k as f64 / (w - 1) as f64);
        area.draw(&Rectangle::new([(x0 + k, y0 + 22), (x0 + k + 1, y0 + 22 + h)], c.filled())).map_err(err)?;
    }
    area.draw(&Rectangle::new([(x0, y0 + 22), (x0 + w, y0 + 22 + h)], BLACK.stroke_width(1))).map_err(err)?;
    for (k, v) in [(0, lo), (w / 2, 0.5 * (lo + hi)), (w, hi)] {
        let label = format!("{v:.3}");
        area.draw(&Text::new(label, (x0 + k - 12, y0 + 26 + h), (FONT, 12).into_font())).map_err(err)?;
    }
    Ok(())
}

fn draw_class_legend(area: &DrawingArea<BitMapBackend<'_>, Shift>) -> Result<(), PlotError> {
    let items = [
        (viridis(0.8), "usable (slices: dexterity 1/κ, low→high = purple→yellow)"),
        (reason_colour(class::UNREACHABLE), "orientation unreachable"),
        (reason_colour(class::ANGLE_RANGE), "rotary input out of range"),
        (reason_colour(class::CONDITIONING), "conditioning above the bound"),
        (reason_colour(class::INTERFERENCE), "interference"),
    ];
    for (k, (colour, text)) in items.iter().enumerate() {
        let y = 8 + 24 * k as i32;
        area.draw(&Rectangle::new([(20, y), (38, y + 18)], colour.filled())).map_err(err)?;
        area.draw(&Text::new(*text, (46, y + 2), (FONT, 14).into_font())).map_err(err)?;
    }
    Ok(())
}

/// Colour scale of a map index: `(value → [0, 1], low label, high label)`. Condition numbers
/// are drawn on a log scale up to `kappa_max`.
fn scale_of(index: MapIndex, vals: &[f64], kappa_max: f64) -> (Box<dyn Fn(f64) -> f64>, f64, f64) {
    let finite = vals.iter().cloned().filter(|v| v.is_finite());
    let (lo, hi) = finite.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    match index {
        MapIndex::KappaJdir | MapIndex::KappaOrient => {
            let hi = kappa_max.max(1.0 + 1e-9);
            (Box::new(move |v: f64| v.max(1.0).ln() / hi.ln()), 1.0, hi)
        }
        // Error amplification grows without bound towards singularities: a log scale.
        MapIndex::AccuracyPosition | MapIndex::AccuracyOrientation if lo > 0.0 && lo < hi => {
            let (a, b) = (lo.ln(), hi.ln());
            (Box::new(move |v: f64| (v.ln() - a) / (b - a)), lo, hi)
        }
        _ => {
            let (lo, hi) = if lo < hi { (lo, hi) } else { (lo - 1.0, lo + 1.0) };
            (Box::new(move |v: f64| (v - lo) / (hi - lo)), lo, hi)
        }
    }
}

fn wash(c: u8) -> u8 {
    ((c as u16 + 2 * 255) / 3) as u8
}

/// A plane map coloured by `index` over the reachable cells, with the singular curves:
/// orientation singular (`det D = 0`) red, inverse singular (the edge of the orientation's
/// reachability) magenta, and the position singular base plane `z = -h` a black line.
pub fn map_png(
    path: &Path,
    size: (u32, u32),
    map: &PlaneMap,
    index: MapIndex,
    kappa_max: f64,
    g: &Geometry,
    title: &str,
) -> Result<(), PlotError> {
    init_fonts();
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, (FONT, 20)).map_err(err)?;
    let (main, bar) = root.split_horizontally(size.0.saturating_sub(130));
    let (ha, va) = map.plane.axes();
    let names = ["x (mm)", "y (mm)", "z (mm)"];
    let b = map.bounds;
    let mut c = ChartBuilder::on(&main)
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(b[0][0]..b[0][1], b[1][0]..b[1][1])
        .map_err(err)?;
    c.configure_mesh()
        .disable_mesh()
        .x_desc(names[ha])
        .y_desc(names[va])
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .draw()
        .map_err(err)?;
    let vals = map.values_of(index);
    // The colour range: the reachable cells, or for the accuracy indices (unbounded towards
    // singularities) the usable ones, the rest clamped to its ends.
    let accuracy = matches!(index, MapIndex::AccuracyPosition | MapIndex::AccuracyOrientation);
    let in_range = |k: usize| if accuracy && map.usable.iter().any(|&u| u) { map.usable[k] } else { map.reachable[k] };
    let reach_vals: Vec<f64> = (0..vals.len()).filter(|&k| in_range(k)).map(|k| vals[k]).collect();
    let (norm, lo, hi) = scale_of(index, &reach_vals, kappa_max);
    let norm = move |v: f64| norm(v).clamp(0.0, 1.0);
    let n = map.n;
    let (dx, dy) = ((b[0][1] - b[0][0]) / n as f64, (b[1][1] - b[1][0]) / n as f64);
    let mut rects = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let k = j * n + i;
            let colour = if !map.reachable[k] {
                RGBColor(235, 235, 235)
            } else if vals[k].is_finite() {
                let c = viridis(norm(vals[k]));
                // Reachable but not usable: the same hue, washed out.
                if map.usable[k] { c } else { RGBColor(wash(c.0), wash(c.1), wash(c.2)) }
            } else {
                RGBColor(120, 120, 120)
            };
            let (x0, y0) = (b[0][0] + i as f64 * dx, b[1][0] + j as f64 * dy);
            rects.push(Rectangle::new([(x0, y0), (x0 + dx, y0 + dy)], colour.filled()));
        }
    }
    c.draw_series(rects).map_err(err)?;
    let (orient, inverse) = map.singular_cells();
    let centre = |(i, j): (usize, usize)| (b[0][0] + (i as f64 + 1.0) * dx, b[1][0] + (j as f64 + 1.0) * dy);
    c.draw_series(inverse.iter().map(|&ij| Circle::new(centre(ij), 2, MAGENTA.filled()))).map_err(err)?;
    c.draw_series(orient.iter().map(|&ij| Circle::new(centre(ij), 2, RED.filled()))).map_err(err)?;
    if va == 2 {
        let zline = g.base_top();
        c.draw_series(LineSeries::new([(b[0][0], zline), (b[0][1], zline)], BLACK.stroke_width(3))).map_err(err)?;
        // Base points in the plane (p → q_i is position singular too).
        let q = g.base_points();
        c.draw_series(
            q.iter()
                .filter(|qi| (qi[map.plane.axis] - map.plane.value).abs() < 1e-9 + dx.max(dy))
                .map(|qi| Cross::new((qi[ha], qi[va]), 6, BLACK.stroke_width(2))),
        )
        .map_err(err)?;
    }
    // Colour bar with its range and the legend of the curves.
    let steps = 100;
    let (bw, bh) = (30i32, (size.1 as i32 - 260).max(60));
    let top = 40;
    for s in 0..steps {
        let t = 1.0 - s as f64 / steps as f64;
        let y0 = top + bh * s / steps;
        let y1 = top + bh * (s + 1) / steps;
        bar.draw(&Rectangle::new([(10, y0), (10 + bw, y1.max(y0 + 1))], viridis(t).filled())).map_err(err)?;
    }
    let font = (FONT, 13).into_font();
    bar.draw(&Text::new(format!("{hi:.3}"), (45, top - 6), font.clone())).map_err(err)?;
    bar.draw(&Text::new(format!("{lo:.3}"), (45, top + bh - 8), font.clone())).map_err(err)?;
    let unit = match index {
        MapIndex::KappaJdir | MapIndex::KappaOrient => "κ (log)",
        MapIndex::Dexterity => "1/κ",
        MapIndex::AccuracyPosition => "mm per unit (log)",
        MapIndex::AccuracyOrientation => "deg per unit (log)",
        MapIndex::MarginDistance | MapIndex::MarginDz | MapIndex::MarginDs | MapIndex::MarginDzs => "mm",
        _ => "deg",
    };
    bar.draw(&Text::new(unit, (10, top + bh + 10), font.clone())).map_err(err)?;
    let legend =
        [(RED, "det D = 0"), (MAGENTA, "b_i = 0 edge"), (BLACK, "z = -h"), (RGBColor(235, 235, 235), "unreachable")];
    let bar_note = "washed out: reachable, not usable";
    bar.draw(&Text::new(bar_note, (10, top + bh + 28), (FONT, 10).into_font())).map_err(err)?;
    for (k, (colour, text)) in legend.iter().enumerate() {
        let y = top + bh + 48 + 22 * k as i32;
        bar.draw(&Rectangle::new([(10, y), (24, y + 14)], colour.filled())).map_err(err)?;
        bar.draw(&Text::new(*text, (30, y), (FONT, 12).into_font())).map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// One configuration: a label and the pose, drawn with its limbs.
pub struct Panel {
    /// Shown above the panel.
    pub label: String,
    /// The platform pose.
    pub pose: Pose,
}

/// The robot at each panel's pose: base triangle, limb tubes (`q_i` to `p - d_tip u_i`), the
/// R1 and R2 axes through `p`, the links `L_i3` and the platform triangle through the R2
/// bodies. One view per panel, or two views (oblique and top) when there is one panel.
pub fn draw_png(path: &Path, size: (u32, u32), g: &Geometry, panels: &[Panel], title: &str) -> Result<(), PlotError> {
    init_fonts();
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, (FONT, 20)).map_err(err)?;
    // One panel: oblique, top and platform views; several: each with its platform close-up
    // beside it (the orientation, which is what tells assembly modes apart).
    let views: Vec<(usize, f64, f64, &str)> = if panels.len() == 1 {
        vec![(0, 0.7, 0.3, "oblique view"), (0, 0.0, 1.5, "top view"), (0, 0.7, 0.3, "platform close-up")]
    } else {
        (0..panels.len()).map(|k| (k, 0.7, 0.3, "")).collect()
    };
    let zoom_beside = panels.len() > 1;
    // The layout whose panels are largest (3-D boxes want square panels).
    let aspect = if zoom_beside { 2.0 } else { 1.0 };
    let side = |c: usize| {
        let r = views.len().div_ceil(c);
        (size.0 as f64 / c as f64 / aspect).min((size.1 as f64 - 30.0) / r as f64)
    };
    let cols = (1..=views.len()).max_by(|&a, &b| side(a).total_cmp(&side(b))).unwrap_or(1);
    let rows = views.len().div_ceil(cols);
    let areas = root.split_evenly((rows, cols));
    // One scale for every panel: the base and every platform point.
    let gp = g.params();
    let reach = gp.l_base.iter().cloned().fold(0.0, f64::max) + gp.r1.max(gp.r2) + 50.0;
    let zs: Vec<f64> = panels.iter().map(|p| p.pose.position.z).collect();
    let zlo = zs.iter().cloned().fold(g.base_top(), f64::min) - gp.r1.max(gp.r2);
    let zhi = zs.iter().cloned().fold(g.base_top(), f64::max) + gp.r1.max(gp.r2) + 20.0;
    let xy = panels.iter().map(|p| p.pose.position.x.abs().max(p.pose.position.y.abs())).fold(reach, f64::max);
    for (area, &(k, yaw, pitch, what)) in areas.iter().zip(&views) {
        let panel = &panels[k];
        let caption = if what.is_empty() { panel.label.clone() } else { format!("{}: {what}", panel.label) };
        let (area, zoom) = if zoom_beside {
            let w = area.dim_in_pixel().0;
            let (a, z) = area.split_horizontally(w / 2);
            (a, Some(z))
        } else {
            (area.clone(), (what == "platform close-up").then(|| area.clone()))
        };
        if let Some(z) = &zoom {
            draw_platform_view(z, g, &panel.pose, if zoom_beside { "platform" } else { &caption })?;
            if !zoom_beside {
                continue;
            }
        }
        let mut chart = ChartBuilder::on(&area)
            .caption(caption, (FONT, 14))
            .margin(6)
            .build_cartesian_3d(-xy..xy, zlo..zhi, -xy..xy)
            .map_err(err)?;
        chart.with_projection(|mut p| {
            p.yaw = yaw;
            p.pitch = pitch;
            p.scale = 0.9;
            p.into_matrix()
        });
        chart.configure_axes().x_labels(3).y_labels(3).z_labels(3).label_style((FONT, 9)).draw().map_err(err)?;
        draw_robot(&mut chart, g, &panel.pose)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// A platform-centred close-up: the R1 axes and bodies, the links, the R2 axes, the platform
/// triangle and the platform frame (x' orange, y' cyan, z' black, labelled), the limbs' last
/// 60 mm.
fn draw_platform_view(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    g: &Geometry,
    pose: &Pose,
    caption: &str,
) -> Result<(), PlotError> {
    let gp = g.params();
    let p = pose.position;
    let s = gp.r1.max(gp.r2) * 1.15;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, (FONT, 12))
        .margin(6)
        .build_cartesian_3d(p.x - s..p.x + s, p.z - s..p.z + s, p.y - s..p.y + s)
        .map_err(err)?;
    chart.with_projection(|mut pr| {
        pr.yaw = 0.7;
        pr.pitch = 0.3;
        pr.scale = 0.9;
        pr.into_matrix()
    });
    chart.configure_axes().x_labels(2).y_labels(2).z_labels(2).label_style((FONT, 8)).draw().map_err(err)?;
    let to = |v: nalgebra::Vector3<f64>| (v.x, v.z, v.y);
    let limb_colours = [RGBColor(31, 119, 180), RGBColor(44, 160, 44), RGBColor(214, 39, 40)];
    if let Some(limbs) = g.limb_axes(pose) {
        let mut platform = vec![];
        for (i, l) in limbs.iter().enumerate() {
            let c = limb_colours[i];
            let (r1, r2) = (p + gp.r1 * l.w, p + gp.r2 * l.v);
            chart.draw_series(LineSeries::new([to(p - 60.0 * l.u), to(p)], c.stroke_width(4))).map_err(err)?;
            chart.draw_series(LineSeries::new([to(p), to(r1)], c.mix(0.6).stroke_width(2))).map_err(err)?;
            chart.draw_series(LineSeries::new([to(r1), to(r2)], c.stroke_width(4))).map_err(err)?;
            chart.draw_series(LineSeries::new([to(p), to(r2)], BLACK.mix(0.5).stroke_width(1))).map_err(err)?;
            chart.draw_series([Circle::new(to(r1), 3, c.filled()), Circle::new(to(r2), 3, c.filled())]).map_err(err)?;
            platform.push(to(r2));
        }
        for k in 0..3 {
            let seg = [platform[k], platform[(k + 1) % 3]];
            chart.draw_series(LineSeries::new(seg, RGBColor(120, 60, 160).stroke_width(3))).map_err(err)?;
        }
    }
    let axes = [
        (nalgebra::Vector3::x(), RGBColor(255, 127, 14), "x'"),
        (nalgebra::Vector3::y(), RGBColor(23, 190, 207), "y'"),
        (nalgebra::Vector3::z(), BLACK, "z'"),
    ];
    for (e, colour, name) in axes {
        let tip = p + 0.8 * s * (pose.orientation * e);
        chart.draw_series(LineSeries::new([to(p), to(tip)], colour.stroke_width(3))).map_err(err)?;
        chart.draw_series([Text::new(name, to(tip), (FONT, 12).into_font().color(&colour))]).map_err(err)?;
    }
    chart.draw_series([Circle::new(to(p), 4, BLACK.filled())]).map_err(err)?;
    Ok(())
}

type Chart3<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    plotters::coord::ranged3d::Cartesian3d<
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
        plotters::coord::types::RangedCoordf64,
    >,
>;

fn draw_robot(chart: &mut Chart3<'_, '_>, g: &Geometry, pose: &Pose) -> Result<(), PlotError> {
    let gp = g.params();
    let to = |v: nalgebra::Vector3<f64>| (v.x, v.z, v.y);
    let p = pose.position;
    let q = g.base_points().map(|a| nalgebra::Vector3::new(a[0], a[1], a[2]));
    // Closed polygons as separate segments: a polyline's joins spike where a projected corner
    // is nearly flat.
    for k in 0..3 {
        chart.draw_series(LineSeries::new([to(q[k]), to(q[(k + 1) % 3])], BLACK.stroke_width(2))).map_err(err)?;
    }
    let limb_colours = [RGBColor(31, 119, 180), RGBColor(44, 160, 44), RGBColor(214, 39, 40)];
    let Some(limbs) = g.limb_axes(pose) else {
        // Orientation unreachable: only the prismatic limbs are defined.
        for (i, qi) in q.iter().enumerate() {
            chart.draw_series(LineSeries::new([to(*qi), to(p)], limb_colours[i].stroke_width(3))).map_err(err)?;
        }
        return Ok(());
    };
    let mut platform = vec![];
    for (i, l) in limbs.iter().enumerate() {
        let c = limb_colours[i];
        let tip = p - gp.d_tip * l.u;
        let r1 = p + gp.r1 * l.w;
        let r2 = p + gp.r2 * l.v;
        chart.draw_series(LineSeries::new([to(l.q), to(tip)], c.stroke_width(5))).map_err(err)?;
        chart.draw_series(LineSeries::new([to(tip), to(p)], c.stroke_width(1))).map_err(err)?;
        // R1 axis through p, the link L_i3 (R1 body → R2 body), R2 axis through p.
        chart.draw_series(LineSeries::new([to(p), to(r1)], c.mix(0.6).stroke_width(2))).map_err(err)?;
        chart.draw_series(LineSeries::new([to(r1), to(r2)], c.stroke_width(4))).map_err(err)?;
        chart.draw_series(LineSeries::new([to(p), to(r2)], BLACK.mix(0.5).stroke_width(1))).map_err(err)?;
        chart.draw_series([Circle::new(to(l.q), 4, c.filled()), Circle::new(to(r1), 3, c.filled())]).map_err(err)?;
        platform.push(to(r2));
    }
    for k in 0..3 {
        let seg = [platform[k], platform[(k + 1) % 3]];
        chart.draw_series(LineSeries::new(seg, RGBColor(120, 60, 160).stroke_width(3))).map_err(err)?;
    }
    chart.draw_series([Circle::new(to(p), 4, BLACK.filled())]).map_err(err)?;
    // Platform normal.
    let nrm = pose.orientation * nalgebra::Vector3::z();
    chart.draw_series(LineSeries::new([to(p), to(p + 80.0 * nrm)], BLACK.stroke_width(2))).map_err(err)?;
    Ok(())
}

/// The front of a design optimisation (`tlpm design optimize`): with two or more objectives
/// the front's designs in the plane of the first two (their own senses and units), the knee
/// and the base design marked; with one, the best value per generation and the base design's.
pub fn front_png(
    path: &Path,
    run: &tlpm_design::Run,
    front: &[tlpm_design::DesignResult],
    base: &tlpm_design::DesignResult,
    knee: &tlpm_design::DesignResult,
    title: &str,
) -> Result<(), PlotError> {
    init_fonts();
    let objectives = &run.problem.objectives;
    let value = |r: &tlpm_design::DesignResult, k: usize| {
        r.outcome.as_ref().ok().and_then(|ix| ix.get(objectives[k].index)).unwrap_or(f64::NAN)
    };
    let root = BitMapBackend::new(path, (900, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let label =
        |k: usize| format!("{} {}", if objectives[k].maximize { "maximize" } else { "minimize" }, objectives[k].index);
    let span = |v: &mut dyn Iterator<Item = f64>| {
        let (lo, hi) =
            v.filter(|x| x.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
        if lo > hi {
            (0.0, 1.0)
        } else {
            let pad = ((hi - lo) * 0.08).max(hi.abs().max(1e-9) * 1e-3);
            (lo - pad, hi + pad)
        }
    };
    if objectives.len() >= 2 {
        let pts: Vec<(f64, f64)> = front.iter().map(|r| (value(r, 0), value(r, 1))).collect();
        let marks = [(value(base, 0), value(base, 1)), (value(knee, 0), value(knee, 1))];
        let (x0, x1) = span(&mut pts.iter().chain(&marks).map(|p| p.0));
        let (y0, y1) = span(&mut pts.iter().chain(&marks).map(|p| p.1));
        let mut chart = front_axes(&root, title, x0..x1, y0..y1, &label(0), &label(1))?;
        chart
            .draw_series(
                pts.iter().filter(|p| p.0.is_finite() && p.1.is_finite()).map(|&p| Circle::new(p, 4, BLUE.filled())),
            )
            .map_err(err)?
            .label("front")
            .legend(|(x, y)| Circle::new((x, y), 4, BLUE.filled()));
        let (kx, ky) = marks[1];
        chart
            .draw_series(std::iter::once(TriangleMarker::new((kx, ky), 9, RED.filled())))
            .map_err(err)?
            .label("best.toml (knee)")
            .legend(|(x, y)| TriangleMarker::new((x, y), 7, RED.filled()));
        let (bx, by) = marks[0];
        if bx.is_finite() && by.is_finite() {
            chart
                .draw_series(std::iter::once(Cross::new((bx, by), 8, BLACK.stroke_width(2))))
                .map_err(err)?
                .label("base design")
                .legend(|(x, y)| Cross::new((x, y), 6, BLACK.stroke_width(2)));
        }
        front_legend(&mut chart)?;
    } else {
        let pts: Vec<(f64, f64)> = run.history.iter().map(|g| (g.generation as f64, g.best[0])).collect();
        let b = value(base, 0);
        let (y0, y1) = span(&mut pts.iter().map(|p| p.1).chain(std::iter::once(b)));
        let x1 = (run.history.len().max(2) - 1) as f64;
        let mut chart =
            front_axes(&root, title, 0.0..x1, y0..y1, "generation", &format!("best feasible: {}", label(0)))?;
        chart
            .draw_series(LineSeries::new(pts.iter().copied().filter(|p| p.1.is_finite()), BLUE.stroke_width(2)))
            .map_err(err)?
            .label("best of the generation")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLUE.stroke_width(2)));
        if b.is_finite() {
            chart
                .draw_series(LineSeries::new(vec![(0.0, b), (x1, b)], BLACK.stroke_width(1)))
                .map_err(err)?
                .label("base design")
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        }
        front_legend(&mut chart)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// The chart type of `front_png`: two `f64` axes on the bitmap.
type FrontChart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// A chart of `front_png`: the title, the axes and their labels.
fn front_axes<'a, 'b>(
    root: &'a DrawingArea<BitMapBackend<'b>, Shift>,
    title: &str,
    x: std::ops::Range<f64>,
    y: std::ops::Range<f64>,
    x_desc: &str,
    y_desc: &str,
) -> Result<FrontChart<'a, 'b>, PlotError> {
    let mut chart = ChartBuilder::on(root)
        .caption(title, (FONT, 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(x, y)
        .map_err(err)?;
    chart.configure_mesh().x_desc(x_desc).y_desc(y_desc).label_style((FONT, 13)).draw().map_err(err)?;
    Ok(chart)
}

/// The legend of `front_png`'s series.
fn front_legend<'a, 'b: 'a>(chart: &mut FrontChart<'a, 'b>) -> Result<(), PlotError> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .draw()
        .map_err(err)
}
