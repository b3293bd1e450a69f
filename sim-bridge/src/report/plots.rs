//! The plots of a run: `top_view.png` (the x–y plane: CoM and CoP paths, footprints, pushes) and
//! `timeseries.png` (stacked panels against time: CoM, CoP and support per axis, velocity and
//! reference, contacts, pushes).

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use shared_types::Foot;

use crate::runner::{LogRow, RunLog};
use crate::simulator::DT_S;

type PlotResult = Result<(), Box<dyn std::error::Error>>;

const LEFT_COLOUR: RGBColor = RGBColor(31, 119, 180);
const RIGHT_COLOUR: RGBColor = RGBColor(214, 39, 40);
const COM_COLOUR: RGBColor = RGBColor(20, 20, 20);
const COP_COLOUR: RGBColor = RGBColor(255, 127, 14);
const CMD_COLOUR: RGBColor = RGBColor(148, 103, 189);
const REF_COLOUR: RGBColor = RGBColor(44, 160, 44);
const REF_Y_COLOUR: RGBColor = RGBColor(150, 215, 150);
const SUPPORT_COLOUR: RGBColor = RGBColor(150, 150, 150);
const PLAN_COLOUR: RGBColor = RGBColor(23, 120, 90);
const PLANNED_STEP_COLOUR: RGBColor = RGBColor(110, 110, 110);

fn foot_colour(foot: Foot) -> RGBColor {
    match foot {
        Foot::Left => LEFT_COLOUR,
        Foot::Right => RIGHT_COLOUR,
    }
}

/// Smallest and largest of some values, padded.
#[derive(Clone, Copy)]
struct Span {
    lo: f64,
    hi: f64,
}

impl Span {
    fn of(values: impl Iterator<Item = f64>) -> Span {
        let mut s = Span {
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
        };
        for v in values.filter(|v| v.is_finite()) {
            s.lo = s.lo.min(v);
            s.hi = s.hi.max(v);
        }
        if s.lo > s.hi {
            s = Span { lo: -1.0, hi: 1.0 };
        }
        s
    }

    /// Padded by `frac` of the width, and at least `min_width` wide.
    fn padded(self, frac: f64, min_width: f64) -> Span {
        let c = (self.lo + self.hi) / 2.0;
        let half = ((self.hi - self.lo) * (0.5 + frac)).max(min_width / 2.0);
        Span {
            lo: c - half,
            hi: c + half,
        }
    }

    fn widened_to(self, width: f64) -> Span {
        let c = (self.lo + self.hi) / 2.0;
        Span {
            lo: c - width / 2.0,
            hi: c + width / 2.0,
        }
    }

    fn width(self) -> f64 {
        self.hi - self.lo
    }
}

fn sole(centre: [f64; 2], half: [f64; 2]) -> [(f64, f64); 2] {
    [
        (centre[0] - half[0], centre[1] - half[1]),
        (centre[0] + half[0], centre[1] + half[1]),
    ]
}

/// `top_view.png`: the x–y plane at equal scale, CoM and CoP paths, every footprint.
pub fn plot_top_view(path: &Path, log: &RunLog, title: &str) -> PlotResult {
    let root = BitMapBackend::new(path, (1400, 900)).into_drawing_area();
    root.fill(&WHITE)?;
    let area = root.titled(title, ("sans-serif", 28))?;
    let (mut sx, mut sy) = top_view_spans(log);

    let build = |sx: Span, sy: Span| {
        ChartBuilder::on(&area)
            .margin(20)
            .x_label_area_size(55)
            .y_label_area_size(80)
            .build_cartesian_2d(sx.lo..sx.hi, sy.lo..sy.hi)
    };
    // Equal scaling: widen the range that has fewer metres per pixel.
    let (w, h) = build(sx, sy)?.plotting_area().dim_in_pixel();
    let m_per_px = (sx.width() / w as f64).max(sy.width() / h as f64);
    sx = sx.widened_to(m_per_px * w as f64);
    sy = sy.widened_to(m_per_px * h as f64);
    let mut chart = build(sx, sy)?;
    chart
        .configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .label_style(("sans-serif", 18))
        .axis_desc_style(("sans-serif", 22))
        .x_label_formatter(&|v| tick_label(*v, 2))
        .y_label_formatter(&|v| tick_label(*v, 2))
        .draw()?;

    draw_footprints(&mut chart, log)?;
    draw_pushes(&mut chart, log, sx.width())?;
    chart
        .draw_series(LineSeries::new(
            thin_out(&log.rows).map(|r| (r.cop[0], r.cop[1])),
            COP_COLOUR.stroke_width(2),
        ))?
        .label("CoP executed (the simulator's)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], COP_COLOUR.stroke_width(3)));
    for (k, (a, b)) in runs(&log.rows, |r| r.cop_plan.is_some())
        .into_iter()
        .enumerate()
    {
        let path: Vec<(f64, f64)> = thin_out(&log.rows)
            .filter(|r| r.t >= a && r.t < b)
            .filter_map(|r| r.cop_plan.map(|p| (p[0], p[1])))
            .collect();
        let s = chart.draw_series(DashedLineSeries::new(
            path,
            6,
            4,
            PLAN_COLOUR.stroke_width(2),
        ))?;
        if k == 0 {
            s.label("CoP planned (dashed)").legend(|(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new([(0, 0), (7, 0)], PLAN_COLOUR.stroke_width(3))
                    + PathElement::new([(12, 0), (20, 0)], PLAN_COLOUR.stroke_width(3))
            });
        }
    }
    chart
        .draw_series(LineSeries::new(
            thin_out(&log.rows).map(|r| (r.com_pos[0], r.com_pos[1])),
            COM_COLOUR.stroke_width(2),
        ))?
        .label("CoM")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], COM_COLOUR.stroke_width(3)));
    draw_footprint_numbers(&mut chart, log)?;
    if let (Some(t), Some(last)) = (log.fall_time_s, log.rows.last()) {
        chart
            .draw_series([Cross::new(
                (last.com_pos[0], last.com_pos[1]),
                10,
                RED.stroke_width(3),
            )])?
            .label(format!("fall at {t:.3} s"))
            .legend(|(x, y)| Cross::new((x + 10, y), 6, RED.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font(("sans-serif", 18))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

/// The x and y ranges of the top view: the CoM and CoP paths and every sole, padded.
fn top_view_spans(log: &RunLog) -> (Span, Span) {
    let half = log.foot_half;
    let mut feet: Vec<(Foot, [f64; 2])> = footprints(log).iter().map(|f| (f.foot, f.pos)).collect();
    feet.push((Foot::Left, log.initial_feet[0]));
    feet.push((Foot::Right, log.initial_feet[1]));
    let xs = log
        .rows
        .iter()
        .flat_map(|r| [r.com_pos[0], r.cop[0]])
        .chain(
            feet.iter()
                .flat_map(|(_, p)| [p[0] - half[0], p[0] + half[0]]),
        );
    let ys = log
        .rows
        .iter()
        .flat_map(|r| [r.com_pos[1], r.cop[1]])
        .chain(
            feet.iter()
                .flat_map(|(_, p)| [p[1] - half[1], p[1] + half[1]]),
        );
    (
        Span::of(xs).padded(0.08, 0.3),
        Span::of(ys).padded(0.08, 0.3),
    )
}

/// A footprint of the top view: a touchdown, or a footstep of the last plan that the run did not
/// reach.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Footprint {
    /// 1 for the first touchdown; the planned footsteps go on from the last touchdown's number.
    pub number: usize,
    pub foot: Foot,
    pub pos: [f64; 2],
    pub executed: bool,
}

/// The touchdowns in order, then the planned footsteps left unexecuted, numbered on.
pub(crate) fn footprints(log: &RunLog) -> Vec<Footprint> {
    let done = log.touchdowns.iter().map(|t| (t.foot, t.pos, true));
    let planned = log.planned_footsteps.iter().map(|f| (f.foot, f.pos, false));
    done.chain(planned)
        .enumerate()
        .map(|(k, (foot, pos, executed))| Footprint {
            number: k + 1,
            foot,
            pos,
            executed,
        })
        .collect()
}

/// Font size of the footprint numbers (px).
const LABEL_FONT: f64 = 26.0;

/// Width of a footprint number's box (px): a 26 px digit is about 15 px wide.
fn label_width(number: usize) -> i32 {
    15 * number.to_string().len() as i32 + 8
}

/// Height of a footprint number's box (px).
const LABEL_HEIGHT: i32 = 28;

/// Pixel offsets that keep labels of widths `widths` centred at `anchors` (px) from overlapping.
/// Each label, in order, takes the first free place of: its anchor; just outside its sole on the
/// right, then on the left (`side[k]` px from the anchor, the sole's half width plus half the
/// label's and a margin); then one, two, three label heights below or above its anchor; else
/// it stays at its anchor.
pub(crate) fn spread_labels(
    anchors: &[(i32, i32)],
    widths: &[i32],
    side: &[i32],
    height: i32,
) -> Vec<(i32, i32)> {
    let mut placed: Vec<(i32, i32, i32)> = Vec::with_capacity(anchors.len());
    let mut offsets = Vec::with_capacity(anchors.len());
    for ((&(x, y), &w), &sx) in anchors.iter().zip(widths).zip(side) {
        let free = |(dx, dy): (i32, i32)| {
            placed.iter().all(|&(px, py, pw)| {
                (px - (x + dx)).abs() * 2 >= pw + w || (py - (y + dy)).abs() >= height
            })
        };
        let vertical = [1, -1, 2, -2, 3, -3].map(|k| (0, k * height));
        let off = [(0, 0), (sx, 0), (-sx, 0)]
            .into_iter()
            .chain(vertical)
            .find(|&o| free(o))
            .unwrap_or((0, 0));
        placed.push((x + off.0, y + off.1, w));
        offsets.push(off);
    }
    offsets
}

/// Footprints at touchdown and the planned ones left (dashed), then the initial feet as
/// outlines (their numbers: [`draw_footprint_numbers`]).
fn draw_footprints<'a: 'b, 'b>(chart: &mut Chart<'a, 'b>, log: &RunLog) -> PlotResult {
    let half = log.foot_half;
    let prints = footprints(log);
    for f in &prints {
        let c = foot_colour(f.foot);
        let [lo, hi] = sole(f.pos, half);
        if f.executed {
            chart.draw_series([
                Rectangle::new([lo, hi], c.mix(0.18).filled()),
                Rectangle::new([lo, hi], c.stroke_width(2)),
            ])?;
        } else {
            let outline = [lo, (hi.0, lo.1), hi, (lo.0, hi.1), lo];
            chart.draw_series(DashedLineSeries::new(outline, 6, 4, c.stroke_width(2)))?;
        }
    }
    for foot in [Foot::Left, Foot::Right] {
        let c = foot_colour(foot);
        let r = sole(log.initial_feet[foot as usize], half);
        chart
            .draw_series(std::iter::once(Rectangle::new(r, c.stroke_width(4))))?
            .label(format!(
                "{} foot (touchdowns numbered in order)",
                foot.name()
            ))
            .legend(move |(x, y)| {
                EmptyElement::at((x, y))
                    + Rectangle::new([(0, -7), (20, 7)], c.mix(0.25).filled())
                    + Rectangle::new([(0, -7), (20, 7)], c.stroke_width(2))
            });
    }
    chart
        .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())?
        .label("initial feet: thick outline")
        .legend(|(x, y)| Rectangle::new([(x, y - 7), (x + 20, y + 7)], BLACK.stroke_width(3)));
    if prints.iter().any(|f| !f.executed) {
        chart
            .draw_series(std::iter::empty::<Rectangle<(f64, f64)>>())?
            .label("planned, not reached: dashed outline, grey number")
            .legend(|(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new([(0, -7), (8, -7)], PLANNED_STEP_COLOUR.stroke_width(2))
                    + PathElement::new([(12, -7), (20, -7)], PLANNED_STEP_COLOUR.stroke_width(2))
                    + PathElement::new([(0, 7), (8, 7)], PLANNED_STEP_COLOUR.stroke_width(2))
                    + PathElement::new([(12, 7), (20, 7)], PLANNED_STEP_COLOUR.stroke_width(2))
            });
    }
    Ok(())
}

/// The footprint numbers (on top of the paths), placed so that none covers another.
fn draw_footprint_numbers<'a: 'b, 'b>(chart: &mut Chart<'a, 'b>, log: &RunLog) -> PlotResult {
    let prints = footprints(log);
    let anchors: Vec<(i32, i32)> = prints
        .iter()
        .map(|f| chart.backend_coord(&(f.pos[0], f.pos[1])))
        .collect();
    let widths: Vec<i32> = prints.iter().map(|f| label_width(f.number)).collect();
    let side: Vec<i32> = prints
        .iter()
        .zip(&anchors)
        .zip(&widths)
        .map(|((f, a), w)| {
            let edge = chart.backend_coord(&(f.pos[0] + log.foot_half[0], f.pos[1]));
            (edge.0 - a.0).abs() + w / 2 + 4
        })
        .collect();
    let offsets = spread_labels(&anchors, &widths, &side, LABEL_HEIGHT);
    let centre = plotters::style::text_anchor::Pos::new(
        plotters::style::text_anchor::HPos::Center,
        plotters::style::text_anchor::VPos::Center,
    );
    for ((f, (dx, dy)), w) in prints.iter().zip(offsets).zip(&widths) {
        let c = if f.executed {
            foot_colour(f.foot)
        } else {
            PLANNED_STEP_COLOUR
        };
        let style = if f.executed {
            FontStyle::Bold
        } else {
            FontStyle::Italic
        };
        let (hw, hh) = (w / 2, LABEL_HEIGHT / 2 - 1);
        chart.draw_series(std::iter::once(
            EmptyElement::at((f.pos[0], f.pos[1]))
                + Rectangle::new(
                    [(dx - hw, dy - hh), (dx + hw, dy + hh)],
                    WHITE.mix(0.75).filled(),
                )
                + Text::new(
                    f.number.to_string(),
                    (dx, dy),
                    ("sans-serif", LABEL_FONT)
                        .into_font()
                        .style(style)
                        .color(&c)
                        .pos(centre),
                ),
        ))?;
    }
    Ok(())
}

/// Pushes: an arrow from the CoM at the start of each push, the largest 8 % of the plot's width
/// (`width`, m) long.
fn draw_pushes<'a: 'b, 'b>(chart: &mut Chart<'a, 'b>, log: &RunLog, width: f64) -> PlotResult {
    let pushes = runs(&log.rows, |r| r.force != [0.0, 0.0]);
    let starts: Vec<&LogRow> = pushes
        .iter()
        .filter_map(|&(t0, _)| log.rows.iter().find(|r| r.t >= t0))
        .collect();
    let fmax = starts
        .iter()
        .map(|r| r.force[0].hypot(r.force[1]))
        .fold(0.0, f64::max);
    for (k, r) in starts.iter().enumerate() {
        let scale = 0.08 * width / fmax;
        let from = (r.com_pos[0], r.com_pos[1]);
        let tip = (from.0 + r.force[0] * scale, from.1 + r.force[1] * scale);
        let s = chart.draw_series([PathElement::new(
            [from, tip],
            MAGENTA.mix(0.45).stroke_width(2),
        )])?;
        if k == 0 {
            s.label(format!(
                "push [{:.0}, {:.0}] N at {:.2} s (arrow from the CoM)",
                r.force[0], r.force[1], r.t
            ))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], MAGENTA.stroke_width(3)));
        }
        chart.draw_series([Circle::new(tip, 4, MAGENTA.mix(0.6).filled())])?;
    }
    Ok(())
}

/// Extent of the soles in contact along one axis, `None` when no foot is in contact.
fn support_bounds(r: &LogRow, half: [f64; 2], axis: usize) -> Option<(f64, f64)> {
    let mut b: Option<(f64, f64)> = None;
    for i in 0..2 {
        if r.contact[i] {
            let (lo, hi) = (r.feet[i][axis] - half[axis], r.feet[i][axis] + half[axis]);
            b = Some(b.map_or((lo, hi), |(a, c)| (a.min(lo), c.max(hi))));
        }
    }
    b
}

type Panel<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type Chart<'a, 'b> =
    ChartContext<'b, BitMapBackend<'a>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Width of the legend column on the right of the time panels [px].
const LEGEND_WIDTH: i32 = 250;

/// A time panel on `area` (left of its legend column).
fn panel<'a, 'b>(
    area: &'b Panel<'a>,
    t_end: f64,
    span: Span,
    y_desc: &str,
    x_desc: &str,
) -> Result<Chart<'a, 'b>, Box<dyn std::error::Error>> {
    let decimals = match span.width() {
        w if w >= 20.0 => 0,
        w if w >= 2.0 => 1,
        _ => 2,
    };
    let mut chart = ChartBuilder::on(area)
        .margin_left(10)
        .margin_right(15)
        .margin_top(8)
        .margin_bottom(4)
        .x_label_area_size(if x_desc.is_empty() { 26 } else { 50 })
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..t_end, span.lo..span.hi)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 19))
        .x_labels(16)
        .y_labels(6)
        .y_label_formatter(&|v| tick_label(*v, decimals))
        .draw()?;
    Ok(chart)
}

/// A tick label with `decimals` decimals, without a "-0.00".
fn tick_label(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// Every 5th row and the last one (1 ms rows drawn as one thick line show artefacts).
fn thin_out(rows: &[LogRow]) -> impl Iterator<Item = &LogRow> {
    let last = rows.len().saturating_sub(1);
    rows.iter()
        .enumerate()
        .filter(move |(k, _)| k % 5 == 0 || *k == last)
        .map(|(_, r)| r)
}

/// Maximal runs of rows where `pred` holds, as `(t_first, t_after_last)`.
fn runs(rows: &[LogRow], pred: impl Fn(&LogRow) -> bool) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let mut start: Option<f64> = None;
    for r in rows {
        match (pred(r), start) {
            (true, None) => start = Some(r.t),
            (false, Some(t0)) => {
                out.push((t0, r.t));
                start = None;
            }
            _ => {}
        }
    }
    if let (Some(t0), Some(last)) = (start, rows.last()) {
        out.push((t0, last.t + DT_S));
    }
    out
}

/// How a legend entry is drawn.
#[derive(Clone, Copy)]
enum Key {
    Line(RGBColor),
    Dashed(RGBColor),
    Band(RGBAColor),
}

/// Draws legend entries top-down in a legend column.
fn side_legend(area: &Panel<'_>, entries: &[(String, Key)]) -> PlotResult {
    let font = ("sans-serif", 16).into_font();
    for (k, (label, key)) in entries.iter().enumerate() {
        let y = 20 + 22 * k as i32;
        match *key {
            Key::Line(c) => area.draw(&PathElement::new([(6, y), (36, y)], c.stroke_width(3)))?,
            Key::Dashed(c) => {
                for x in [6, 19, 32] {
                    area.draw(&PathElement::new([(x, y), (x + 7, y)], c.stroke_width(3)))?;
                }
            }
            Key::Band(c) => area.draw(&Rectangle::new([(6, y - 7), (36, y + 7)], c.filled()))?,
        }
        area.draw(&Text::new(label.clone(), (44, y - 9), font.clone()))?;
    }
    Ok(())
}

/// Background of a time panel: push intervals shaded, the fall as a red vertical line; returns
/// their legend entries.
fn mark_events<'a: 'b, 'b>(
    chart: &mut Chart<'a, 'b>,
    log: &RunLog,
    span: Span,
) -> Result<Vec<(String, Key)>, Box<dyn std::error::Error>> {
    let mut keys = Vec::new();
    let pushes = runs(&log.rows, |r| r.force != [0.0, 0.0]);
    let band = MAGENTA.mix(0.12);
    chart.draw_series(
        pushes
            .iter()
            .map(|&(a, b)| Rectangle::new([(a, span.lo), (b, span.hi)], band.filled())),
    )?;
    if !pushes.is_empty() {
        keys.push(("push".to_string(), Key::Band(MAGENTA.mix(0.25))));
    }
    if let Some(t) = log.fall_time_s {
        chart.draw_series(LineSeries::new(
            [(t, span.lo), (t, span.hi)],
            RED.stroke_width(2),
        ))?;
        keys.push((format!("fall at {t:.3} s"), Key::Line(RED)));
    }
    Ok(keys)
}

/// `timeseries.png`: stacked panels against time, legends in a column on the right.
pub fn plot_timeseries(path: &Path, log: &RunLog, title: &str) -> PlotResult {
    let root = BitMapBackend::new(path, (1400, 1100)).into_drawing_area();
    root.fill(&WHITE)?;
    let area = root.titled(title, ("sans-serif", 24))?;
    let (w, _) = area.dim_in_pixel();
    let cells = area.split_by_breakpoints([w as i32 - LEGEND_WIDTH], [215, 430, 590, 790, 890]);
    // Row-major: (plot, legend) per panel.
    let panels: Vec<(&Panel<'_>, &Panel<'_>)> = cells.chunks(2).map(|c| (&c[0], &c[1])).collect();
    let t_end = log.rows.last().map_or(1.0, |r| r.t + DT_S);
    for (axis, name) in [(0usize, "x"), (1, "y")] {
        position_panel(panels[axis], log, t_end, axis, name)?;
    }
    cop_error_panel(panels[2], log, t_end)?;
    velocity_panel(panels[3], log, t_end)?;
    contact_panel(panels[4], log, t_end)?;
    push_panel(panels[5], log, t_end)?;
    root.present()?;
    Ok(())
}

/// The CoM, the executed (applied), planned and commanded CoP and the extent of the soles in
/// contact along `axis`.
fn position_panel(
    (plot, legend): (&Panel<'_>, &Panel<'_>),
    log: &RunLog,
    t_end: f64,
    axis: usize,
    name: &str,
) -> PlotResult {
    let rows = &log.rows;
    let half = log.foot_half;
    let values = rows.iter().flat_map(|r| {
        let b = support_bounds(r, half, axis).unwrap_or((r.com_pos[axis], r.com_pos[axis]));
        [r.com_pos[axis], r.cop[axis], b.0, b.1]
    });
    let base = Span::of(values).padded(0.1, 0.05);
    // The command may leave the support far behind: show a little of it, clip the rest.
    let w = base.width();
    let span = Span::of(
        rows.iter()
            .map(|r| r.cop_cmd[axis].clamp(base.lo - 0.3 * w, base.hi + 0.3 * w))
            .chain([base.lo, base.hi]),
    );
    let mut chart = panel(plot, t_end, span, &format!("{name} [m]"), "")?;
    let mut keys = mark_events(&mut chart, log, span)?;
    for sel in [0, 1] {
        chart.draw_series(LineSeries::new(
            rows.iter().filter_map(|r| {
                support_bounds(r, half, axis).map(|b| (r.t, if sel == 0 { b.0 } else { b.1 }))
            }),
            SUPPORT_COLOUR.stroke_width(2),
        ))?;
    }
    let inside = |r: &LogRow| (span.lo..=span.hi).contains(&r.cop_cmd[axis]);
    for (a, b) in runs(rows, inside) {
        chart.draw_series(LineSeries::new(
            rows.iter()
                .filter(|r| r.t >= a && r.t < b)
                .map(|r| (r.t, r.cop_cmd[axis])),
            CMD_COLOUR.stroke_width(1),
        ))?;
    }
    chart.draw_series(LineSeries::new(
        rows.iter().map(|r| (r.t, r.cop[axis])),
        COP_COLOUR.stroke_width(2),
    ))?;
    for (a, b) in runs(rows, |r| r.cop_plan.is_some()) {
        let planned: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.t >= a && r.t < b)
            .filter_map(|r| r.cop_plan.map(|p| (r.t, p[axis])))
            .collect();
        chart.draw_series(DashedLineSeries::new(
            planned,
            6,
            4,
            PLAN_COLOUR.stroke_width(2),
        ))?;
    }
    chart.draw_series(LineSeries::new(
        rows.iter().map(|r| (r.t, r.com_pos[axis])),
        COM_COLOUR.stroke_width(2),
    ))?;
    keys.extend([
        (format!("CoM {name}"), Key::Line(COM_COLOUR)),
        (format!("CoP {name} executed"), Key::Line(COP_COLOUR)),
        (format!("CoP {name} planned"), Key::Dashed(PLAN_COLOUR)),
        (format!("CoP {name} commanded"), Key::Line(CMD_COLOUR)),
        (
            "support: soles in contact".to_string(),
            Key::Line(SUPPORT_COLOUR),
        ),
    ]);
    side_legend(legend, &keys)
}

/// The executed CoP minus the planned one, both axes (mm); a gap where no plan covers the step.
fn cop_error_panel(
    (plot, legend): (&Panel<'_>, &Panel<'_>),
    log: &RunLog,
    t_end: f64,
) -> PlotResult {
    let rows = &log.rows;
    let err = |r: &LogRow, axis: usize| r.cop_plan.map(|p| (r.cop[axis] - p[axis]) * 1e3);
    let values = rows.iter().flat_map(|r| [err(r, 0), err(r, 1)]).flatten();
    let span = Span::of(values.chain([0.0])).padded(0.1, 2.0);
    let mut chart = panel(plot, t_end, span, "CoP − plan [mm]", "")?;
    let mut keys = mark_events(&mut chart, log, span)?;
    chart.draw_series(LineSeries::new(
        [(0.0, 0.0), (t_end, 0.0)],
        SUPPORT_COLOUR.stroke_width(1),
    ))?;
    for (a, b) in runs(rows, |r| r.cop_plan.is_some()) {
        for (axis, c) in [(0usize, COM_COLOUR), (1, LEFT_COLOUR)] {
            chart.draw_series(LineSeries::new(
                rows.iter()
                    .filter(|r| r.t >= a && r.t < b)
                    .filter_map(|r| err(r, axis).map(|e| (r.t, e))),
                c.stroke_width(2),
            ))?;
        }
    }
    keys.extend([
        ("x: executed − planned".to_string(), Key::Line(COM_COLOUR)),
        ("y: executed − planned".to_string(), Key::Line(LEFT_COLOUR)),
        (
            "(gap: no planned state)".to_string(),
            Key::Band(WHITE.mix(0.0)),
        ),
    ]);
    side_legend(legend, &keys)
}

/// The CoM velocity and its reference, both axes.
fn velocity_panel(
    (plot, legend): (&Panel<'_>, &Panel<'_>),
    log: &RunLog,
    t_end: f64,
) -> PlotResult {
    let rows = &log.rows;
    let values = rows
        .iter()
        .flat_map(|r| [r.com_vel[0], r.com_vel[1], r.vel_ref[0], r.vel_ref[1]]);
    let span = Span::of(values).padded(0.1, 0.1);
    let mut chart = panel(plot, t_end, span, "velocity [m/s]", "")?;
    let mut keys = mark_events(&mut chart, log, span)?;
    for (axis, c, rc, name) in [
        (0usize, COM_COLOUR, REF_COLOUR, "x"),
        (1, LEFT_COLOUR, REF_Y_COLOUR, "y"),
    ] {
        chart.draw_series(LineSeries::new(
            rows.iter().map(|r| (r.t, r.com_vel[axis])),
            c.stroke_width(2),
        ))?;
        chart.draw_series(DashedLineSeries::new(
            rows.iter().map(|r| (r.t, r.vel_ref[axis])),
            8,
            5,
            rc.stroke_width(2),
        ))?;
        keys.push((format!("CoM v{name}"), Key::Line(c)));
        keys.push((format!("reference v{name}"), Key::Dashed(rc)));
    }
    side_legend(legend, &keys)
}

/// One bar per foot while it is in contact.
fn contact_panel((plot, legend): (&Panel<'_>, &Panel<'_>), log: &RunLog, t_end: f64) -> PlotResult {
    let mut chart = ChartBuilder::on(plot)
        .margin_left(10)
        .margin_right(15)
        .margin_top(4)
        .margin_bottom(4)
        .x_label_area_size(26)
        .y_label_area_size(90)
        .build_cartesian_2d(0.0..t_end, 0.0..2.0)?;
    chart
        .configure_mesh()
        .y_desc("contact")
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 19))
        .x_labels(16)
        .y_labels(5)
        .disable_y_mesh()
        .y_label_formatter(&|v: &f64| {
            if (v - 0.5).abs() < 1e-6 {
                "right".into()
            } else if (v - 1.5).abs() < 1e-6 {
                "left".into()
            } else {
                String::new()
            }
        })
        .draw()?;
    mark_events(&mut chart, log, Span { lo: 0.0, hi: 2.0 })?;
    let px_per_s = f64::from(chart.plotting_area().dim_in_pixel().0) / t_end;
    let font = ("sans-serif", 15)
        .into_font()
        .style(FontStyle::Bold)
        .color(&WHITE)
        .pos(plotters::style::text_anchor::Pos::new(
            plotters::style::text_anchor::HPos::Left,
            plotters::style::text_anchor::VPos::Center,
        ));
    for foot in [Foot::Left, Foot::Right] {
        let base = if foot == Foot::Left { 1.0 } else { 0.0 };
        let c = foot_colour(foot);
        let bars = contact_bars(&log.rows, foot);
        chart.draw_series(
            bars.iter()
                .map(|&(a, b)| Rectangle::new([(a, base + 0.15), (b, base + 0.85)], c.filled())),
        )?;
        for (number, t, len_s) in bar_numbers(log, foot, &bars) {
            let text = number.to_string();
            if len_s * px_per_s < f64::from(9 * text.len() as i32 + 8) {
                continue;
            }
            chart.draw_series(std::iter::once(
                EmptyElement::at((t, base + 0.5)) + Text::new(text, (4, 0), font.clone()),
            ))?;
        }
    }
    side_legend(
        legend,
        &[
            (
                "bars: foot in contact".to_string(),
                Key::Band(SUPPORT_COLOUR.mix(1.0)),
            ),
            (
                "n: touchdown n (top view)".to_string(),
                Key::Band(WHITE.mix(0.0)),
            ),
        ],
    )
}

/// The intervals `(start, end)` (s) in which `foot` is in contact.
pub(crate) fn contact_bars(rows: &[LogRow], foot: Foot) -> Vec<(f64, f64)> {
    runs(rows, |r| r.contact[foot as usize])
}

/// The touchdowns of `foot` that start one of its contact `bars` (`(start, end)` s): the
/// touchdown's number (as in the top view), the bar's start and its length (s).
pub(crate) fn bar_numbers(log: &RunLog, foot: Foot, bars: &[(f64, f64)]) -> Vec<(usize, f64, f64)> {
    log.touchdowns
        .iter()
        .enumerate()
        .filter(|(_, td)| td.foot == foot)
        .filter_map(|(k, td)| {
            bars.iter()
                .find(|&&(a, _)| (a - td.t).abs() <= 1.5 * DT_S)
                .map(|&(a, b)| (k + 1, a, b - a))
        })
        .collect()
}

/// The push force, both axes.
fn push_panel((plot, legend): (&Panel<'_>, &Panel<'_>), log: &RunLog, t_end: f64) -> PlotResult {
    let rows = &log.rows;
    let values = rows.iter().flat_map(|r| [r.force[0], r.force[1]]);
    let span = Span::of(values.chain([0.0])).padded(0.15, 10.0);
    let mut chart = panel(plot, t_end, span, "push [N]", "t [s]")?;
    mark_events(&mut chart, log, span)?;
    chart.draw_series(LineSeries::new(
        rows.iter().map(|r| (r.t, r.force[0])),
        COM_COLOUR.stroke_width(2),
    ))?;
    chart.draw_series(LineSeries::new(
        rows.iter().map(|r| (r.t, r.force[1])),
        LEFT_COLOUR.stroke_width(2),
    ))?;
    side_legend(
        legend,
        &[
            ("force x".to_string(), Key::Line(COM_COLOUR)),
            ("force y".to_string(), Key::Line(LEFT_COLOUR)),
        ],
    )
}
