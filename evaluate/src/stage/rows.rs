//! The rows of `evaluations` and `evaluation_clouds`, and their batches.

use arrow_array::{BooleanArray, Float32Array, RecordBatch, StringArray, UInt32Array};
use graspforge_schemas::{BatchBuilder, BatchError, evaluations as schema};
use graspforge_stages::arrays::fixed_f32;

use super::evaluate::Method;
use crate::grasp::Grasp;

/// Where a cloud came from: shared by its grasps' rows and its own.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudKey {
    pub scene: String,
    pub task: &'static str,
    pub split: String,
    pub method: Method,
    pub cloud_id: u32,
    pub cloud_kind: String,
    pub round: u32,
}

/// One executed grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspRow {
    pub key: CloudKey,
    pub rank: u32,
    pub kept: u32,
    pub grasp: Grasp,
    pub target: Option<u32>,
    pub outcome: &'static str,
    pub success: bool,
}

/// One cloud a method ran on.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudRow {
    pub key: CloudKey,
    pub points: u32,
    pub kept: u32,
    pub executed: u32,
    pub successes: u32,
    pub objects: u32,
}

fn keyed<'a>(b: BatchBuilder<'a>, keys: &[&CloudKey]) -> Result<BatchBuilder<'a>, BatchError> {
    let s = |f: fn(&CloudKey) -> &str| StringArray::from_iter_values(keys.iter().map(|k| f(k)));
    let u = |f: fn(&CloudKey) -> u32| UInt32Array::from_iter_values(keys.iter().map(|k| f(k)));
    b.col("scene_id", s(|k| &k.scene))?
        .col("task", s(|k| k.task))?
        .col("split", s(|k| &k.split))?
        .col("method", s(|k| k.method.name()))?
        .col("cloud_id", u(|k| k.cloud_id))?
        .col("cloud_kind", s(|k| &k.cloud_kind))?
        .col("round", u(|k| k.round))
}

pub fn grasps_batch(rows: &[GraspRow]) -> Result<RecordBatch, BatchError> {
    let t = schema::evaluations();
    let keys: Vec<&CloudKey> = rows.iter().map(|r| &r.key).collect();
    let u = |f: fn(&GraspRow) -> u32| UInt32Array::from_iter_values(rows.iter().map(f));
    keyed(BatchBuilder::new(&t), &keys)?
        .col("rank", u(|r| r.rank))?
        .col("kept", u(|r| r.kept))?
        .col(
            "score",
            Float32Array::from_iter_values(rows.iter().map(|r| r.grasp.score)),
        )?
        .array(
            "position",
            fixed_f32(rows.iter().map(|r| r.grasp.position.as_slice()), 3),
        )?
        .array(
            "orientation",
            fixed_f32(rows.iter().map(|r| r.grasp.orientation.as_slice()), 4),
        )?
        .col(
            "target_instance",
            UInt32Array::from_iter(rows.iter().map(|r| r.target)),
        )?
        .col(
            "outcome",
            StringArray::from_iter_values(rows.iter().map(|r| r.outcome)),
        )?
        .col(
            "success",
            BooleanArray::from_iter(rows.iter().map(|r| Some(r.success))),
        )?
        .finish()
}

pub fn clouds_batch(rows: &[CloudRow]) -> Result<RecordBatch, BatchError> {
    let t = schema::evaluation_clouds();
    let keys: Vec<&CloudKey> = rows.iter().map(|r| &r.key).collect();
    let u = |f: fn(&CloudRow) -> u32| UInt32Array::from_iter_values(rows.iter().map(f));
    keyed(BatchBuilder::new(&t), &keys)?
        .col("points", u(|r| r.points))?
        .col("kept", u(|r| r.kept))?
        .col("executed", u(|r| r.executed))?
        .col("successes", u(|r| r.successes))?
        .col("objects", u(|r| r.objects))?
        .finish()
}
