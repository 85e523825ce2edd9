//! Reading meshes: OBJ (tobj), STL binary and ASCII (stl_io), PLY (ply-rs).

use std::io::Cursor;

use crate::error::MeshError;

/// A mesh as read: coordinates in the file's units, indices unchecked (i64 so a negative or
/// huge index survives to be reported).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RawMesh {
    pub vertices: Vec<[f64; 3]>,
    pub triangles: Vec<[i64; 3]>,
}

/// Which reader a file needs, by extension (case-insensitive).
pub fn format_of(file: &str) -> Option<&'static str> {
    let ext = file.rsplit_once('.')?.1.to_ascii_lowercase();
    match ext.as_str() {
        "obj" => Some("obj"),
        "stl" => Some("stl"),
        "ply" => Some("ply"),
        _ => None,
    }
}

/// A binary STL is an 80-byte header, a u32 triangle count and 50 bytes per triangle; a file
/// of another size is cut short or carries extra data, and reading only what the header says
/// would give a wrong surface and a wrong mass. ASCII STL (starting `solid`, of a size that is
/// not the binary one) is left to the reader.
fn check_stl_size(file: &str, bytes: &[u8]) -> Result<(), MeshError> {
    if bytes.len() < 84 {
        if bytes.starts_with(b"solid") {
            return Ok(());
        }
        return Err(MeshError::Truncated {
            file: file.to_string(),
            triangles: 0,
            expected: 84,
            actual: bytes.len() as u64,
        });
    }
    let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]);
    let expected = 84 + 50 * n as u64;
    let actual = bytes.len() as u64;
    if actual == expected || bytes.starts_with(b"solid") {
        return Ok(());
    }
    Err(MeshError::Truncated {
        file: file.to_string(),
        triangles: n,
        expected,
        actual,
    })
}

/// Parse `bytes` as the format its name says. `file` names it in errors.
pub fn read_mesh(file: &str, bytes: &[u8]) -> Result<RawMesh, MeshError> {
    let unreadable = |m: String| MeshError::Unreadable {
        file: file.to_string(),
        message: m,
    };
    match format_of(file) {
        Some("obj") => read_obj(file, bytes),
        Some("stl") => {
            check_stl_size(file, bytes)?;
            let m =
                stl_io::read_stl(&mut Cursor::new(bytes)).map_err(|e| unreadable(e.to_string()))?;
            Ok(RawMesh {
                vertices: m
                    .vertices
                    .iter()
                    .map(|v| [v.0[0] as f64, v.0[1] as f64, v.0[2] as f64])
                    .collect(),
                triangles: m
                    .faces
                    .iter()
                    .map(|f| {
                        [
                            f.vertices[0] as i64,
                            f.vertices[1] as i64,
                            f.vertices[2] as i64,
                        ]
                    })
                    .collect(),
            })
        }
        Some("ply") => read_ply(file, bytes),
        _ => Err(MeshError::UnsupportedFormat {
            file: file.to_string(),
            extension: file
                .rsplit_once('.')
                .map(|(_, e)| e.to_string())
                .unwrap_or_default(),
        }),
    }
}

fn read_obj(file: &str, bytes: &[u8]) -> Result<RawMesh, MeshError> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, _) = tobj::load_obj_buf(&mut Cursor::new(bytes), &opts, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| match e {
        tobj::LoadError::FaceVertexOutOfBounds => MeshError::IndexOutOfRange {
            file: file.to_string(),
            triangle: None,
            index: -1,
            count: 0,
        },
        other => MeshError::Unreadable {
            file: file.to_string(),
            message: other.to_string(),
        },
    })?;
    let mut out = RawMesh::default();
    for m in models {
        let base = out.vertices.len() as i64;
        let p = &m.mesh.positions;
        out.vertices.extend(
            p.chunks_exact(3)
                .map(|c| [c[0] as f64, c[1] as f64, c[2] as f64]),
        );
        out.triangles.extend(
            m.mesh
                .indices
                .chunks_exact(3)
                .map(|t| [base + t[0] as i64, base + t[1] as i64, base + t[2] as i64]),
        );
    }
    Ok(out)
}

/// A PLY scalar property as f64 (None for a list): what every reader of PLY vertex data needs.
pub fn ply_scalar(p: &ply_rs::ply::Property) -> Option<f64> {
    use ply_rs::ply::Property;
    Some(match p {
        Property::Char(v) => *v as f64,
        Property::UChar(v) => *v as f64,
        Property::Short(v) => *v as f64,
        Property::UShort(v) => *v as f64,
        Property::Int(v) => *v as f64,
        Property::UInt(v) => *v as f64,
        Property::Float(v) => *v as f64,
        Property::Double(v) => *v,
        _ => return None,
    })
}

fn read_ply(file: &str, bytes: &[u8]) -> Result<RawMesh, MeshError> {
    use ply_rs::ply::Property;
    let unreadable = |m: String| MeshError::Unreadable {
        file: file.to_string(),
        message: m,
    };
    let parser = ply_rs::parser::Parser::<ply_rs::ply::DefaultElement>::new();
    let ply = parser
        .read_ply(&mut Cursor::new(bytes))
        .map_err(|e| unreadable(e.to_string()))?;
    let scalar = ply_scalar;
    let list = |p: &Property| -> Option<Vec<i64>> {
        Some(match p {
            Property::ListChar(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListUChar(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListShort(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListUShort(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListInt(v) => v.iter().map(|&x| x as i64).collect(),
            Property::ListUInt(v) => v.iter().map(|&x| x as i64).collect(),
            _ => return None,
        })
    };
    let mut out = RawMesh::default();
    if let Some(vs) = ply.payload.get("vertex") {
        for (i, v) in vs.iter().enumerate() {
            let mut c = [0.0; 3];
            for (k, name) in ["x", "y", "z"].iter().enumerate() {
                c[k] = v
                    .get(*name)
                    .and_then(scalar)
                    .ok_or_else(|| unreadable(format!("vertex {i}: no numeric property {name}")))?;
            }
            out.vertices.push(c);
        }
    }
    if let Some(fs) = ply.payload.get("face") {
        for (i, f) in fs.iter().enumerate() {
            let idx = f
                .get("vertex_indices")
                .or_else(|| f.get("vertex_index"))
                .and_then(list)
                .ok_or_else(|| unreadable(format!("face {i}: no vertex_indices list")))?;
            // Fan-triangulate polygons.
            for k in 1..idx.len().saturating_sub(1) {
                out.triangles.push([idx[0], idx[k], idx[k + 1]]);
            }
        }
    }
    Ok(out)
}

/// Write a mesh as binary STL (for tests and fixtures).
pub fn write_stl(vertices: &[[f64; 3]], triangles: &[[u32; 3]]) -> Vec<u8> {
    let tris: Vec<stl_io::Triangle> = triangles
        .iter()
        .map(|t| {
            let v = |i: u32| {
                let p = vertices[i as usize];
                stl_io::Vertex::new([p[0] as f32, p[1] as f32, p[2] as f32])
            };
            stl_io::Triangle {
                normal: stl_io::Normal::new([0.0, 0.0, 0.0]),
                vertices: [v(t[0]), v(t[1]), v(t[2])],
            }
        })
        .collect();
    let mut out = Vec::new();
    stl_io::write_stl(&mut out, tris.iter()).expect("writing to memory");
    out
}
