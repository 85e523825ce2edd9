//! Reading clouds back: a scene's cloud rows, cameras and compressed view images, rebuilt into
//! points one cloud at a time. Every reader (centres, train, export, evaluate, infer) goes
//! through here, so they all see the same points.

use std::collections::BTreeMap;

use arrow_array::{Array, cast::AsArray};
use arrow_array::{BinaryArray, RecordBatch};
use graspforge_pipeline::{InputReader, StageError};
use graspforge_schemas::clouds as schema;

use super::images::{self, ViewImages};
use crate::common::camera::Camera;
use crate::common::columns::Rows;
use crate::common::geometry::Hit;
use crate::names;

/// Which clouds to open: the merged multi-view cloud alone reads no single view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Which {
    Mv,
    Sv,
    All,
}

/// One row of `clouds`.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudMeta {
    pub cloud_id: u32,
    pub kind: String,
    pub view_ids: Vec<u32>,
    pub num_points: u32,
    pub voxel_size: f64,
    pub max_points: u32,
    pub thin_seed: u64,
}

/// A rebuilt cloud: flat x,y,z points and normals, and an instance id per point.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CloudPoints {
    pub points: Vec<f32>,
    pub normals: Vec<f32>,
    pub instance_ids: Vec<u32>,
}

impl CloudPoints {
    pub fn from_hits(hits: &[Hit]) -> Self {
        CloudPoints {
            points: hits.iter().flat_map(|h| h.point.to_array()).collect(),
            normals: hits.iter().flat_map(|h| h.normal.to_array()).collect(),
            instance_ids: hits.iter().map(|h| h.instance).collect(),
        }
    }
    pub fn len(&self) -> usize {
        self.instance_ids.len()
    }
    pub fn is_empty(&self) -> bool {
        self.instance_ids.is_empty()
    }
}

/// A scene's clouds, opened: the rows, cameras and compressed images (a few MB per view at
/// most); points are rebuilt on demand, one cloud at a time.
pub struct SceneClouds {
    pub scene: String,
    pub clouds: Vec<CloudMeta>,
    cameras: BTreeMap<u32, Camera>,
    images: BTreeMap<u32, ViewImages>,
}

impl SceneClouds {
    /// Open `scene`'s clouds of `which` kind. A scene rejected upstream has no clouds.
    pub fn open(r: &dyn InputReader, scene: &str, which: Which) -> Result<Self, StageError> {
        let mut clouds = Vec::new();
        for b in r.read(names::CLOUDS, scene, schema::CLOUDS)? {
            let rows = Rows::new(schema::CLOUDS, &b);
            for i in 0..rows.len() {
                let kind = rows.str("kind", i)?;
                let keep = match which {
                    Which::All => true,
                    Which::Mv => kind == "mv",
                    Which::Sv => kind == "sv",
                };
                if keep {
                    clouds.push(CloudMeta {
                        cloud_id: rows.u32("cloud_id", i)?,
                        kind,
                        view_ids: rows.u32_list("view_ids", i)?,
                        num_points: rows.u32("num_points", i)?,
                        voxel_size: rows.f64("voxel_size", i)?,
                        max_points: rows.u32("max_points", i)?,
                        thin_seed: rows.u64("thin_seed", i)?,
                    });
                }
            }
        }
        let mut cameras = BTreeMap::new();
        if !clouds.is_empty() {
            for b in r.read(names::CLOUDS, scene, schema::VIEWS)? {
                let rows = Rows::new(schema::VIEWS, &b);
                for i in 0..rows.len() {
                    cameras.insert(rows.u32("view_id", i)?, camera_from_view(&rows, i)?);
                }
            }
        }
        let mut images = BTreeMap::new();
        let tables: &[&str] = match (which, clouds.is_empty()) {
            (_, true) => &[],
            (Which::Mv, _) => &[schema::MV_IMAGES],
            (Which::Sv, _) => &[schema::SV_IMAGES],
            (Which::All, _) => &[schema::MV_IMAGES, schema::SV_IMAGES],
        };
        for table in tables {
            for b in r.read(names::CLOUDS, scene, table)? {
                read_images(table, &b, &mut images)?;
            }
        }
        Ok(SceneClouds {
            scene: scene.to_string(),
            clouds,
            cameras,
            images,
        })
    }

    pub fn meta(&self, cloud_id: u32) -> Option<&CloudMeta> {
        self.clouds.iter().find(|c| c.cloud_id == cloud_id)
    }

    /// Cloud `cloud_id`'s points: its views rebuilt in order, then thinned as its row says.
    pub fn points(&self, cloud_id: u32) -> Result<CloudPoints, StageError> {
        let m = self.meta(cloud_id).ok_or_else(|| {
            StageError::new(format!("clouds/{}: no cloud_id {cloud_id}", self.scene))
        })?;
        let mut hits = Vec::new();
        for v in &m.view_ids {
            let where_ = |what: &str| {
                StageError::new(format!(
                    "clouds/{}: cloud {cloud_id} names view {v}, which has no {what}",
                    self.scene
                ))
            };
            let cam = self.cameras.get(v).ok_or_else(|| where_("views row"))?;
            let img = self.images.get(v).ok_or_else(|| where_("images row"))?;
            hits.extend(images::decode(cam, img).map_err(|e| {
                StageError::new(format!(
                    "clouds/{}: view {v}'s images do not decode: {e}",
                    self.scene
                ))
            })?);
        }
        let hits = super::thin(m.voxel_size, m.max_points, hits, m.thin_seed);
        if hits.len() != m.num_points as usize {
            return Err(StageError::new(format!(
                "clouds/{}: cloud {cloud_id} rebuilds to {} points, its row says {}",
                self.scene,
                hits.len(),
                m.num_points
            )));
        }
        Ok(CloudPoints::from_hits(&hits))
    }
}

fn read_images(
    table: &str,
    b: &RecordBatch,
    out: &mut BTreeMap<u32, ViewImages>,
) -> Result<(), StageError> {
    let rows = Rows::new(table, b);
    let bin = |name: &str| -> Result<&BinaryArray, StageError> {
        b.column_by_name(name)
            .and_then(|c| c.as_binary_opt::<i32>())
            .ok_or_else(|| StageError::new(format!("table {table}: no binary column {name}")))
    };
    let (depth, normals, instances) = (bin("depth")?, bin("normals")?, bin("instances")?);
    for i in 0..rows.len() {
        let enc = rows.str("encoding", i)?;
        if enc != images::ENCODING {
            return Err(StageError::new(format!(
                "table {table}: encoding {enc:?} is not {:?}",
                images::ENCODING
            )));
        }
        if depth.is_null(i) || normals.is_null(i) || instances.is_null(i) {
            return Err(StageError::new(format!("table {table}: a null image")));
        }
        out.insert(
            rows.u32("view_id", i)?,
            ViewImages {
                num_hits: rows.u32("num_hits", i)?,
                depth_quantum: rows.f64("depth_quantum", i)?,
                depth: depth.value(i).to_vec(),
                normals: normals.value(i).to_vec(),
                instances: instances.value(i).to_vec(),
            },
        );
    }
    Ok(())
}

/// The camera of one `views` row.
pub fn camera_from_view(r: &Rows, i: usize) -> Result<Camera, StageError> {
    let p = r.f64s("position", i)?.unwrap_or_default();
    let q = r.f64s("orientation", i)?.unwrap_or_default();
    if p.len() != 3 || q.len() != 4 {
        return Err(StageError::new(format!(
            "{}: row {i}: position / orientation have {} and {} values",
            schema::VIEWS,
            p.len(),
            q.len()
        )));
    }
    Ok(Camera {
        position: parry3d::math::Vector::new(p[0] as f32, p[1] as f32, p[2] as f32),
        rotation: rapier3d::glamx::Quat::from_xyzw(
            q[0] as f32,
            q[1] as f32,
            q[2] as f32,
            q[3] as f32,
        ),
        width: r.u32("width", i)?,
        height: r.u32("height", i)?,
        fx: r.f64("fx", i)? as f32,
        fy: r.f64("fy", i)? as f32,
        cx: r.f64("cx", i)? as f32,
        cy: r.f64("cy", i)? as f32,
    })
}
