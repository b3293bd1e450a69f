//! `polar.png`: the largest recovered push from standstill per direction against the
//! capturability bounds, in the plane of the force (x forward, y left; the distance from the
//! centre is the force in N, the angle its direction).

use std::path::Path;

use plotters::prelude::*;

use super::cases::unit;
use super::report::SweepReport;

type PlotResult = Result<(), Box<dyn std::error::Error>>;

const UNLIMITED_COLOUR: RGBColor = RGBColor(31, 119, 180);
const GRID_COLOUR: RGBColor = RGBColor(44, 160, 44);
const ZERO_COLOUR: RGBColor = RGBColor(150, 150, 150);
const RECOVERED_COLOUR: RGBColor = RGBColor(214, 39, 40);
const MESH_COLOUR: RGBColor = RGBColor(225, 225, 225);

/// The point of force `f` along `angle_deg`.
fn at(angle_deg: f64, f: f64) -> (f64, f64) {
    let u = unit(angle_deg);
    (f * u[0], f * u[1])
}

/// A closed curve through `(angle, force)` points, in angle order.
fn closed(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut v: Vec<(f64, f64)> = points.iter().map(|&(a, f)| at(a, f)).collect();
    if let Some(&first) = v.first() {
        v.push(first);
    }
    v
}

/// A round step for the circles of the polar grid, about a fifth of `r`.
fn ring_step(r: f64) -> f64 {
    let raw = r / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 2.5, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|&s| s >= raw)
        .unwrap_or(10.0 * mag)
}

/// Draws `polar.png` from `report`.
pub fn polar(path: &Path, report: &SweepReport) -> PlotResult {
    let root = BitMapBackend::new(path, (1100, 1000)).into_drawing_area();
    root.fill(&WHITE)?;
    let area = root.titled(
        "Largest recovered push from standstill (0.1 s) against the capturability bound",
        ("sans-serif", 26),
    )?;
    let b = &report.bounds;
    let unlimited: Vec<(f64, f64)> = b
        .iter()
        .map(|d| (d.angle_deg, d.unlimited.infinite_n))
        .collect();
    let grid: Vec<(f64, f64)> = b.iter().map(|d| (d.angle_deg, d.grid.infinite_n)).collect();
    let zero: Vec<(f64, f64)> = b.iter().map(|d| (d.angle_deg, d.zero_step_n)).collect();
    let recovered: Vec<(f64, f64)> = report
        .standstill
        .iter()
        .filter_map(|c| c.search.as_ref().map(|s| (c.angle_deg, s.max_recovered_n)))
        .collect();
    let r_max = unlimited
        .iter()
        .chain(&recovered)
        .map(|p| p.1)
        .fold(10.0, f64::max)
        * 1.12;
    let build = |rx: f64, ry: f64| {
        ChartBuilder::on(&area)
            .margin(20)
            .x_label_area_size(55)
            .y_label_area_size(75)
            .build_cartesian_2d(-rx..rx, -ry..ry)
    };
    // Equal scales: widen the axis with fewer newtons per pixel.
    let (w, h) = build(r_max, r_max)?.plotting_area().dim_in_pixel();
    let (w, h) = (f64::from(w), f64::from(h));
    let (rx, ry) = if w >= h {
        (r_max * w / h, r_max)
    } else {
        (r_max, r_max * h / w)
    };
    let mut chart = build(rx, ry)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("force along x, forward [N]")
        .y_desc("force along y, left [N]")
        .label_style(("sans-serif", 17))
        .axis_desc_style(("sans-serif", 21))
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .draw()?;
    polar_grid(&mut chart, r_max)?;

    chart
        .draw_series(LineSeries::new(closed(&zero), ZERO_COLOUR.stroke_width(2)))?
        .label("bound, 0 steps (stand)")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 24, y)], ZERO_COLOUR.stroke_width(3)));
    chart
        .draw_series(LineSeries::new(
            closed(&unlimited),
            UNLIMITED_COLOUR.stroke_width(3),
        ))?
        .label("bound, any number of steps, no double support")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 24, y)], UNLIMITED_COLOUR.stroke_width(3)));
    let t_ds = report.settings.grid_double_support_s;
    chart
        .draw_series(LineSeries::new(closed(&grid), GRID_COLOUR.stroke_width(3)))?
        .label(format!(
            "bound, any number of steps, {t_ds} s double support"
        ))
        .legend(|(x, y)| PathElement::new([(x, y), (x + 24, y)], GRID_COLOUR.stroke_width(3)));
    if recovered.len() >= 3 {
        chart.draw_series(LineSeries::new(
            closed(&recovered),
            RECOVERED_COLOUR.mix(0.6).stroke_width(2),
        ))?;
    }
    chart
        .draw_series(
            recovered
                .iter()
                .map(|&(a, f)| Circle::new(at(a, f), 6, RECOVERED_COLOUR.filled())),
        )?
        .label("largest recovered force (sweep)")
        .legend(|(x, y)| Circle::new((x + 12, y), 6, RECOVERED_COLOUR.filled()));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .label_font(("sans-serif", 17))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}

type Chart<'a, 'b> = ChartContext<
    'b,
    BitMapBackend<'a>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Circles of constant force (labelled in N) and the rays of the 8 push directions (labelled in
/// degrees).
fn polar_grid(chart: &mut Chart<'_, '_>, r_max: f64) -> PlotResult {
    let step = ring_step(r_max);
    let mut r = step;
    while r < r_max {
        let circle: Vec<(f64, f64)> = (0..=180).map(|k| at(2.0 * k as f64, r)).collect();
        chart.draw_series(LineSeries::new(circle, MESH_COLOUR.stroke_width(1)))?;
        chart.draw_series(std::iter::once(Text::new(
            format!("{r:.0} N"),
            at(100.0, r),
            ("sans-serif", 15)
                .into_font()
                .color(&RGBColor(120, 120, 120)),
        )))?;
        r += step;
    }
    for k in 0..8 {
        let a = 45.0 * f64::from(k);
        chart.draw_series(LineSeries::new(
            [(0.0, 0.0), at(a, r_max)],
            MESH_COLOUR.stroke_width(1),
        ))?;
        let label = match k {
            0 => "0° forward".to_string(),
            2 => "90° left".to_string(),
            4 => "180° back".to_string(),
            6 => "270° right".to_string(),
            _ => format!("{a:.0}°"),
        };
        chart.draw_series(std::iter::once(Text::new(
            label,
            at(a, 0.93 * r_max),
            ("sans-serif", 16).into_font().color(&RGBColor(90, 90, 90)),
        )))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rings_are_round() {
        assert_eq!(ring_step(240.0), 50.0);
        assert_eq!(ring_step(100.0), 20.0);
        assert_eq!(ring_step(60.0), 20.0);
        assert_eq!(ring_step(11.0), 2.5);
        let c = closed(&[(0.0, 1.0), (90.0, 2.0)]);
        assert_eq!(c, [(1.0, 0.0), (0.0, 2.0), (1.0, 0.0)]);
    }
}
