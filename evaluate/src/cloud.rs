//! Point clouds for inference: from a PLY file with normals, a Parquet file in the `clouds`
//! schema, an npz of `points` and `normals`, or a cloud of a store; checked before use.

use std::io::{Cursor, Read};
use std::path::Path;

use graspforge_schemas::clouds as cschema;
use graspforge_stages::columns::Rows;

use crate::EvalError;

/// A cloud in the world frame: flat xyz, flat unit normals (facing the camera), and per point
/// the instance hit when the cloud was rendered by graspforge (None for an outside cloud).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud {
    pub points: Vec<f32>,
    pub normals: Vec<f32>,
    pub instances: Option<Vec<u32>>,
}

impl PointCloud {
    pub fn len(&self) -> usize {
        self.points.len() / 3
    }
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
    pub fn point(&self, i: usize) -> [f32; 3] {
        [
            self.points[3 * i],
            self.points[3 * i + 1],
            self.points[3 * i + 2],
        ]
    }
    pub fn normal(&self, i: usize) -> [f32; 3] {
        [
            self.normals[3 * i],
            self.normals[3 * i + 1],
            self.normals[3 * i + 2],
        ]
    }

    /// Scale every normal to unit length (training saw unit normals; an outside file may
    /// not have them). Call after `check`, which refuses zero-length ones.
    pub fn normalise_normals(&mut self) {
        for n in self.normals.chunks_exact_mut(3) {
            let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            n.iter_mut().for_each(|x| *x /= l);
        }
    }

    /// The points within `radius` of `centre`, as a cloud of their own.
    pub fn near(&self, centre: [f32; 3], radius: f32) -> PointCloud {
        let r2 = radius * radius;
        let idx: Vec<usize> = (0..self.len())
            .filter(|&i| {
                let p = self.point(i);
                (0..3).map(|k| (p[k] - centre[k]).powi(2)).sum::<f32>() <= r2
            })
            .collect();
        PointCloud {
            points: idx.iter().flat_map(|&i| self.point(i)).collect(),
            normals: idx.iter().flat_map(|&i| self.normal(i)).collect(),
            instances: self
                .instances
                .as_ref()
                .map(|ids| idx.iter().map(|&i| ids[i]).collect()),
        }
    }

    /// Usable for inference: at least one point, as many normals as points, every value
    /// finite and every normal of non-zero length. `origin` names the cloud in the error.
    pub fn check(&self, origin: &str) -> Result<(), EvalError> {
        let bad = |m: String| Err(EvalError::input(origin, m));
        if self.points.is_empty() {
            return bad("the cloud has zero points".into());
        }
        if !self.points.len().is_multiple_of(3) {
            return bad(format!(
                "points: {} values, not x, y, z triples",
                self.points.len()
            ));
        }
        if self.normals.len() != self.points.len() {
            return bad(format!(
                "normals: {} values for {} points (a cloud needs one normal per point)",
                self.normals.len(),
                self.len()
            ));
        }
        if let Some(i) = self.points.iter().position(|x| !x.is_finite()) {
            return bad(format!(
                "points: point {} has a non-finite coordinate ({})",
                i / 3,
                self.points[i]
            ));
        }
        if let Some(i) = self.normals.iter().position(|x| !x.is_finite()) {
            return bad(format!(
                "normals: normal {} has a non-finite component ({})",
                i / 3,
                self.normals[i]
            ));
        }
        if let Some(i) = (0..self.len()).find(|&i| {
            let n = self.normal(i);
            n[0] * n[0] + n[1] * n[1] + n[2] * n[2] < 1e-12
        }) {
            return bad(format!("normals: normal {i} has zero length"));
        }
        if let Some(ids) = &self.instances
            && ids.len() != self.len()
        {
            return bad(format!(
                "instance_ids: {} values for {} points",
                ids.len(),
                self.len()
            ));
        }
        Ok(())
    }
}

/// Read a cloud file by its extension (`.ply`, `.parquet`, `.npz`) and check it. A Parquet
/// file may hold several clouds: `cloud_id` picks one (default: the first row).
pub fn read_cloud(path: &Path, cloud_id: Option<u32>) -> Result<PointCloud, EvalError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| EvalError::input(&name, e.to_string()))?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let cloud = match ext.as_deref() {
        Some("ply") => read_ply(&name, &bytes)?,
        Some("parquet") => read_parquet(&name, bytes, cloud_id)?,
        Some("npz") => read_npz(&name, &bytes)?,
        _ => {
            return Err(EvalError::input(
                &name,
                "unknown cloud format: expected .ply (with nx, ny, nz), .parquet (the clouds schema) or .npz (points, normals)",
            ));
        }
    };
    cloud.check(&name)?;
    let mut cloud = cloud;
    cloud.normalise_normals();
    Ok(cloud)
}

fn read_ply(name: &str, bytes: &[u8]) -> Result<PointCloud, EvalError> {
    let parser = ply_rs::parser::Parser::<ply_rs::ply::DefaultElement>::new();
    let ply = parser
        .read_ply(&mut Cursor::new(bytes))
        .map_err(|e| EvalError::input(name, format!("not a readable PLY file: {e}")))?;
    let Some(vs) = ply.payload.get("vertex") else {
        return Ok(PointCloud::default());
    };
    let mut c = PointCloud::default();
    for (i, v) in vs.iter().enumerate() {
        for (names, out) in [
            (["x", "y", "z"], &mut c.points),
            (["nx", "ny", "nz"], &mut c.normals),
        ] {
            for n in names {
                let x = v
                    .get(n)
                    .and_then(graspforge_datasets::mesh::ply_scalar)
                    .ok_or_else(|| {
                        EvalError::input(
                            name,
                            format!(
                                "vertex {i}: no numeric property {n}{}",
                                if n.starts_with('n') {
                                    " (a cloud needs normals: nx, ny, nz)"
                                } else {
                                    ""
                                }
                            ),
                        )
                    })?;
                out.push(x as f32);
            }
        }
    }
    Ok(c)
}

fn read_parquet(
    name: &str,
    bytes: Vec<u8>,
    cloud_id: Option<u32>,
) -> Result<PointCloud, EvalError> {
    let batches = graspforge_pipeline::parquet_io::decode(name, bytes::Bytes::from(bytes))
        .map_err(|e| EvalError::input(name, e.to_string()))?;
    let field = |e: graspforge_pipeline::StageError| EvalError::input(name, e.to_string());
    for b in &batches {
        let r = Rows::new(cschema::CLOUD_POINTS, b);
        for i in 0..r.len() {
            if let Some(want) = cloud_id
                && r.u32("cloud_id", i).map_err(field)? != want
            {
                continue;
            }
            let instances = match b.column_by_name("instance_ids") {
                Some(_) => Some(r.u32_list("instance_ids", i).map_err(field)?),
                None => None,
            };
            return Ok(PointCloud {
                points: r.f32_list("points", i).map_err(field)?,
                normals: r.f32_list("normals", i).map_err(field)?,
                instances,
            });
        }
    }
    Err(EvalError::input(
        name,
        match cloud_id {
            Some(id) => format!("cloud_id: no row with cloud_id {id}"),
            None => "the file has no rows (zero clouds)".into(),
        },
    ))
}

/// One array of an npz: its f32 values (f4 or f8, C order) and shape.
fn npy(name: &str, entry: &str, data: &[u8]) -> Result<(Vec<f32>, Vec<usize>), EvalError> {
    let bad = |m: &str| EvalError::input(name, format!("{entry}: {m}"));
    if data.len() < 10 || &data[..6] != b"\x93NUMPY" {
        return Err(bad("not an .npy array"));
    }
    let (hlen, start) = match data[6] {
        1 => (u16::from_le_bytes([data[8], data[9]]) as usize, 10),
        2 | 3 if data.len() >= 12 => (
            u32::from_le_bytes([data[8], data[9], data[10], data[11]]) as usize,
            12,
        ),
        _ => return Err(bad("unsupported .npy version")),
    };
    let header = std::str::from_utf8(
        data.get(start..start + hlen)
            .ok_or_else(|| bad("cut short"))?,
    )
    .map_err(|_| bad("header is not text"))?;
    let value = |key: &str| -> Option<&str> {
        let at = header.find(&format!("'{key}'"))? + key.len() + 2;
        Some(header[at..].trim_start_matches([':', ' ']))
    };
    let descr = value("descr").ok_or_else(|| bad("header has no descr"))?;
    let width = if descr.starts_with("'<f4'") {
        4
    } else if descr.starts_with("'<f8'") {
        8
    } else {
        return Err(bad(
            "dtype must be little-endian float32 or float64 ('<f4', '<f8')",
        ));
    };
    if value("fortran_order").is_some_and(|v| v.starts_with("True")) {
        return Err(bad(
            "Fortran-ordered arrays are not supported (use np.ascontiguousarray)",
        ));
    }
    let shape_text = value("shape").ok_or_else(|| bad("header has no shape"))?;
    let inner = shape_text
        .trim_start_matches('(')
        .split(')')
        .next()
        .unwrap_or("");
    let shape: Vec<usize> = inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse()
                .map_err(|_| bad("shape is not a tuple of integers"))
        })
        .collect::<Result<_, _>>()?;
    let n = shape
        .iter()
        .try_fold(1usize, |a, &d| a.checked_mul(d))
        .filter(|n| n.checked_mul(width).is_some())
        .ok_or_else(|| bad("shape too large"))?;
    let body = &data[start + hlen..];
    if body.len() < n * width {
        return Err(bad("fewer values than its shape says"));
    }
    let values = (0..n)
        .map(|i| {
            let b = &body[i * width..(i + 1) * width];
            if width == 4 {
                f32::from_le_bytes([b[0], b[1], b[2], b[3]])
            } else {
                f64::from_le_bytes(b.try_into().expect("8 bytes")) as f32
            }
        })
        .collect();
    Ok((values, shape))
}

fn read_npz(name: &str, bytes: &[u8]) -> Result<PointCloud, EvalError> {
    let mut zip = zip::ZipArchive::new(Cursor::new(bytes))
        .map_err(|e| EvalError::input(name, format!("not an npz (zip) archive: {e}")))?;
    let mut array = |key: &str| -> Result<Vec<f32>, EvalError> {
        let entry = format!("{key}.npy");
        let mut f = zip.by_name(&entry).map_err(|_| {
            EvalError::input(
                name,
                format!(
                    "{key}: no such array (an npz cloud holds `points` and `normals`, each N×3)"
                ),
            )
        })?;
        let mut data = Vec::new();
        f.read_to_end(&mut data)
            .map_err(|e| EvalError::input(name, format!("{entry}: {e}")))?;
        let (v, shape) = npy(name, &entry, &data)?;
        if shape.len() != 2 || shape[1] != 3 {
            return Err(EvalError::input(
                name,
                format!("{key}: shape {shape:?}, expected (N, 3)"),
            ));
        }
        Ok(v)
    };
    let points = array("points")?;
    let normals = array("normals")?;
    Ok(PointCloud {
        points,
        normals,
        instances: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(points: Vec<f32>, normals: Vec<f32>) -> PointCloud {
        PointCloud {
            points,
            normals,
            instances: None,
        }
    }

    #[test]
    fn bad_clouds_are_refused_with_the_field_named() {
        let ok = cloud(vec![0.0, 0.0, 0.0], vec![0.0, 0.0, 1.0]);
        ok.check("c").unwrap();
        let e = cloud(vec![], vec![])
            .check("c.ply")
            .unwrap_err()
            .to_string();
        assert!(e.contains("c.ply") && e.contains("zero points"), "{e}");
        let e = cloud(vec![0.0, f32::NAN, 0.0], vec![0.0, 0.0, 1.0])
            .check("c")
            .unwrap_err()
            .to_string();
        assert!(e.contains("points: point 0") && e.contains("NaN"), "{e}");
        let e = cloud(vec![0.0; 3], vec![])
            .check("c")
            .unwrap_err()
            .to_string();
        assert!(e.contains("normals"), "{e}");
        let e = cloud(vec![0.0; 3], vec![0.0; 3])
            .check("c")
            .unwrap_err()
            .to_string();
        assert!(e.contains("zero length"), "{e}");
    }

    #[test]
    fn an_npy_array_decodes_with_its_shape() {
        let header = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }";
        let mut h = header.to_string();
        while !(10 + h.len() + 1).is_multiple_of(64) {
            h.push(' ');
        }
        h.push('\n');
        let mut data = b"\x93NUMPY\x01\x00".to_vec();
        data.extend((h.len() as u16).to_le_bytes());
        data.extend(h.as_bytes());
        for x in [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0] {
            data.extend(x.to_le_bytes());
        }
        let (v, shape) = npy("f.npz", "points.npy", &data).unwrap();
        assert_eq!(shape, [2, 3]);
        assert_eq!(v, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    }
}
