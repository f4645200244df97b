//! Kinematic sketches of selected designs (paper Fig. 5): the robot at the start pose of the
//! task's trajectory in three orthogonal views.

use nalgebra::Vector3;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use prfit_core::evaluation::{Workspace, evaluate_detail};
use prfit_core::kinematics::{LegFrames, leg_fk};
use prfit_core::math::Pose;
use prfit_core::robot::Robot;
use prfit_core::task::Shape;

use super::render::message_figure;
use super::style::format_tick;
use super::{Drawn, FigureError};
use crate::data::{SelectedDesign, SynthResult};
use crate::run::SynthTask;

/// Canvas size (px).
const SIZE: (u32, u32) = (1500, 600);
/// Chart margin and label areas of one view (px).
const MARGIN: u32 = 12;
const X_LABELS: u32 = 46;
const Y_LABELS: u32 = 62;

/// The robot at one pose, world frame (m).
#[derive(Clone, Debug, PartialEq)]
pub(super) struct RobotSketch {
    /// Per leg the leg base `A_i` (frame 0 of the leg) and the joint frame origins `O_1..O_6`.
    pub legs: [[Vector3<f64>; 7]; 6],
    /// Platform coupling points `B_i` from the platform pose.
    pub platform: [Vector3<f64>; 6],
    /// Platform origin `P`.
    pub platform_origin: Vector3<f64>,
    /// End effector `E`.
    pub ee: Vector3<f64>,
    /// Chosen assembly mode of the re-evaluated design.
    pub assembly_mode: Option<u8>,
    /// Axis-aligned bounds of the interaction space, if it is a cuboid.
    pub interaction: Option<[Vector3<f64>; 2]>,
}

impl RobotSketch {
    /// Re-evaluates `params` of `structure` on `task` (the run's task) and places
    /// the robot at the first sample of its chosen mode (the trajectory start): leg frames by
    /// forward kinematics of the sample's joint angles, the platform from the sample's
    /// end-effector pose; both mapped to the world by `T_W_0`.
    pub(super) fn new(structure: &str, params: &[f64], task: &SynthTask) -> Result<Self, String> {
        let model = task.compile(structure).map_err(|e| e.to_string())?;
        let desc = model.layout().to_robot(params).map_err(|e| format!("invalid parameters: {e}"))?;
        let robot = Robot::new(&desc);
        let mut ws = Workspace::new(&model);
        let (evaluation, detail) = evaluate_detail(&model, params, &mut ws);
        let Some(sample) = detail.samples.first() else {
            return Err(format!("the design reaches no trajectory sample (stage {:?})", evaluation.stage));
        };
        let world = |p: &Vector3<f64>| robot.t_w_0.transform_point(p);
        let mut frames = LegFrames::default();
        let legs = std::array::from_fn(|i| {
            leg_fk(&robot.legs[i], &sample.q[i], &mut frames);
            frames.pos.map(|o| world(&robot.base_frames[i].transform_point(&o)))
        });
        let t_0_p = robot.platform_pose(&Pose::from_xyz_euler(&sample.x));
        let platform = std::array::from_fn(|i| world(&t_0_p.transform_point(&robot.platform_frames[i].pos)));
        let ee = world(&Vector3::new(sample.x[0], sample.x[1], sample.x[2]));
        let interaction = match model.task().spaces().interaction() {
            Some(Shape::Cuboid(c)) => Some(cuboid_bounds(c.center(), c.axes(), c.half_extents())),
            _ => None,
        };
        if !legs.iter().flatten().chain(&platform).all(|p: &Vector3<f64>| p.iter().all(|v| v.is_finite())) {
            return Err("non-finite joint positions".to_owned());
        }
        Ok(Self {
            legs,
            platform,
            platform_origin: world(&t_0_p.pos),
            ee,
            assembly_mode: evaluation.assembly_mode,
            interaction,
        })
    }

    /// Every drawn point (for the view extents).
    fn points(&self) -> impl Iterator<Item = Vector3<f64>> + '_ {
        let corners = self.interaction.iter().flat_map(|b| [b[0], b[1]]);
        self.legs.iter().flatten().chain(&self.platform).copied().chain([self.ee]).chain(corners)
    }
}

/// Axis-aligned bounds of an oriented box.
fn cuboid_bounds(
    center: &Vector3<f64>,
    axes: &nalgebra::Matrix3<f64>,
    half: &Vector3<f64>,
) -> [Vector3<f64>; 2] {
    let extent = axes.abs() * half;
    [center - extent, center + extent]
}

/// A view: title and the world coordinates on its horizontal and vertical axes.
struct View {
    title: &'static str,
    axes: (usize, usize),
}

const VIEWS: [View; 3] = [
    View { title: "Front view (x–z)", axes: (0, 2) },
    View { title: "Side view (y–z)", axes: (1, 2) },
    View { title: "Top view (x–y)", axes: (0, 1) },
];

/// The sketch figure of `design`; `None` if the design does not exist. A design whose sketch
/// cannot be computed gets a figure with the reason.
pub(super) fn draw(
    result: &SynthResult,
    design: &SelectedDesign,
    task: &SynthTask,
) -> Result<Option<Drawn>, FigureError> {
    let Some(run) = result.structures.get(design.member.0) else { return Ok(None) };
    let Some(particle) = run.particles.get(design.member.1) else { return Ok(None) };
    let stem = format!("robot_{}", super::file_label(&design.label));
    let sketch = RobotSketch::new(&run.name, &particle.params, task);
    let mode = sketch.as_ref().ok().and_then(|s| s.assembly_mode);
    let title = match mode {
        Some(m) => format!("Robot sketch: {} — {} (assembly mode {m})", design.title, run.name),
        None => format!("Robot sketch: {} — {}", design.title, run.name),
    };
    let caption = format!(
        "Kinematic sketch of the selected design “{}” ({}) at the start pose of the task trajectory, world \
         frame in mm: front, side and top view at equal scale. Legs (blue) run joint to joint from \
         the actuated base joints (black squares); the platform polygon is orange, the end \
         effector red, the interaction space dashed grey.",
        design.title, run.name
    );
    let svg = match sketch {
        Ok(s) => plot(&title, &s).map_err(|message| FigureError::Draw { stem: stem.clone(), message })?,
        Err(reason) => message_figure(SIZE.0, SIZE.1, &title, &format!("sketch unavailable: {reason}")),
    };
    Ok(Some(Drawn { stem, title, caption, svg }))
}

/// Pixel size of a view's plotting area inside a view area of `dim` px.
fn plot_dims(dim: (u32, u32)) -> (f64, f64) {
    (
        f64::from(dim.0.saturating_sub(2 * MARGIN + Y_LABELS)).max(1.0),
        f64::from(dim.1.saturating_sub(2 * MARGIN + X_LABELS)).max(1.0),
    )
}

/// Per view the axis ranges (mm) with one common scale, so that every view has equal aspect
/// ratio and all views the same mm per pixel.
fn view_ranges(sketch: &RobotSketch, dims: (f64, f64)) -> [((f64, f64), (f64, f64)); 3] {
    let bounds = |k: usize| {
        sketch.points().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| (lo.min(p[k]), hi.max(p[k])))
    };
    let b = [bounds(0), bounds(1), bounds(2)];
    let scale = VIEWS
        .iter()
        .map(|v| {
            let (h, w) = (b[v.axes.0].1 - b[v.axes.0].0, b[v.axes.1].1 - b[v.axes.1].0);
            (h / dims.0).max(w / dims.1)
        })
        .fold(1e-6, f64::max)
        * 1.08
        * 1e3;
    VIEWS.map(|v| {
        let centre = |k: usize| 0.5e3 * (b[k].0 + b[k].1);
        let (cx, cy) = (centre(v.axes.0), centre(v.axes.1));
        let (hw, hh) = (0.5 * scale * dims.0, 0.5 * scale * dims.1);
        ((cx - hw, cx + hw), (cy - hh, cy + hh))
    })
}

/// The three views.
fn plot(title: &str, sketch: &RobotSketch) -> Result<String, String> {
    let e = |e: DrawingAreaErrorKind<std::io::Error>| e.to_string();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        root.fill(&WHITE).map_err(e)?;
        let body = root.titled(title, ("sans-serif", 22)).map_err(e)?;
        let mut areas: Vec<DrawingArea<SVGBackend, Shift>> = Vec::with_capacity(3);
        for (area, view) in body.split_evenly((1, 3)).iter().zip(&VIEWS) {
            areas.push(area.titled(view.title, ("sans-serif", 17)).map_err(e)?);
        }
        let dims = plot_dims(areas[0].dim_in_pixel());
        let ranges = view_ranges(sketch, dims);
        for ((area, view), (xr, yr)) in areas.iter().zip(&VIEWS).zip(ranges) {
            let mut chart = ChartBuilder::on(area)
                .margin(MARGIN)
                .x_label_area_size(X_LABELS)
                .y_label_area_size(Y_LABELS)
                .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
                .map_err(e)?;
            let got = chart.plotting_area().dim_in_pixel();
            if (f64::from(got.0), f64::from(got.1)) != dims {
                return Err(format!("unexpected plot area {got:?}"));
            }
            let names = ["x", "y", "z"];
            let fmt = |v: &f64| format_tick(*v, 0);
            chart
                .configure_mesh()
                .x_desc(format!("{} (mm)", names[view.axes.0]))
                .y_desc(format!("{} (mm)", names[view.axes.1]))
                .x_label_formatter(&fmt)
                .y_label_formatter(&fmt)
                .x_labels(6)
                .y_labels(6)
                .label_style(("sans-serif", 13))
                .axis_desc_style(("sans-serif", 15))
                .bold_line_style(RGBColor(230, 230, 230))
                .max_light_lines(0)
                .draw()
                .map_err(e)?;
            let project = |p: &Vector3<f64>| (1e3 * p[view.axes.0], 1e3 * p[view.axes.1]);
            draw_view(&mut chart, sketch, &project).map_err(e)?;
        }
        root.present().map_err(e)?;
    }
    Ok(svg)
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The robot in one view.
fn draw_view(
    chart: &mut Chart<'_, '_>,
    sketch: &RobotSketch,
    project: &dyn Fn(&Vector3<f64>) -> (f64, f64),
) -> Result<(), DrawingAreaErrorKind<std::io::Error>> {
    let grey = RGBColor(120, 120, 120);
    if let Some([lo, hi]) = sketch.interaction {
        let (a, b) = (project(&lo), project(&hi));
        let outline = [(a.0, a.1), (b.0, a.1), (b.0, b.1), (a.0, b.1), (a.0, a.1)];
        chart.draw_series(std::iter::once(DashedPathElement::new(outline, 6, 4, grey.stroke_width(1))))?;
    }
    let closed =
        |pts: &[Vector3<f64>; 6]| -> Vec<(f64, f64)> { pts.iter().chain(&pts[..1]).map(project).collect() };
    let base: [Vector3<f64>; 6] = std::array::from_fn(|i| sketch.legs[i][0]);
    chart.draw_series(std::iter::once(PathElement::new(closed(&base), grey.stroke_width(1))))?;
    let orange = RGBColor(0xE6, 0x9F, 0x00);
    let platform: Vec<(f64, f64)> = sketch.platform.iter().map(project).collect();
    chart.draw_series(std::iter::once(Polygon::new(platform, orange.mix(0.35).filled())))?;
    chart.draw_series(std::iter::once(PathElement::new(closed(&sketch.platform), orange.stroke_width(2))))?;
    let blue = RGBColor(0x00, 0x72, 0xB2);
    for leg in &sketch.legs {
        let pts: Vec<(f64, f64)> = leg.iter().map(project).collect();
        chart.draw_series(std::iter::once(PathElement::new(pts.clone(), blue.stroke_width(3))))?;
        chart.draw_series(pts[2..].iter().map(|&p| Circle::new(p, 3, blue.filled())))?;
    }
    // Actuated joints O_1 on top of the legs.
    chart.draw_series(sketch.legs.iter().map(|leg| {
        let p = project(&leg[1]);
        EmptyElement::at(p) + Rectangle::new([(-5, -5), (5, 5)], BLACK.filled())
    }))?;
    let red = RGBColor(0xC0, 0x10, 0x10);
    let (p, e) = (project(&sketch.platform_origin), project(&sketch.ee));
    chart.draw_series(std::iter::once(PathElement::new(vec![p, e], red.stroke_width(2))))?;
    chart.draw_series(std::iter::once(Circle::new(e, 5, red.filled())))?;
    Ok(())
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// A valid particle of `6-RUS:G6P4` on the HRC task (shared test data).
    pub(crate) fn rus_g6p4() -> &'static [f64] {
        let set = prfit_testkit::valid::VALID.iter().find(|s| s.structure == "6-RUS:G6P4");
        set.expect("valid 6-RUS:G6P4 particles").particles[0]
    }

    #[test]
    fn sketch_matches_forward_kinematics_and_the_start_pose() {
        let s = RobotSketch::new("6-RUS:G6P4", rus_g6p4(), &SynthTask::hrc()).expect("valid particle");
        assert!(s.assembly_mode.is_some());
        // Closure: every leg's frame 6 is its platform coupling point.
        for i in 0..6 {
            let d = (s.legs[i][6] - s.platform[i]).norm();
            assert!(d < 1e-9, "leg {i}: |O6 - B| = {d}");
        }
        // The trajectory starts at key pose P1 (world, docs/model.md §4.4).
        let p1 = prfit_core::task::hrc::HRC_KEY_POSES_DEG[0].1;
        let d = (s.ee - Vector3::new(p1[0], p1[1], p1[2])).norm();
        assert!(d < 1e-9, "E off P1 by {d} m");
        // Ceiling mounting: the base joints are above the platform.
        assert!(s.legs.iter().all(|l| l[0][2] > s.platform_origin[2]));
    }

    #[test]
    fn views_have_one_scale_and_contain_the_robot() {
        let s = RobotSketch::new("6-RUS:G6P4", rus_g6p4(), &SynthTask::hrc()).unwrap();
        let dims = (400.0, 450.0);
        let ranges = view_ranges(&s, dims);
        let scales: Vec<f64> =
            ranges.iter().flat_map(|(x, y)| [(x.1 - x.0) / dims.0, (y.1 - y.0) / dims.1]).collect();
        assert!(scales.iter().all(|k| (k - scales[0]).abs() < 1e-9 * scales[0]));
        for (v, (xr, yr)) in VIEWS.iter().zip(ranges) {
            for p in s.points() {
                let (x, y) = (1e3 * p[v.axes.0], 1e3 * p[v.axes.1]);
                assert!(xr.0 < x && x < xr.1 && yr.0 < y && y < yr.1);
            }
        }
    }

    #[test]
    fn fake_parameters_give_a_message_not_an_error() {
        assert!(RobotSketch::new("6-RUS:G6P4", &[0.1, 0.5], &SynthTask::hrc()).is_err());
        assert!(RobotSketch::new("no-such-structure", rus_g6p4(), &SynthTask::hrc()).is_err());
    }
}
