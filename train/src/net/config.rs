//! Network configuration: layer widths, radii and counts, with the two presets.

use serde::{Deserialize, Serialize};

use crate::TrainError;

/// One set-abstraction layer: FPS to `npoint` centroids, a ball query of `radius` keeping
/// `nsample` points, a shared MLP of widths `mlp`, then a max over the group.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SaConfig {
    pub npoint: usize,
    /// In the normalised frame (the cloud scaled into the unit sphere), not metres.
    pub radius: f32,
    pub nsample: usize,
    pub mlp: Vec<usize>,
}

/// Sim-GraspNet's shape. Radii are in the normalised frame, as in the released code.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NetConfig {
    /// Input points per cloud.
    pub points: usize,
    /// Set-abstraction layers, fine to coarse.
    pub sa: Vec<SaConfig>,
    /// Feature-propagation MLP widths, one per SA layer, coarse to fine (the last gives the
    /// per-point features).
    pub fp: Vec<Vec<usize>>,
    /// Seeds per cloud: where the approach and grasp heads are evaluated.
    pub seeds: usize,
    /// Hidden width of the affordance head.
    pub head_width: usize,
    /// The grasp head's cylinder around each seed's approach axis: radius, the axial range
    /// (`hmin`..`hmax` along the approach) and the points kept.
    pub cylinder_radius: f32,
    pub cylinder_hmin: f32,
    pub cylinder_hmax: f32,
    pub cylinder_nsample: usize,
    pub cylinder_mlp: Vec<usize>,
    /// Approach classes (the 800-direction lattice), in-plane angles and depths.
    pub approach_classes: usize,
    pub angles: usize,
    pub depths: usize,
}

impl NetConfig {
    /// The released code's widths and radii (SA 5120/1024/256 centroids, MLPs up to 1024
    /// channels, 256-d point features), with 20,000 points and 2,048 seeds: for a GPU.
    pub fn paper() -> Self {
        let sa = |npoint, radius, mlp: &[usize]| SaConfig {
            npoint,
            radius,
            nsample: 32,
            mlp: mlp.to_vec(),
        };
        NetConfig {
            points: 20_000,
            sa: vec![
                sa(5120, 0.02, &[128, 128, 256]),
                sa(1024, 0.08, &[256, 256, 512]),
                sa(256, 0.2, &[512, 512, 1024]),
            ],
            fp: vec![vec![1024, 1024], vec![512, 512], vec![256, 256, 256]],
            seeds: 2048,
            head_width: 256,
            cylinder_radius: 0.05,
            cylinder_hmin: -0.02,
            cylinder_hmax: 0.04,
            cylinder_nsample: 64,
            cylinder_mlp: vec![256, 256],
            approach_classes: graspforge_schemas::lattice::CLASSES,
            angles: 12,
            depths: 7,
        }
    }

    /// The same architecture at about 1/300 of the compute: 2,048 points, 128 seeds and
    /// widths up to 256, so that training on a 2-core CPU takes minutes per epoch.
    pub fn cpu() -> Self {
        let sa = |npoint, radius, mlp: &[usize]| SaConfig {
            npoint,
            radius,
            nsample: 16,
            mlp: mlp.to_vec(),
        };
        NetConfig {
            points: 2048,
            sa: vec![
                sa(512, 0.1, &[32, 32, 64]),
                sa(128, 0.25, &[64, 64, 128]),
                sa(32, 0.5, &[128, 128, 256]),
            ],
            fp: vec![vec![128, 128], vec![64, 64], vec![64, 64]],
            seeds: 128,
            head_width: 64,
            cylinder_radius: 0.15,
            cylinder_hmin: -0.06,
            cylinder_hmax: 0.12,
            cylinder_nsample: 16,
            cylinder_mlp: vec![64, 64],
            approach_classes: graspforge_schemas::lattice::CLASSES,
            angles: 12,
            depths: 7,
        }
    }

    /// A network small enough for unit tests (gradient checks, overfitting two scenes).
    pub fn tiny() -> Self {
        NetConfig {
            points: 256,
            sa: vec![
                SaConfig {
                    npoint: 64,
                    radius: 0.3,
                    nsample: 8,
                    mlp: vec![16, 16],
                },
                SaConfig {
                    npoint: 16,
                    radius: 0.6,
                    nsample: 8,
                    mlp: vec![32],
                },
            ],
            fp: vec![vec![32], vec![16]],
            seeds: 16,
            head_width: 16,
            cylinder_radius: 0.4,
            cylinder_hmin: -0.2,
            cylinder_hmax: 0.3,
            cylinder_nsample: 8,
            cylinder_mlp: vec![16],
            approach_classes: graspforge_schemas::lattice::CLASSES,
            angles: 12,
            depths: 7,
        }
    }

    /// A preset by name: `paper`, `cpu` or `tiny`.
    pub fn preset(name: &str) -> Result<Self, TrainError> {
        match name {
            "paper" => Ok(Self::paper()),
            "cpu" => Ok(Self::cpu()),
            "tiny" => Ok(Self::tiny()),
            other => Err(TrainError::Config(format!(
                "unknown preset {other:?}, expected \"paper\", \"cpu\" or \"tiny\""
            ))),
        }
    }

    /// Channels of the per-point features after each SA layer (index 0: the 3 normal
    /// channels of the input points).
    pub fn sa_widths(&self) -> Vec<usize> {
        std::iter::once(3)
            .chain(self.sa.iter().map(|s| *s.mlp.last().expect("checked")))
            .collect()
    }

    /// Width of the backbone's per-point features.
    pub fn point_width(&self) -> usize {
        *self.fp.last().and_then(|f| f.last()).expect("checked")
    }

    /// Grasp logits per seed: angles × depths.
    pub fn grasp_logits(&self) -> usize {
        self.angles * self.depths
    }

    /// The shape of each array of one training example, as the loader hands it to the
    /// network (`Example`; a batch stacks B of them along the first axis). Written into
    /// `model_config` so an external reader can check its tensors against it
    /// (examples/python/check_training_inputs.py); a test checks it against real examples.
    pub fn input_shapes(&self) -> std::collections::BTreeMap<&'static str, Vec<usize>> {
        let (n, m, v, ad) = (
            self.points,
            self.seeds,
            self.approach_classes,
            self.grasp_logits(),
        );
        [
            ("points", vec![n, 3]),
            ("normals", vec![n, 3]),
            ("gcs", vec![n]),
            ("gcs_known", vec![n]),
            ("seeds", vec![m]),
            ("grasp_direction", vec![m, 3]),
            ("approach", vec![m, v]),
            ("approach_known", vec![m, v]),
            ("grasp", vec![m, ad]),
            ("grasp_known", vec![m, ad]),
        ]
        .into_iter()
        .collect()
    }

    /// Every count positive, every MLP non-empty, one FP layer per SA layer, centroids
    /// decreasing and no more seeds than points.
    pub fn check(&self) -> Result<(), TrainError> {
        let bad = |m: String| Err(TrainError::Config(m));
        if self.sa.is_empty() || self.fp.len() != self.sa.len() {
            return bad(format!(
                "{} SA layers and {} FP layers: need at least one, and as many FP as SA",
                self.sa.len(),
                self.fp.len()
            ));
        }
        let mut prev = self.points;
        for (i, s) in self.sa.iter().enumerate() {
            if s.npoint == 0 || s.npoint > prev || s.nsample == 0 || s.mlp.is_empty() {
                return bad(format!(
                    "sa[{i}]: npoint {} (at most {prev}), nsample {}, {} MLP layers",
                    s.npoint,
                    s.nsample,
                    s.mlp.len()
                ));
            }
            if !(s.radius.is_finite() && s.radius > 0.0) {
                return bad(format!("sa[{i}].radius {}: must be positive", s.radius));
            }
            prev = s.npoint;
        }
        if self.fp.iter().any(|f| f.is_empty() || f.contains(&0))
            || self.sa.iter().any(|s| s.mlp.contains(&0))
            || self.cylinder_mlp.is_empty()
            || self.cylinder_mlp.contains(&0)
        {
            return bad("an MLP with no layers or a zero width".into());
        }
        if self.seeds == 0 || self.seeds > self.points || self.head_width == 0 {
            return bad(format!(
                "seeds {} (1..={}), head_width {}",
                self.seeds, self.points, self.head_width
            ));
        }
        if self.cylinder_nsample == 0
            || !(self.cylinder_radius > 0.0 && self.cylinder_hmin < 0.0 && self.cylinder_hmax > 0.0)
        {
            return bad("cylinder: radius > 0, hmin < 0 < hmax and nsample > 0".into());
        }
        if self.approach_classes == 0 || self.angles == 0 || self.depths == 0 {
            return bad("approach classes, angles and depths must be positive".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_the_paper_one_has_the_released_widths() {
        for p in ["paper", "cpu", "tiny"] {
            NetConfig::preset(p).unwrap().check().unwrap();
        }
        let p = NetConfig::paper();
        assert_eq!(p.sa_widths(), [3, 256, 512, 1024]);
        assert_eq!(p.point_width(), 256);
        assert_eq!(p.grasp_logits(), 84);
        assert!(NetConfig::preset("gpu").is_err());
    }
}
