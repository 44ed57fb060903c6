//! `dexwm render`: an episode's particles as a PNG, top (x–y) and side (x–z)
//! views on one scale, coloured by time (light = early, dark = late; blue =
//! object, orange = hand).

use crate::error::CliError;
use dexwm_data::DatasetReader;
use dexwm_plan::{Layer, draw_views};
use std::path::Path;

pub fn render_episode(file: &Path, episode: usize, out: &Path, width: u32) -> Result<(), CliError> {
    let r = DatasetReader::open(file)?;
    let e = r.episode(episode)?;
    let layers = [
        Layer { points: &e.object, early: [170, 200, 240], late: [10, 50, 140], radius: 3 },
        Layer { points: &e.hand, early: [250, 210, 160], late: [190, 70, 0], radius: 2 },
    ];
    Ok(draw_views(out, width, &layers)?)
}
