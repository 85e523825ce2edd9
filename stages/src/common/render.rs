//! Pictures of a scene for people: one view's depth image (near = bright) beside its instance
//! image (one colour per object, grey table, black background), as a PNG.

use graspforge_pipeline::StageError;

use crate::common::camera::Camera;
use crate::common::geometry::SceneGeometry;

/// Render `cam` over `scene` and encode depth | instances side by side.
pub fn render_png(scene: &SceneGeometry, cam: &Camera) -> Result<Vec<u8>, StageError> {
    let hits = scene.render(cam);
    let (w, h) = (cam.width as usize, cam.height as usize);
    let (lo, hi) = hits
        .iter()
        .flatten()
        .fold((f32::MAX, f32::MIN), |(lo, hi), x| {
            (lo.min(x.depth), hi.max(x.depth))
        });
    let span = (hi - lo).max(1e-6);
    let mut img = vec![0u8; 2 * w * h * 3];
    for (i, hit) in hits.iter().enumerate() {
        let (u, v) = (i % w, i / w);
        let Some(x) = hit else { continue };
        let g = (255.0 - 205.0 * (x.depth - lo) / span) as u8;
        let d = (v * 2 * w + u) * 3;
        img[d..d + 3].copy_from_slice(&[g, g, g]);
        let c = (v * 2 * w + w + u) * 3;
        img[c..c + 3].copy_from_slice(&colour(x.instance));
    }
    encode_png(2 * w, h, &img)
}

/// Encode an 8-bit RGB image as PNG.
pub fn encode_png(w: usize, h: usize, rgb: &[u8]) -> Result<Vec<u8>, StageError> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w as u32, h as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(StageError::caused_by)?;
        wr.write_image_data(rgb).map_err(StageError::caused_by)?;
    }
    Ok(out)
}

/// A distinct, stable colour per instance id (golden-angle hues); the table is grey.
pub fn colour(id: u32) -> [u8; 3] {
    if id == 0 {
        return [110, 110, 110];
    }
    let hue = (id as f32 * 137.508) % 360.0;
    let (s, v) = (0.75f32, 0.95f32);
    let c = v * s;
    let x = c * (1.0 - ((hue / 60.0) % 2.0 - 1.0).abs());
    let (r, g, b) = match (hue / 60.0) as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [
        ((r + m) * 255.0) as u8,
        ((g + m) * 255.0) as u8,
        ((b + m) * 255.0) as u8,
    ]
}
