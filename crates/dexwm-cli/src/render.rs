//! `dexwm render`: an episode's particles as a PNG, top (x–y) and side (x–z)
//! views on one scale, coloured by time (light = early, dark = late; blue =
//! object, orange = hand). No text, so no font is needed on the machine.

use crate::error::CliError;
use dexwm_data::{DatasetReader, StepArray};
use plotters::prelude::*;
use std::path::Path;

/// A group of particles over time and the colour ramp it is drawn with.
pub struct Layer<'a> {
    /// Particles, `T × N × 3`.
    pub points: &'a StepArray,
    /// Colour of the first step.
    pub early: RGBColor,
    /// Colour of the last step.
    pub late: RGBColor,
    /// Dot radius in pixels.
    pub radius: i32,
}

pub fn render_episode(file: &Path, episode: usize, out: &Path, width: u32) -> Result<(), CliError> {
    let r = DatasetReader::open(file)?;
    let e = r.episode(episode)?;
    let layers = [
        Layer { points: &e.object, early: RGBColor(170, 200, 240), late: RGBColor(10, 50, 140), radius: 3 },
        Layer { points: &e.hand, early: RGBColor(250, 210, 160), late: RGBColor(190, 70, 0), radius: 2 },
    ];
    draw_views(out, width, &layers)
}

fn mix(a: RGBColor, b: RGBColor, t: f64) -> RGBColor {
    let m = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * t).round() as u8;
    RGBColor(m(a.0, b.0), m(a.1, b.1), m(a.2, b.2))
}

/// Draws the layers in two panels, top view (x right, y up) and side view
/// (x right, z up), with equal scale on every axis.
pub fn draw_views(out: &Path, width: u32, layers: &[Layer<'_>]) -> Result<(), CliError> {
    let output_err = |e: &dyn std::fmt::Display| CliError::Output { path: out.to_path_buf(), reason: e.to_string() };
    let width = width.max(200);
    let height = width / 2;
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for layer in layers {
        for p in layer.points.as_slice().chunks_exact(3) {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
    }
    if !lo[0].is_finite() {
        return Err(CliError::Usage("nothing to draw: the episode has no particles".into()));
    }
    let extent = (0..3).map(|k| hi[k] - lo[k]).fold(1e-3f32, f32::max) as f64 * 1.1;
    let centre = [0, 1, 2].map(|k| (lo[k] + hi[k]) as f64 / 2.0);
    let panel = (width / 2) as f64;
    let margin = 10.0;
    let scale = (panel.min(height as f64) - 2.0 * margin) / extent;
    // Pixel of (horizontal, vertical) world coordinates in a panel.
    let to_px = |panel_index: u32, h: f64, hc: f64, v: f64, vc: f64| -> (i32, i32) {
        let x = panel_index as f64 * panel + panel / 2.0 + (h - hc) * scale;
        let y = height as f64 / 2.0 - (v - vc) * scale;
        (x.round() as i32, y.round() as i32)
    };

    let root = BitMapBackend::new(out, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| output_err(&e))?;
    for i in 0..2u32 {
        let x0 = (i as f64 * panel) as i32;
        let frame = [(x0 + 4, 4), (x0 + panel as i32 - 4, height as i32 - 4)];
        root.draw(&Rectangle::new(frame, ShapeStyle::from(&RGBColor(180, 180, 180)))).map_err(|e| output_err(&e))?;
    }
    // The table plane z = 0 in the side view, where it is in range.
    if lo[2] <= 0.0 || centre[2] - extent / 2.0 <= 0.0 {
        let (xa, y) = to_px(1, centre[0] - extent / 2.0, centre[0], 0.0, centre[2]);
        let (xb, _) = to_px(1, centre[0] + extent / 2.0, centre[0], 0.0, centre[2]);
        root.draw(&PathElement::new(vec![(xa, y), (xb, y)], ShapeStyle::from(&RGBColor(120, 120, 120))))
            .map_err(|e| output_err(&e))?;
    }
    for layer in layers {
        let steps = layer.points.steps();
        for t in 0..steps {
            let colour = mix(layer.early, layer.late, if steps > 1 { t as f64 / (steps - 1) as f64 } else { 1.0 });
            let style = ShapeStyle::from(&colour).filled();
            for p in layer.points.step(t).chunks_exact(3) {
                let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
                let top = to_px(0, x, centre[0], y, centre[1]);
                let side = to_px(1, x, centre[0], z, centre[2]);
                root.draw(&Circle::new(top, layer.radius, style)).map_err(|e| output_err(&e))?;
                root.draw(&Circle::new(side, layer.radius, style)).map_err(|e| output_err(&e))?;
            }
        }
    }
    root.present().map_err(|e| output_err(&e))?;
    Ok(())
}
