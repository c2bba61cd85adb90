//! Cell-space snapshots in the style of the paper's Figure 3: one square of colour per cell,
//! the time printed in a corner.

use super::atomic::write_atomic_bytes;
use super::fonts::{ensure_fonts, FAMILY};
use super::plot::encode_png;
use super::OutputError;
use plotters::prelude::*;
use std::path::Path;

/// Writes a `width` x `height` grid of cell colours (row by row, y down) as a PNG with
/// `scale` pixels per cell, and `label` in the top-left corner.
pub fn render_cell_grid(
    path: &Path,
    width: u32,
    height: u32,
    colors: &[[u8; 3]],
    scale: u32,
    label: &str,
) -> Result<(), OutputError> {
    if colors.len() != (width as usize) * (height as usize) {
        return Err(OutputError::new(
            path,
            format!("{} colours for a {width} x {height} grid", colors.len()),
        ));
    }
    let (pw, ph) = (width * scale, height * scale);
    if scale == 0 || pw > 16384 || ph > 16384 || pw < 32 || ph < 32 {
        return Err(OutputError::new(
            path,
            format!(
                "{pw} x {ph} px is outside 32..=16384 (grid {width} x {height}, scale {scale})"
            ),
        ));
    }
    ensure_fonts().map_err(|e| OutputError::new(path, e))?;
    let mut px = vec![0u8; (pw * ph * 3) as usize];
    for y in 0..ph {
        for x in 0..pw {
            let c = colors[((y / scale) * width + x / scale) as usize];
            let i = ((y * pw + x) * 3) as usize;
            px[i..i + 3].copy_from_slice(&c);
        }
    }
    if !label.is_empty() {
        let root = BitMapBackend::with_buffer(&mut px, (pw, ph)).into_drawing_area();
        let size = (pw.min(ph) as f64 / 28.0).max(12.0);
        root.draw_text(
            label,
            &(FAMILY, size).into_font().color(&BLACK),
            ((size * 0.4) as i32, (size * 0.3) as i32),
        )
        .and_then(|()| root.present())
        .map_err(|e| OutputError::new(path, format!("drawing snapshot text: {e}")))?;
    }
    let png = encode_png(pw, ph, &px).map_err(|e| OutputError::new(path, e))?;
    write_atomic_bytes(path, &png)
}
