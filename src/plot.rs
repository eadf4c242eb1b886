//! Plots of runs and experiments, as SVG: the Fig. 10-style trajectory
//! over the map, and line plots of a quantity over time (Fig. 7c/7d).
//!
//! The launcher's glue: it draws what `stack::run` returned and nothing
//! else, with plotters' SVG backend.

use interfaces::maps::GridMap;
use interfaces::messages::NavGoal;
use plotters::prelude::*;
use sim_backend::TrajectoryRow;

/// A plot that could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("drawing {what}: {message}")]
pub struct PlotError {
    what: &'static str,
    message: String,
}

fn plot_error(what: &'static str) -> impl Fn(String) -> PlotError {
    move |message| PlotError { what, message }
}

/// The colour a behaviour is drawn in, as in Fig. 10f.
fn behaviour_colour(b: &str) -> RGBColor {
    match b {
        "auto_move" => RGBColor(31, 119, 180),
        "contour_tracking" => RGBColor(255, 127, 14),
        "auto_mapping" => RGBColor(44, 160, 44),
        _ => RGBColor(120, 120, 120),
    }
}

/// The behaviour active at `t`, from the switches (time, behaviour).
pub fn behaviour_at(switches: &[(f64, String)], t: f64) -> &str {
    switches
        .iter()
        .take_while(|s| s.0 <= t + 1e-9)
        .last()
        .map_or("", |s| s.1.as_str())
}

/// What the trajectory plot shows.
pub struct TrajectoryPlot<'a> {
    /// The map the robot was given.
    pub map: &'a GridMap,
    /// One row per tick: truth, estimate, people, objects.
    pub rows: &'a [TrajectoryRow],
    /// When each behaviour took over.
    pub switches: &'a [(f64, String)],
    /// The goals.
    pub goals: &'a [NavGoal],
    /// The title.
    pub title: &'a str,
}

/// The trajectory plot as SVG text: the map's occupied cells, the true
/// path coloured by the behaviour driving it, the estimated path, the
/// people's tracks, the objects where they ended up, and the goals.
pub fn trajectory_svg(p: &TrajectoryPlot<'_>) -> Result<String, PlotError> {
    let err = plot_error("the trajectory");
    let mut svg = String::new();
    let m = p.map;
    let ((x0, y0, x1, y1), size) = frame(m);
    let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
    let mut chart = map_chart(&root, m, (x0, y0, x1, y1), p.title).map_err(&err)?;
    // People's tracks, thin and light.
    let mut people: std::collections::BTreeMap<u32, Vec<(f64, f64)>> = Default::default();
    for row in p.rows.iter().step_by(5) {
        for &(id, x, y) in &row.people {
            people.entry(id).or_default().push((x, y));
        }
    }
    let person = RGBColor(214, 39, 40);
    for track in people.values() {
        chart
            .draw_series(LineSeries::new(track.iter().copied(), person.mix(0.25)))
            .map_err(|e| err(e.to_string()))?;
        if let Some(&end) = track.last() {
            chart
                .draw_series([Circle::new(end, 5, person.filled())])
                .map_err(|e| err(e.to_string()))?;
        }
    }
    // The estimate, under the truth.
    let estimate: Vec<(f64, f64)> = p
        .rows
        .iter()
        .filter_map(|r| r.estimate.map(|e| (e.x, e.y)))
        .collect();
    chart
        .draw_series(LineSeries::new(estimate, BLACK.mix(0.35)))
        .map_err(|e| err(e.to_string()))?
        .label("estimate")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], BLACK.mix(0.35)));
    // The truth, one series per stretch of one behaviour.
    let mut stretch: Vec<(f64, f64)> = Vec::new();
    let mut current = None;
    let mut labelled = std::collections::BTreeSet::new();
    for row in p.rows {
        let b = behaviour_at(p.switches, row.t.as_secs_f64());
        if current != Some(b) && !stretch.is_empty() {
            let last = *stretch.last().unwrap_or(&(0.0, 0.0));
            draw_stretch(&mut chart, &stretch, current.unwrap_or(""), &mut labelled)
                .map_err(&err)?;
            stretch = vec![last];
        }
        current = Some(b);
        stretch.push((row.truth.x, row.truth.y));
    }
    draw_stretch(&mut chart, &stretch, current.unwrap_or(""), &mut labelled).map_err(&err)?;
    // Objects where they ended up, and the goals.
    if let Some(last) = p.rows.last() {
        chart
            .draw_series(last.objects.iter().map(|(id, o)| {
                EmptyElement::at((o.x, o.y))
                    + Rectangle::new([(-4, -4), (4, 4)], RGBColor(148, 103, 189).filled())
                    + Text::new(format!("{id}"), (6, -6), ("sans-serif", 12))
            }))
            .map_err(|e| err(e.to_string()))?;
    }
    chart
        .draw_series(p.goals.iter().map(|g| {
            EmptyElement::at((g.pose.x, g.pose.y))
                + Cross::new((0, 0), 7, RGBColor(0, 150, 0).stroke_width(3))
        }))
        .map_err(|e| err(e.to_string()))?;
    finish(&mut chart, &root).map_err(&err)?;
    drop(chart);
    drop(root);
    Ok(svg)
}

/// Draws the legend and writes the picture out.
fn finish<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    root: &DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
) -> Result<(), String> {
    legend(chart)?;
    root.present().map_err(|e| e.to_string())
}

/// The series' legend, without writing the document out: for one chart of
/// several on a page, whose page is presented once, at the end (presenting
/// a part of it ends the SVG document there).
fn legend<'a, 'b: 'a>(chart: &mut Chart<'a, 'b>) -> Result<(), String> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())
}

/// The map's occupied cells, one rectangle per run of them along a row.
fn draw_walls(chart: &mut Chart<'_, '_>, m: &GridMap) -> Result<(), String> {
    let (x0, y0) = (m.origin.x, m.origin.y);
    let wall = RGBColor(60, 60, 60).filled();
    let mut runs = Vec::new();
    for r in 0..m.height {
        let mut c = 0;
        while c < m.width {
            if m.cells[r * m.width + c] >= 50 {
                let start = c;
                while c < m.width && m.cells[r * m.width + c] >= 50 {
                    c += 1;
                }
                let (ax, ay) = (
                    x0 + start as f64 * m.resolution,
                    y0 + r as f64 * m.resolution,
                );
                let (bx, by) = (x0 + c as f64 * m.resolution, ay + m.resolution);
                runs.push(Rectangle::new([(ax, ay), (bx, by)], wall));
            } else {
                c += 1;
            }
        }
    }
    chart.draw_series(runs).map_err(|e| e.to_string())?;
    Ok(())
}

/// A chart over the map's extent, titled, with its axes in metres and the
/// map's walls drawn.
fn map_chart<'a, 'b>(
    root: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    m: &GridMap,
    (x0, y0, x1, y1): (f64, f64, f64, f64),
    title: &str,
) -> Result<Chart<'a, 'b>, String> {
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(40)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (m)")
        .y_desc("y (m)")
        .draw()
        .map_err(|e| e.to_string())?;
    draw_walls(&mut chart, m)?;
    Ok(chart)
}

/// The map's extent, and the picture's size for it.
fn frame(m: &GridMap) -> ((f64, f64, f64, f64), (u32, u32)) {
    let (x0, y0) = (m.origin.x, m.origin.y);
    let (x1, y1) = (
        x0 + m.width as f64 * m.resolution,
        y0 + m.height as f64 * m.resolution,
    );
    // Pixels per metre chosen so that the longer side is about 1200 px.
    let scale = 1200.0 / (x1 - x0).max(y1 - y0).max(1e-6);
    let size = (
        ((x1 - x0) * scale) as u32 + 80,
        ((y1 - y0) * scale) as u32 + 110,
    );
    ((x0, y0, x1, y1), size)
}

/// The object map before and after an update, over the grid map, beside
/// the objects' true poses: (id, x, y) each.
pub fn object_maps_svg(
    m: &GridMap,
    before: &[(u32, f64, f64)],
    after: &[(u32, f64, f64)],
    truth: &[(u32, interfaces::geometry::Pose2D)],
    title: &str,
) -> Result<String, PlotError> {
    let err = plot_error("the object maps");
    let mut svg = String::new();
    let ((x0, y0, x1, y1), size) = frame(m);
    let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
    let mut chart = map_chart(&root, m, (x0, y0, x1, y1), title).map_err(&err)?;
    let purple = RGBColor(148, 103, 189);
    let green = RGBColor(0, 150, 0);
    chart
        .draw_series(
            truth
                .iter()
                .map(|&(_, p)| Circle::new((p.x, p.y), 9, BLACK.stroke_width(1))),
        )
        .map_err(|e| err(e.to_string()))?
        .label("true pose")
        .legend(|(x, y)| Circle::new((x + 8, y), 5, BLACK.stroke_width(1)));
    chart
        .draw_series(before.iter().map(|&(id, x, y)| {
            EmptyElement::at((x, y))
                + Rectangle::new([(-5, -5), (5, 5)], purple.stroke_width(2))
                + Text::new(format!("{id}"), (7, -14), ("sans-serif", 12))
        }))
        .map_err(|e| err(e.to_string()))?
        .label("object map before")
        .legend(move |(x, y)| {
            Rectangle::new([(x + 3, y - 5), (x + 13, y + 5)], purple.stroke_width(2))
        });
    chart
        .draw_series(
            after
                .iter()
                .map(|&(_, x, y)| Circle::new((x, y), 4, green.filled())),
        )
        .map_err(|e| err(e.to_string()))?
        .label("object map after")
        .legend(move |(x, y)| Circle::new((x + 8, y), 4, green.filled()));
    finish(&mut chart, &root).map_err(&err)?;
    drop(chart);
    drop(root);
    Ok(svg)
}

type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn draw_stretch(
    chart: &mut Chart<'_, '_>,
    points: &[(f64, f64)],
    behaviour: &str,
    labelled: &mut std::collections::BTreeSet<String>,
) -> Result<(), String> {
    let colour = behaviour_colour(behaviour);
    let series = chart
        .draw_series(LineSeries::new(
            points.iter().copied(),
            colour.stroke_width(3),
        ))
        .map_err(|e| e.to_string())?;
    if labelled.insert(behaviour.to_string()) {
        let name = if behaviour.is_empty() {
            "idle"
        } else {
            behaviour
        };
        series
            .label(name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], colour.stroke_width(3)));
    }
    Ok(())
}

/// One line of a line plot: its name and (x, y) points.
pub struct Line<'a> {
    /// The legend's name.
    pub name: &'a str,
    /// The points.
    pub points: Vec<(f64, f64)>,
}

/// A line plot of `lines`, as SVG text.
pub fn lines_svg(
    title: &str,
    x_desc: &str,
    y_desc: &str,
    lines: &[Line<'_>],
) -> Result<String, PlotError> {
    let err = plot_error("a line plot");
    let mut svg = String::new();
    let all = lines.iter().flat_map(|l| l.points.iter());
    let (mut xmax, mut ymax) = (1e-9_f64, 1e-9_f64);
    for &(x, y) in all {
        if x.is_finite() && y.is_finite() {
            xmax = xmax.max(x);
            ymax = ymax.max(y);
        }
    }
    let root = SVGBackend::with_string(&mut svg, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..xmax, 0.0..ymax * 1.1)
        .map_err(|e| err(e.to_string()))?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(y_desc)
        .draw()
        .map_err(|e| err(e.to_string()))?;
    for (i, l) in lines.iter().enumerate() {
        let colour = Palette99::pick(i).to_rgba();
        chart
            .draw_series(LineSeries::new(
                l.points
                    .iter()
                    .copied()
                    .filter(|p| p.0.is_finite() && p.1.is_finite()),
                colour.stroke_width(2),
            ))
            .map_err(|e| err(e.to_string()))?
            .label(l.name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], colour.stroke_width(2)));
    }
    finish(&mut chart, &root).map_err(&err)?;
    drop(chart);
    drop(root);
    Ok(svg)
}

/// What the eval's report shows: per policy (outer) and family (inner),
/// the success rate with its 95% interval and the times to the goal.
pub struct EvalPlot<'a> {
    /// The families, along the x axis.
    pub families: &'a [String],
    /// The policies, one colour each.
    pub policies: &'a [&'a str],
    /// `[policy][family]`: the success rate and its interval.
    pub success: &'a [Vec<(f64, [f64; 2])>],
    /// `[policy][family]`: the successful runs' times to the goal, s.
    pub times: &'a [Vec<Vec<f64>>],
}

fn policy_colour(i: usize) -> RGBColor {
    [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
    ][i % 4]
}

/// A chart with one unit of x per family, named under its middle, and y
/// from 0 to `ymax`.
fn family_chart<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    caption: &str,
    y_desc: &str,
    ymax: f64,
    families: &[String],
) -> Result<Chart<'a, 'b>, String> {
    let nf = families.len().max(1) as f64;
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..nf, 0.0..ymax)
        .map_err(|e| e.to_string())?;
    let label = |x: &f64| {
        let i = x.floor();
        if (x - i - 0.5).abs() < 1e-6 && i >= 0.0 && (i as usize) < families.len() {
            families[i as usize].replace('_', " ")
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(families.len() * 2 + 1)
        .x_label_formatter(&label)
        .y_desc(y_desc)
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(chart)
}

/// The eval's report as SVG text: success rates with their intervals per
/// family and policy (left), and the time-to-goal distributions as boxes
/// from the 5th to the 95th percentile, quartiles and median (right).
pub fn eval_svg(p: &EvalPlot<'_>) -> Result<String, PlotError> {
    let err = plot_error("the eval report");
    let mut svg = String::new();
    let root = SVGBackend::with_string(&mut svg, (1400, 560)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (left, right) = root.split_horizontally(700);
    let np = p.policies.len().max(1) as f64;
    let width = 0.8 / np;
    let x_of = |f: usize, k: usize| f as f64 + 0.1 + width * k as f64;
    {
        let mut chart = family_chart(
            &left,
            "success rate, 95% interval",
            "success rate",
            1.05,
            p.families,
        )
        .map_err(&err)?;
        for (k, name) in p.policies.iter().enumerate() {
            let colour = policy_colour(k);
            let bars = p.success.get(k).cloned().unwrap_or_default();
            chart
                .draw_series(bars.iter().enumerate().map(|(f, &(rate, _))| {
                    Rectangle::new(
                        [(x_of(f, k), 0.0), (x_of(f, k) + width * 0.9, rate)],
                        colour.filled(),
                    )
                }))
                .map_err(|e| err(e.to_string()))?
                .label(*name)
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 5), (x + 12, y + 5)], colour.filled())
                });
            chart
                .draw_series(bars.iter().enumerate().map(|(f, &(_, [lo, hi]))| {
                    let x = x_of(f, k) + width * 0.45;
                    PathElement::new([(x, lo), (x, hi)], BLACK.stroke_width(2))
                }))
                .map_err(|e| err(e.to_string()))?;
        }
        legend(&mut chart).map_err(&err)?;
    }
    {
        let tmax = p
            .times
            .iter()
            .flatten()
            .flatten()
            .copied()
            .filter(|t| t.is_finite())
            .fold(1.0_f64, f64::max);
        let mut chart = family_chart(
            &right,
            "time to goal (successful runs)",
            "simulated seconds",
            tmax * 1.05,
            p.families,
        )
        .map_err(&err)?;
        for (k, name) in p.policies.iter().enumerate() {
            let colour = policy_colour(k);
            let families = p.times.get(k).cloned().unwrap_or_default();
            let mut boxes = Vec::new();
            for (f, ts) in families.iter().enumerate() {
                let q = |x| crate::eval::summary::quantile(ts, x);
                let (Some(p5), Some(q1), Some(med), Some(q3), Some(p95)) =
                    (q(0.05), q(0.25), q(0.5), q(0.75), q(0.95))
                else {
                    continue;
                };
                let (x0, x1) = (x_of(f, k), x_of(f, k) + width * 0.9);
                let xm = 0.5 * (x0 + x1);
                boxes.push(PathElement::new(
                    [(xm, p5), (xm, q1)],
                    colour.stroke_width(1),
                ));
                boxes.push(PathElement::new(
                    [(xm, q3), (xm, p95)],
                    colour.stroke_width(1),
                ));
                boxes.push(PathElement::new(
                    [(x0, q1), (x1, q1), (x1, q3), (x0, q3), (x0, q1)],
                    colour.stroke_width(2),
                ));
                boxes.push(PathElement::new(
                    [(x0, med), (x1, med)],
                    BLACK.stroke_width(2),
                ));
            }
            chart
                .draw_series(boxes)
                .map_err(|e| err(e.to_string()))?
                .label(*name)
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 16, y)], colour.stroke_width(2))
                });
        }
        legend(&mut chart).map_err(&err)?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    drop(left);
    drop(right);
    drop(root);
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eval_report_is_one_svg_document_with_both_panels() {
        let families = vec!["crowds".to_string(), "mix".to_string()];
        let svg = eval_svg(&EvalPlot {
            families: &families,
            policies: &["gspn", "bt"],
            success: &[
                vec![(0.9, [0.8, 0.95]), (1.0, [0.9, 1.0])],
                vec![(0.5, [0.3, 0.7]), (0.7, [0.5, 0.85])],
            ],
            times: &[
                vec![vec![30.0, 40.0, 50.0], vec![20.0]],
                vec![vec![35.0], vec![]],
            ],
        })
        .expect("drawn");
        assert_eq!(svg.matches("<svg").count(), 1);
        assert_eq!(svg.matches("</svg>").count(), 1);
        assert!(
            svg.trim_end().ends_with("</svg>"),
            "nothing after the document"
        );
        assert!(svg.contains("success rate") && svg.contains("time to goal"));
    }
}
