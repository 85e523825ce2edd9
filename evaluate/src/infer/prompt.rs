//! Box prompts: a 2-D box in the image of a view selects the target's points, through that
//! view's intrinsics and pose, with a coarse depth test so that points hidden behind the
//! target (in a merged cloud) are not taken for it.
//!
//! The paper's text prompt runs an open-vocabulary detector (Grounding DINO) to turn words
//! into boxes. graspforge ships no detector: `Detector` is the hook a user implements (or
//! feeds, through `BoxesFile`, with the JSON their detector wrote), and its boxes go through
//! the same box prompt.

use std::collections::HashMap;

use graspforge_stages::common::camera::Camera;
use parry3d::math::Vector as Vec3;

use crate::EvalError;
use crate::cloud::PointCloud;

/// A detector that turns a text prompt into boxes `[x0, y0, x1, y1]` (pixels) in a view.
pub trait Detector {
    fn detect(&self, view: &Camera, prompt: &str) -> Result<Vec<[f32; 4]>, EvalError>;
}

/// Boxes a detector wrote beforehand: a JSON object from prompt to a list of boxes,
/// `{"red mug": [[410, 220, 470, 300]]}`.
pub struct BoxesFile {
    pub path: String,
    pub boxes: HashMap<String, Vec<[f32; 4]>>,
}

impl BoxesFile {
    pub fn load(path: &str) -> Result<Self, EvalError> {
        let text =
            std::fs::read_to_string(path).map_err(|e| EvalError::input(path, e.to_string()))?;
        let boxes = serde_json::from_str(&text).map_err(|e| {
            EvalError::input(
                path,
                format!("expected {{\"prompt\": [[x0, y0, x1, y1], ...]}}: {e}"),
            )
        })?;
        Ok(BoxesFile {
            path: path.to_string(),
            boxes,
        })
    }
}

impl Detector for BoxesFile {
    fn detect(&self, _view: &Camera, prompt: &str) -> Result<Vec<[f32; 4]>, EvalError> {
        self.boxes.get(prompt).cloned().ok_or_else(|| {
            EvalError::input(&self.path, format!("{prompt:?}: no boxes for this prompt"))
        })
    }
}

/// Pixel coordinates and depth of `p` in `cam`, if in front of it.
fn project(cam: &Camera, p: [f32; 3]) -> Option<(f32, f32, f32)> {
    let l = cam.rotation.inverse() * (Vec3::from(p) - cam.position);
    (l.z > 1e-6).then(|| {
        (
            cam.fx * l.x / l.z + cam.cx,
            cam.fy * l.y / l.z + cam.cy,
            l.z,
        )
    })
}

/// Per cloud point: inside `bbox` (`[x0, y0, x1, y1]`, pixels) of `cam`'s image and no more
/// than `depth_tolerance` (m) behind the nearest point of its `cell`×`cell`-pixel block
/// (the coarse depth test).
pub fn select_in_box(
    cam: &Camera,
    cloud: &PointCloud,
    bbox: [f32; 4],
    cell: f32,
    depth_tolerance: f32,
) -> Vec<bool> {
    let [x0, y0, x1, y1] = bbox;
    let cell = cell.max(1.0);
    let proj: Vec<Option<(i64, i64, f32)>> = (0..cloud.len())
        .map(|i| {
            let (u, v, z) = project(cam, cloud.point(i))?;
            (u >= x0 && u <= x1 && v >= y0 && v <= y1)
                .then(|| ((u / cell).floor() as i64, (v / cell).floor() as i64, z))
        })
        .collect();
    let mut nearest: HashMap<(i64, i64), f32> = HashMap::new();
    for (cu, cv, z) in proj.iter().flatten() {
        let e = nearest.entry((*cu, *cv)).or_insert(f32::INFINITY);
        *e = e.min(*z);
    }
    proj.iter()
        .map(|p| p.is_some_and(|(cu, cv, z)| z <= nearest[&(cu, cv)] + depth_tolerance))
        .collect()
}
