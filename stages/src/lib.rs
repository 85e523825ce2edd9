//! graspforge's stages, one module each. Each is a pure function of its parameters, seed,
//! upstream shards and (for `objects`) the source files; the engine does the rest.

use std::collections::BTreeMap;

use graspforge_pipeline::{Registry, boxed};

pub mod candidates;
pub mod centres;
pub mod clouds;
pub mod collision;
pub mod common;
pub mod fixtures;
pub mod names;
pub mod objects;
pub mod scenes;
pub mod scores;
pub mod simulate;
pub mod splits;

pub use common::{arrays, columns, inputs, render, targets};
pub use simulate::{replay, study, trial};

/// The largest view `render_scene_png` renders: 50 megapixels (the released 1280×720 view at
/// `--scale` 7.4).
pub const MAX_RENDER_PIXELS: u64 = 50_000_000;

/// Render one view of a committed scene to a PNG (depth | instances): the scene's placed
/// objects, their meshes and the view's camera are read from the store. `scale` rescales the
/// view's resolution (and intrinsics).
pub fn render_scene_png(
    engine: &graspforge_pipeline::Engine,
    recipe: &graspforge_pipeline::Recipe,
    scene: &str,
    view: u32,
    scale: f32,
) -> Result<Vec<u8>, graspforge_pipeline::PipelineError> {
    use columns::Rows;
    use graspforge_pipeline::PipelineError;
    use graspforge_schemas::{clouds as cs, objects as os, scenes as ss};
    let usage = |m: String| PipelineError::Usage(m);
    let stage_err = |e: graspforge_pipeline::StageError| PipelineError::Stage {
        stage: "render".into(),
        shard: scene.into(),
        message: e.to_string(),
    };
    let first_is = |b: &arrow_array::RecordBatch, table: &str| {
        b.num_rows() > 0 && Rows::new(table, b).str("scene_id", 0).ok().as_deref() == Some(scene)
    };
    let views = engine.read_table(recipe, crate::names::CLOUDS, cs::VIEWS)?;
    let mut cam = None;
    for b in views.iter().filter(|b| first_is(b, cs::VIEWS)) {
        let r = Rows::new(cs::VIEWS, b);
        for i in 0..r.len() {
            if r.u32("view_id", i).map_err(stage_err)? == view {
                let c = clouds::camera_from_view(&r, i).map_err(stage_err)?;
                let px = |v: u32| ((v as f32 * scale).round() as u32).max(1);
                cam = Some(common::camera::Camera {
                    width: px(c.width),
                    height: px(c.height),
                    fx: c.fx * scale,
                    fy: c.fy * scale,
                    cx: c.cx * scale,
                    cy: c.cy * scale,
                    ..c
                });
            }
        }
    }
    let cam = cam.ok_or_else(|| {
        usage(format!(
            "no committed view {view} of scene {scene} (see table `views`)"
        ))
    })?;
    // Two images side by side, 3 bytes a pixel, plus a hit record per pixel while rendering:
    // beyond this a --scale typo would try to allocate gigabytes.
    if !(scale.is_finite() && scale > 0.0) {
        return Err(usage(format!("--scale {scale}: must be a positive number")));
    }
    let pixels = cam.width as u64 * cam.height as u64;
    if pixels > MAX_RENDER_PIXELS {
        return Err(usage(format!(
            "--scale {scale} makes a {}×{} view ({:.0} megapixels); the most is {} megapixels (about 2 GB while rendering)",
            cam.width,
            cam.height,
            pixels as f64 / 1e6,
            MAX_RENDER_PIXELS / 1_000_000
        )));
    }
    let placed: Vec<_> = engine
        .read_table(recipe, crate::names::SCENES, ss::SCENE_OBJECTS)?
        .into_iter()
        .filter(|b| first_is(b, ss::SCENE_OBJECTS))
        .collect();
    let meshes = engine.read_table(recipe, crate::names::OBJECTS, os::OBJECT_MESHES)?;
    let geometry = common::geometry::scene_geometry(&placed, 0.6, |object, scale| {
        for b in &meshes {
            let r = Rows::new(os::OBJECT_MESHES, b);
            if !r.is_empty() && r.str("object_id", 0)? == object {
                let m = inputs::mesh_from_rows(&r, 0, false)?;
                return Ok(std::sync::Arc::new(if scale == 1.0 {
                    m
                } else {
                    m.scaled(parry3d::math::Vector::splat(scale))
                }));
            }
        }
        Err(graspforge_pipeline::StageError::new(format!(
            "no mesh for {object}"
        )))
    })
    .map_err(stage_err)?;
    render::render_png(&geometry, &cam).map_err(stage_err)
}

/// Every stage this build knows, with the numeric crates' versions for provenance.
pub fn registry() -> Registry {
    let mut r = Registry::new();
    r.register(boxed(objects::Objects));
    r.register(boxed(splits::Splits));
    r.register(boxed(scenes::Scenes));
    r.register(boxed(clouds::Clouds));
    r.register(boxed(centres::Centres));
    r.register(boxed(candidates::Candidates));
    r.register(boxed(collision::Collision));
    r.register(boxed(simulate::Simulate));
    r.register(boxed(scores::Scores));
    r.numerics = numerics();
    r
}

/// Versions of the numeric crates this build uses (from Cargo.lock at build time).
pub fn numerics() -> BTreeMap<String, String> {
    env!("GRASPFORGE_NUMERICS")
        .split(',')
        .filter_map(|kv| kv.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}
