/// Why an object was refused. Each variant has a stable reason code (the `reason` column of
/// `rejects`) and names the file and, where it can, the field at fault.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("{file}: unreadable: {message}")]
    Unreadable { file: String, message: String },
    /// A binary STL whose size disagrees with the triangle count in its header.
    #[error(
        "{file}: truncated or padded binary STL: the header says {triangles} triangles ({expected} bytes), the file has {actual} bytes"
    )]
    Truncated {
        file: String,
        triangles: u32,
        expected: u64,
        actual: u64,
    },
    /// The same file (by device and inode) reached again through a link: ingested once, as
    /// `original`.
    #[error("{file}: the same file as {original}, which is ingested instead")]
    Duplicate { file: String, original: String },
    #[error("{file}: unsupported mesh format (extension {extension:?}; expected obj, stl or ply)")]
    UnsupportedFormat { file: String, extension: String },
    #[error("{file}: empty mesh ({what})")]
    Empty { file: String, what: String },
    #[error("{file}: non-finite coordinate at vertex {vertex} ({value})")]
    NonFinite {
        file: String,
        vertex: usize,
        value: String,
    },
    /// `triangle` is None where the reader found the bad index itself (tobj) and did not say where.
    #[error("{file}: {}", index_detail(*triangle, *index, *count))]
    IndexOutOfRange {
        file: String,
        triangle: Option<usize>,
        index: i64,
        count: usize,
    },
    #[error("{file}: zero volume ({volume:.3e} m^3, below the minimum {min:.1e} m^3)")]
    ZeroVolume { file: String, volume: f64, min: f64 },
    #[error("{file}: absurd size: largest extent {extent:.4} m outside [{min}, {max}] m")]
    AbsurdSize {
        file: String,
        extent: f64,
        min: f64,
        max: f64,
    },
    /// Not closed, and its holes are wider than the widest voxel-fill seal: it bounds no
    /// solid to take a mass from or to test containment in.
    #[error(
        "{file}: {topology} mesh ({boundary_edges} boundary edges) bounds no solid: its voxel fill leaks at every seal up to {seal} cells of 1/{resolution} of its largest extent"
    )]
    OpenUnfillable {
        file: String,
        topology: &'static str,
        boundary_edges: usize,
        seal: usize,
        resolution: u32,
    },
    #[error("{file}: metadata {field}: {message}")]
    BadMetadata {
        file: String,
        field: String,
        message: String,
    },
}

fn index_detail(triangle: Option<usize>, index: i64, count: usize) -> String {
    match triangle {
        Some(t) => {
            format!("triangle {t} uses vertex index {index}, but the mesh has {count} vertices")
        }
        None => "a face uses a vertex index beyond the vertex list".to_string(),
    }
}

impl MeshError {
    /// Stable snake_case code.
    pub fn reason(&self) -> &'static str {
        match self {
            MeshError::Unreadable { .. } => "unreadable_file",
            MeshError::Truncated { .. } => "truncated_file",
            MeshError::Duplicate { .. } => "duplicate_file",
            MeshError::UnsupportedFormat { .. } => "unsupported_format",
            MeshError::Empty { .. } => "empty_mesh",
            MeshError::NonFinite { .. } => "non_finite_coordinate",
            MeshError::IndexOutOfRange { .. } => "index_out_of_range",
            MeshError::ZeroVolume { .. } => "zero_volume",
            MeshError::AbsurdSize { .. } => "absurd_size",
            MeshError::OpenUnfillable { .. } => "open_unfillable",
            MeshError::BadMetadata { .. } => "bad_metadata",
        }
    }

    pub fn file(&self) -> &str {
        match self {
            MeshError::Unreadable { file, .. }
            | MeshError::Truncated { file, .. }
            | MeshError::Duplicate { file, .. }
            | MeshError::UnsupportedFormat { file, .. }
            | MeshError::Empty { file, .. }
            | MeshError::NonFinite { file, .. }
            | MeshError::IndexOutOfRange { file, .. }
            | MeshError::ZeroVolume { file, .. }
            | MeshError::AbsurdSize { file, .. }
            | MeshError::OpenUnfillable { file, .. }
            | MeshError::BadMetadata { file, .. } => file,
        }
    }

    /// The element or field at fault, where there is one.
    pub fn field(&self) -> Option<String> {
        match self {
            MeshError::NonFinite { vertex, .. } => Some(format!("vertex {vertex}")),
            MeshError::IndexOutOfRange {
                triangle: Some(t), ..
            } => Some(format!("triangle {t}")),
            MeshError::ZeroVolume { .. } => Some("volume".into()),
            MeshError::AbsurdSize { .. } => Some("extents".into()),
            MeshError::OpenUnfillable { .. } => Some("triangles".into()),
            MeshError::BadMetadata { field, .. } => Some(field.clone()),
            MeshError::Empty { what, .. } => Some(what.clone()),
            _ => None,
        }
    }
}

/// Errors of a whole object set (not of one object).
#[derive(Debug, thiserror::Error)]
pub enum SetError {
    #[error("{path}: {message}")]
    Folder { path: String, message: String },
    #[error("{file}: {field}: {message}")]
    Metadata {
        file: String,
        field: String,
        message: String,
    },
}
