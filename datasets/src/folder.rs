//! Folder object sets: every OBJ / STL / PLY file below a folder, with an optional metadata
//! file (`objects.toml` by default) at its root:
//!
//! ```toml
//! [defaults]             # applies to every object
//! units = "mm"           # m, cm, mm, in
//! level = 2
//! [objects."002_master_chef_can"]   # key: the object id (path without extension)
//! name = "master chef can"
//! level = 1
//! density = 400.0
//! friction = 0.6
//! scale = 1.0
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::SetError;
use crate::mesh::format_of;

/// One object's metadata; every field optional (a missing one falls back to `[defaults]`, then
/// to the stage parameters).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MetaEntry {
    pub name: Option<String>,
    pub level: Option<i64>,
    pub units: Option<String>,
    pub scale: Option<f64>,
    pub density: Option<f64>,
    pub friction: Option<f64>,
}

impl MetaEntry {
    /// `self` with gaps filled from `base`.
    pub fn over(&self, base: &MetaEntry) -> MetaEntry {
        MetaEntry {
            name: self.name.clone().or_else(|| base.name.clone()),
            level: self.level.or(base.level),
            units: self.units.clone().or_else(|| base.units.clone()),
            scale: self.scale.or(base.scale),
            density: self.density.or(base.density),
            friction: self.friction.or(base.friction),
        }
    }
}

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct MetaFile {
    #[serde(default)]
    defaults: MetaEntry,
    #[serde(default)]
    objects: BTreeMap<String, MetaEntry>,
}

/// A mesh file of a folder set.
#[derive(Debug, Clone, PartialEq)]
pub struct FolderObject {
    pub id: String,
    /// Relative to the folder, '/'-separated.
    pub rel_path: String,
    pub path: PathBuf,
    /// `[defaults]` merged under this object's own entry.
    pub meta: MetaEntry,
}

/// Scan `root` (sorted, hidden files skipped) and resolve metadata.
pub fn scan(root: &Path, metadata_file: &str) -> Result<Vec<FolderObject>, SetError> {
    let folder_err = |p: &Path, m: String| SetError::Folder {
        path: p.display().to_string(),
        message: m,
    };
    if !root.is_dir() {
        return Err(folder_err(
            root,
            "not a folder (objects.source names a folder of meshes, or `builtin`)".into(),
        ));
    }
    let mut files = Vec::new();
    let mut dirs = vec![root.to_path_buf()];
    while let Some(d) = dirs.pop() {
        let rd = std::fs::read_dir(&d).map_err(|e| folder_err(&d, e.to_string()))?;
        for ent in rd {
            let ent = ent.map_err(|e| folder_err(&d, e.to_string()))?;
            let p = ent.path();
            let name = ent.file_name().to_string_lossy().to_string();
            if name.starts_with('.') {
                continue;
            }
            if p.is_dir() {
                dirs.push(p);
            } else if format_of(&name).is_some() {
                let rel = p
                    .strip_prefix(root)
                    .expect("below root")
                    .to_string_lossy()
                    .replace('\\', "/");
                files.push((rel, p));
            }
        }
    }
    files.sort();
    // Ids are paths without extension; where two files share one, both keep their extension.
    let stem = |rel: &str| {
        rel.rsplit_once('.')
            .map(|(s, _)| s.to_string())
            .unwrap_or_else(|| rel.to_string())
    };
    let mut count: BTreeMap<String, usize> = BTreeMap::new();
    for (rel, _) in &files {
        *count.entry(stem(rel)).or_default() += 1;
    }
    let meta_path = root.join(metadata_file);
    let meta: MetaFile = if meta_path.is_file() {
        let text = std::fs::read_to_string(&meta_path)
            .map_err(|e| folder_err(&meta_path, e.to_string()))?;
        let de = toml::Deserializer::parse(&text).map_err(|e| SetError::Metadata {
            file: meta_path.display().to_string(),
            field: "(syntax)".into(),
            message: e.to_string(),
        })?;
        serde_path_to_error_like(de, &meta_path)?
    } else {
        MetaFile::default()
    };
    let mut out = Vec::new();
    for (rel, path) in files {
        let s = stem(&rel);
        let id = if count[&s] > 1 { rel.clone() } else { s };
        let own = meta.objects.get(&id).cloned().unwrap_or_default();
        out.push(FolderObject {
            meta: own.over(&meta.defaults),
            id,
            rel_path: rel,
            path,
        });
    }
    for key in meta.objects.keys() {
        if !out.iter().any(|o| &o.id == key) {
            return Err(SetError::Metadata {
                file: meta_path.display().to_string(),
                field: format!("objects.{key}"),
                message: "no mesh file in the folder has this id".into(),
            });
        }
    }
    Ok(out)
}

fn serde_path_to_error_like(de: toml::Deserializer<'_>, file: &Path) -> Result<MetaFile, SetError> {
    MetaFile::deserialize(de).map_err(|e| SetError::Metadata {
        file: file.display().to_string(),
        field: "(structure)".into(),
        message: e.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scans_sorted_with_metadata_and_rejects_unknown_keys() {
        let d = tempfile::tempdir().unwrap();
        std::fs::create_dir(d.path().join("sub")).unwrap();
        for f in [
            "b.stl",
            "a.obj",
            "sub/c.ply",
            "notes.txt",
            ".hidden.stl",
            "x.stl",
            "x.obj",
        ] {
            std::fs::write(d.path().join(f), b"").unwrap();
        }
        std::fs::write(
            d.path().join("objects.toml"),
            "[defaults]\nlevel = 3\n[objects.a]\nname = \"A\"\nunits = \"mm\"\n",
        )
        .unwrap();
        let objs = scan(d.path(), "objects.toml").unwrap();
        let ids: Vec<&str> = objs.iter().map(|o| o.id.as_str()).collect();
        assert_eq!(ids, ["a", "b", "sub/c", "x.obj", "x.stl"]);
        assert_eq!(objs[0].meta.name.as_deref(), Some("A"));
        assert_eq!(objs[0].meta.units.as_deref(), Some("mm"));
        assert_eq!(objs[0].meta.level, Some(3));
        assert_eq!(objs[1].meta.level, Some(3));

        std::fs::write(d.path().join("objects.toml"), "[objects.a]\ncolour = 1\n").unwrap();
        let e = scan(d.path(), "objects.toml").unwrap_err().to_string();
        assert!(e.contains("objects.toml") && e.contains("colour"), "{e}");
        std::fs::write(d.path().join("objects.toml"), "[objects.zzz]\nlevel = 1\n").unwrap();
        let e = scan(d.path(), "objects.toml").unwrap_err().to_string();
        assert!(e.contains("objects.zzz"), "{e}");
    }
}
