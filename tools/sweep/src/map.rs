//! Success maps: per matrix of one or two axes, one cell per run coloured by its verdict
//! (green ok, grey refused, red failed, black error), the worst friction-cone margin of the
//! loaded grasp written in the cell (an ok cell's green the deeper the larger the margin),
//! and an orange frame with a corner dot where the verdict differs from the expectation.
//! The first axis runs along x, the second along y (its first value at the bottom). Drawn
//! once to PNG and once to SVG with plotters, with the report's font (no system fonts).

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::SweepError;
use crate::classify::Verdict;
use crate::expect::Expect;

/// The font of `handarm-report` (a subset of DejaVu Sans, license beside it).
static FONT: &[u8] = include_bytes!("../../report/fonts/HandarmSans.ttf");
const FAMILY: &str = "sans-serif";
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        for style in [FontStyle::Normal, FontStyle::Bold] {
            // compiled in and known good; a failure would show as missing text
            let _ = plotters::style::register_font(FAMILY, style, FONT);
        }
    });
}

const CELL_W: i32 = 140;
const CELL_H: i32 = 66;
const LEFT: i32 = 160;
const TOP: i32 = 56;
const BOTTOM: i32 = 112;
const RIGHT: i32 = 30;
const MIN_W: i32 = 720;
const GREEN: RGBColor = RGBColor(44, 160, 44);
const GREY: RGBColor = RGBColor(165, 165, 165);
const RED: RGBColor = RGBColor(214, 39, 40);
const BLACK: RGBColor = RGBColor(25, 25, 25);
const ORANGE: RGBColor = RGBColor(255, 140, 0);
const DARK: RGBColor = RGBColor(40, 40, 40);
const FAINT: RGBColor = RGBColor(90, 90, 90);
const INK_DARK: RGBColor = RGBColor(0, 0, 0);
const INK_LIGHT: RGBColor = RGBColor(255, 255, 255);

/// One axis of a map: its name and the label of each of its values.
#[derive(Debug, Clone, PartialEq)]
pub struct MapAxis {
    /// the axis name
    pub name: String,
    /// one label per value, in order
    pub labels: Vec<String>,
}

/// One run's cell.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    /// column (index of the first axis's value)
    pub x: usize,
    /// row (index of the second axis's value; 0 for a one-axis map)
    pub y: usize,
    /// the verdict
    pub verdict: Verdict,
    /// the expectation
    pub expected: Expect,
    /// worst friction-cone margin over the loaded grasp, rad
    pub margin: Option<f64>,
}

/// A map to draw.
#[derive(Debug, Clone, PartialEq)]
pub struct Map {
    /// file stem: `<stem>.png`, `<stem>.svg`
    pub stem: String,
    /// the title
    pub title: String,
    /// the first axis
    pub x: MapAxis,
    /// the second axis (none: one row)
    pub y: Option<MapAxis>,
    /// the cells of the runs that finished
    pub cells: Vec<Cell>,
}

impl Map {
    fn rows(&self) -> usize {
        self.y.as_ref().map_or(1, |y| y.labels.len().max(1))
    }

    /// The image size, px.
    pub fn size(&self) -> (u32, u32) {
        let w = (LEFT + self.x.labels.len() as i32 * CELL_W + RIGHT).max(MIN_W);
        let h = TOP + self.rows() as i32 * CELL_H + BOTTOM;
        (w as u32, h as u32)
    }
}

fn e2s<E: std::fmt::Debug>(e: E) -> String {
    format!("{e:?}")
}

fn colour(c: &Cell, max_margin: f64) -> RGBColor {
    match c.verdict {
        Verdict::Ok => {
            // the larger the margin, the deeper the green
            let t = match c.margin {
                Some(m) if max_margin > 0.0 => 0.35 + 0.65 * (m / max_margin).clamp(0.0, 1.0),
                _ => 1.0,
            };
            let mix = |a: u8| (255.0 - t * (255.0 - a as f64)).round() as u8;
            RGBColor(mix(GREEN.0), mix(GREEN.1), mix(GREEN.2))
        }
        Verdict::Refused => GREY,
        Verdict::Failed => RED,
        Verdict::Error => BLACK,
    }
}

fn ink(bg: RGBColor) -> &'static RGBColor {
    let lum = 0.299 * bg.0 as f64 + 0.587 * bg.1 as f64 + 0.114 * bg.2 as f64;
    if lum > 150.0 { &INK_DARK } else { &INK_LIGHT }
}

fn text<'a>(size: u32, color: &'a RGBColor, h: HPos) -> TextStyle<'a> {
    TextStyle::from((FAMILY, size).into_font())
        .color(color)
        .pos(Pos::new(h, VPos::Center))
}

fn draw_map<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, map: &Map) -> Result<(), String> {
    root.fill(&WHITE).map_err(e2s)?;
    let (w, _) = map.size();
    let nx = map.x.labels.len() as i32;
    let ny = map.rows() as i32;
    let dark = &DARK;
    root.draw_text(
        &map.title,
        &text(18, dark, HPos::Center),
        (w as i32 / 2, 24),
    )
    .map_err(e2s)?;
    let max_margin = map
        .cells
        .iter()
        .filter(|c| c.verdict == Verdict::Ok)
        .filter_map(|c| c.margin)
        .fold(0.0f64, f64::max);
    let cell_box = |x: usize, y: usize| {
        let x0 = LEFT + x as i32 * CELL_W;
        let y0 = TOP + (ny - 1 - y as i32) * CELL_H;
        (x0, y0, x0 + CELL_W, y0 + CELL_H)
    };
    // empty cells (runs that did not finish) framed in light grey
    for x in 0..nx as usize {
        for y in 0..ny as usize {
            let (x0, y0, x1, y1) = cell_box(x, y);
            root.draw(&Rectangle::new(
                [(x0, y0), (x1, y1)],
                RGBColor(220, 220, 220).stroke_width(1),
            ))
            .map_err(e2s)?;
        }
    }
    for c in &map.cells {
        let (x0, y0, x1, y1) = cell_box(c.x, c.y);
        let bg = colour(c, max_margin);
        root.draw(&Rectangle::new(
            [(x0 + 1, y0 + 1), (x1 - 1, y1 - 1)],
            bg.filled(),
        ))
        .map_err(e2s)?;
        let fg = ink(bg);
        let cx = (x0 + x1) / 2;
        let cy = (y0 + y1) / 2;
        let matched = c.expected.admits(c.verdict);
        let mut lines = vec![c.verdict.as_str().to_owned()];
        if let Some(m) = c.margin {
            lines.push(format!("{m:.3} rad"));
        }
        if !matched {
            lines.push(format!("expected {}", c.expected.as_str()));
        }
        let top = cy - 8 * (lines.len() as i32 - 1);
        for (k, l) in lines.iter().enumerate() {
            // the expectation line smaller: "expected ok_or_refused" fits a cell
            let size = if !matched && k + 1 == lines.len() {
                11
            } else {
                12
            };
            root.draw_text(l, &text(size, fg, HPos::Center), (cx, top + 16 * k as i32))
                .map_err(e2s)?;
        }
        if !matched {
            root.draw(&Rectangle::new(
                [(x0 + 3, y0 + 3), (x1 - 3, y1 - 3)],
                ORANGE.stroke_width(4),
            ))
            .map_err(e2s)?;
            root.draw(&Circle::new((x1 - 11, y0 + 11), 5, ORANGE.filled()))
                .map_err(e2s)?;
        }
    }
    // x ticks and name
    let below = TOP + ny * CELL_H;
    for (i, l) in map.x.labels.iter().enumerate() {
        let cx = LEFT + i as i32 * CELL_W + CELL_W / 2;
        root.draw_text(l, &text(12, dark, HPos::Center), (cx, below + 14))
            .map_err(e2s)?;
    }
    let mid_x = LEFT + nx * CELL_W / 2;
    root.draw_text(
        &map.x.name,
        &text(14, dark, HPos::Center),
        (mid_x, below + 38),
    )
    .map_err(e2s)?;
    // y ticks and name
    if let Some(y) = &map.y {
        for (i, l) in y.labels.iter().enumerate() {
            let cy = TOP + (ny - 1 - i as i32) * CELL_H + CELL_H / 2;
            root.draw_text(l, &text(12, dark, HPos::Right), (LEFT - 8, cy))
                .map_err(e2s)?;
        }
        let style = text(14, dark, HPos::Center).transform(FontTransform::Rotate270);
        root.draw_text(&y.name, &style, (18, TOP + ny * CELL_H / 2))
            .map_err(e2s)?;
    }
    // legend
    let ly = below + 72;
    let mut lx = 16;
    for (label, c) in [
        ("ok", GREEN),
        ("refused", GREY),
        ("failed", RED),
        ("error", BLACK),
    ] {
        root.draw(&Rectangle::new(
            [(lx, ly - 7), (lx + 14, ly + 7)],
            c.filled(),
        ))
        .map_err(e2s)?;
        root.draw_text(label, &text(12, dark, HPos::Left), (lx + 19, ly))
            .map_err(e2s)?;
        lx += 28 + 8 * label.len() as i32;
    }
    root.draw(&Rectangle::new(
        [(lx, ly - 7), (lx + 14, ly + 7)],
        ORANGE.stroke_width(3),
    ))
    .map_err(e2s)?;
    root.draw_text(
        "not the expected verdict",
        &text(12, dark, HPos::Left),
        (lx + 19, ly),
    )
    .map_err(e2s)?;
    root.draw_text(
        "in a cell: the worst friction-cone margin over the loaded grasp",
        &text(11, &FAINT, HPos::Left),
        (16, ly + 22),
    )
    .map_err(e2s)?;
    root.present().map_err(e2s)
}

/// Draws `map` to `<dir>/<stem>.png` and `<dir>/<stem>.svg`; returns both paths.
pub fn draw(map: &Map, dir: &Path) -> Result<[PathBuf; 2], SweepError> {
    register_font();
    let size = map.size();
    let png = dir.join(format!("{}.png", map.stem));
    let svg = dir.join(format!("{}.svg", map.stem));
    draw_map(BitMapBackend::new(&png, size).into_drawing_area(), map).map_err(|what| {
        SweepError::Plot {
            path: png.clone(),
            what,
        }
    })?;
    draw_map(SVGBackend::new(&svg, size).into_drawing_area(), map).map_err(|what| {
        SweepError::Plot {
            path: svg.clone(),
            what,
        }
    })?;
    Ok([png, svg])
}
