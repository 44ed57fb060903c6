//! Figures of point clouds as PNG: particles over time in top and side
//! views, and height maps of the clay (what `dexwm plan` and `dexwm render`
//! draw). No text, so no font is needed on the machine.

use crate::error::{PlanError, Result};
use dexwm_data::StepArray;
use plotters::prelude::*;
use std::path::Path;

/// A group of particles over time and the colour ramp it is drawn with.
pub struct Layer<'a> {
    /// Particles, `T × N × 3`.
    pub points: &'a StepArray,
    /// Colour (RGB) of the first step.
    pub early: [u8; 3],
    /// Colour (RGB) of the last step.
    pub late: [u8; 3],
    /// Dot radius in pixels.
    pub radius: i32,
}

fn output_err(out: &Path) -> impl Fn(&dyn std::fmt::Display) -> PlanError + '_ {
    move |e| PlanError::Output { path: out.to_path_buf(), reason: e.to_string() }
}

fn mix(a: RGBColor, b: RGBColor, t: f64) -> RGBColor {
    let m = |x: u8, y: u8| (x as f64 + (y as f64 - x as f64) * t).round() as u8;
    RGBColor(m(a.0, b.0), m(a.1, b.1), m(a.2, b.2))
}

/// Draws the layers in two panels, top view (x right, y up) and side view
/// (x right, z up), with equal scale on every axis.
pub fn draw_views(out: &Path, width: u32, layers: &[Layer<'_>]) -> Result<()> {
    let output_err = output_err(out);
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
        return Err(PlanError::Input("nothing to draw: no particles".into()));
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
            let rgb = |c: [u8; 3]| RGBColor(c[0], c[1], c[2]);
            let colour =
                mix(rgb(layer.early), rgb(layer.late), if steps > 1 { t as f64 / (steps - 1) as f64 } else { 1.0 });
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

/// Colour of a normalised height in [0, 1]: dark blue (table) through teal
/// and green to yellow (the highest clay), a perceptually even ramp.
fn height_colour(t: f64) -> RGBColor {
    const RAMP: [(u8, u8, u8); 5] = [(48, 18, 100), (40, 90, 140), (30, 150, 135), (120, 200, 80), (250, 230, 40)];
    let x = t.clamp(0.0, 1.0) * (RAMP.len() - 1) as f64;
    let (i, f) = ((x.floor() as usize).min(RAMP.len() - 2), x - x.floor().min((RAMP.len() - 2) as f64));
    let (a, b) = (RAMP[i], RAMP[i + 1]);
    mix(RGBColor(a.0, a.1, a.2), RGBColor(b.0, b.1, b.2), f)
}

/// The mean distance from each particle to its nearest neighbour (m).
fn mean_nearest_distance(cloud: &[[f32; 3]]) -> f64 {
    let d2 = |a: &[f32; 3], b: &[f32; 3]| (0..3).map(|k| ((a[k] - b[k]) as f64).powi(2)).sum::<f64>();
    let nearest = cloud.iter().enumerate().map(|(i, a)| {
        cloud.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, b)| d2(a, b)).fold(f64::INFINITY, f64::min).sqrt()
    });
    let sum: f64 = nearest.filter(|d| d.is_finite()).sum();
    (sum / cloud.len().max(1) as f64).max(1e-4)
}

/// Height maps of point clouds side by side (top row: the view from above,
/// each pixel coloured by the height of the highest particle near it; bottom row: the side view, x right and z up), all on one
/// scale, with a centimetre scale bar (one tick per cm) and the height ramp
/// (table to the tallest cloud) below. No text, so no font is needed: the
/// panels' order is the caller's to state.
pub fn draw_height_maps(out: &Path, width: u32, clouds: &[&[[f32; 3]]]) -> Result<()> {
    let output_err = output_err(out);
    let n = clouds.len().max(1) as u32;
    let panel = (width.max(300) / n).max(100);
    let side_h = panel / 2;
    let bar_h = 40;
    let (w, h) = (panel * n, panel + side_h + bar_h);
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in clouds.iter().flat_map(|c| c.iter()) {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    if !lo[0].is_finite() {
        return Err(PlanError::Input("nothing to draw: no particles".into()));
    }
    let extent = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-3) as f64 * 1.15;
    let centre = [(lo[0] + hi[0]) as f64 / 2.0, (lo[1] + hi[1]) as f64 / 2.0];
    let top = (hi[2].max(1e-3)) as f64;
    let scale = panel as f64 / extent; // pixels per metre, every panel
    let root = BitMapBackend::new(out, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| output_err(&e))?;
    for (c, cloud) in clouds.iter().enumerate() {
        let x0 = c as u32 * panel;
        // Top view: pixels within `cover` of a particle are clay; each shows the
        // highest particle within `reach` (about the spacing of the cloud's
        // particles, so that the top surface reads through the gaps between them).
        let spacing = mean_nearest_distance(cloud);
        let (cover, reach) = ((0.45 * spacing * scale).ceil() as i64, (1.2 * spacing * scale).ceil() as i64);
        let mut covered = vec![false; (panel * panel) as usize];
        let mut height = vec![f64::NEG_INFINITY; (panel * panel) as usize];
        for p in cloud.iter() {
            let px = ((p[0] as f64 - centre[0]) * scale + panel as f64 / 2.0) as i64;
            let py = (panel as f64 / 2.0 - (p[1] as f64 - centre[1]) * scale) as i64;
            for oy in -reach..=reach {
                for ox in -reach..=reach {
                    let (x, y, d2) = (px + ox, py + oy, ox * ox + oy * oy);
                    if d2 > reach * reach || x < 0 || y < 0 || x >= panel as i64 || y >= panel as i64 {
                        continue;
                    }
                    let i = (y as u32 * panel + x as u32) as usize;
                    height[i] = height[i].max(p[2] as f64);
                    covered[i] |= d2 <= cover * cover;
                }
            }
        }
        for (h, c) in height.iter_mut().zip(&covered) {
            if !c {
                *h = f64::NEG_INFINITY;
            }
        }
        for (i, z) in height.iter().enumerate().filter(|(_, z)| z.is_finite()) {
            let (x, y) = (x0 as i32 + (i as u32 % panel) as i32, (i as u32 / panel) as i32);
            root.draw_pixel((x, y), &height_colour(z / top)).map_err(|e| output_err(&e))?;
        }
        // Side view below it, same scale, the table at its bottom.
        let table_y = (panel + side_h) as i32 - 6;
        for p in cloud.iter() {
            let x = x0 as i32 + ((p[0] as f64 - centre[0]) * scale + panel as f64 / 2.0) as i32;
            let y = table_y - (p[2] as f64 * scale) as i32;
            let style = ShapeStyle::from(&height_colour(p[2] as f64 / top)).filled();
            root.draw(&Circle::new((x, y), 2, style)).map_err(|e| output_err(&e))?;
        }
        let grey = ShapeStyle::from(&RGBColor(150, 150, 150));
        let (xa, xb) = (x0 as i32 + 4, (x0 + panel) as i32 - 4);
        root.draw(&PathElement::new(vec![(xa, table_y), (xb, table_y)], grey)).map_err(|e| output_err(&e))?;
        let frame = [(xa, 2), (xb, panel as i32 - 2)];
        root.draw(&Rectangle::new(frame, grey)).map_err(|e| output_err(&e))?;
    }
    // Scale bar: as many whole centimetres as fit in a third of a panel, a tick per centimetre.
    let cm = 0.01 * scale;
    let cms = ((panel as f64 / 3.0) / cm).floor().max(1.0) as i32;
    let (bx, by) = (10, (panel + side_h) as i32 + bar_h as i32 / 2);
    let black = ShapeStyle::from(&BLACK).stroke_width(2);
    root.draw(&PathElement::new(vec![(bx, by), (bx + (cms as f64 * cm) as i32, by)], black))
        .map_err(|e| output_err(&e))?;
    for k in 0..=cms {
        let x = bx + (k as f64 * cm) as i32;
        root.draw(&PathElement::new(vec![(x, by - 6), (x, by + 6)], black)).map_err(|e| output_err(&e))?;
    }
    // Height ramp: table (left) to the tallest particle (right).
    let (rx, rw) = (w as i32 / 2, w as i32 / 3);
    for i in 0..rw {
        let colour = height_colour(i as f64 / rw as f64);
        root.draw(&Rectangle::new([(rx + i, by - 8), (rx + i + 1, by + 8)], colour.filled()))
            .map_err(|e| output_err(&e))?;
    }
    root.present().map_err(|e| output_err(&e))?;
    Ok(())
}
