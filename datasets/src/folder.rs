//! Folder object sets: every OBJ / STL / PLY file below a folder, with optional metadata files
//! (`objects.toml` by default). A metadata file applies to the files in its folder and below,
//! so a folder of sets can give each set its own; its keys are object ids relative to its
//! folder. Deeper files override shallower ones, field by field, and an object's own entry
//! overrides every `[defaults]`:
//!
//! ```toml
//! [defaults]             # applies to every object below this folder
//! units = "mm"           # m, cm, mm, in
//! level = 2
//! set = "ycb"            # the object set's name (reports count per set)
//! licence = "CC-BY-4.0"  # recorded per object in `objects`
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
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub set: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub licence: Option<String>,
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
            set: self.set.clone().or_else(|| base.set.clone()),
            licence: self.licence.clone().or_else(|| base.licence.clone()),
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
    /// The same real file (device and inode) as this earlier object's, reached again through
    /// a link: it is kept in the list so that the objects stage can say so, and ingested once.
    pub duplicate_of: Option<String>,
}

/// A file's or folder's identity across links: (device, inode) on Unix, the canonical path
/// elsewhere.
fn real_id(p: &Path) -> std::io::Result<(u64, u64, PathBuf)> {
    let m = std::fs::metadata(p)?;
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        let _ = &m;
        Ok((m.dev(), m.ino(), PathBuf::new()))
    }
    #[cfg(not(unix))]
    {
        let _ = m;
        Ok((0, 0, std::fs::canonicalize(p)?))
    }
}

/// Scan `root` (sorted, hidden files skipped) and resolve metadata. Folders are walked in name
/// order, each real folder once (a link back to a folder already walked, `loop -> .`, is not
/// walked again), and symbolic links are followed only with `follow_links`. A real file reached
/// twice is listed twice, the later path with `duplicate_of` the first.
pub fn scan(
    root: &Path,
    metadata_file: &str,
    follow_links: bool,
) -> Result<Vec<FolderObject>, SetError> {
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
    let mut seen_dirs = std::collections::HashSet::new();
    seen_dirs.insert(real_id(root).map_err(|e| folder_err(root, e.to_string()))?);
    // Depth first, in name order, real entries before links, so that a real path claims a
    // folder or a file before any link to it, the same way on every run.
    let mut dirs = vec![(root.to_path_buf(), false)];
    // (folder relative to root with a trailing '/', "" for the root; its metadata file)
    let mut meta_files: Vec<(String, PathBuf)> = Vec::new();
    while let Some((d, via_link)) = dirs.pop() {
        let mf = d.join(metadata_file);
        if mf.is_file() {
            let rel = d
                .strip_prefix(root)
                .expect("below root")
                .to_string_lossy()
                .replace('\\', "/");
            meta_files.push((if rel.is_empty() { rel } else { rel + "/" }, mf));
        }
        let rd = std::fs::read_dir(&d).map_err(|e| folder_err(&d, e.to_string()))?;
        let mut entries = Vec::new();
        for ent in rd {
            let ent = ent.map_err(|e| folder_err(&d, e.to_string()))?;
            let link = ent.file_type().map(|t| t.is_symlink()).unwrap_or(false);
            entries.push((link, ent.file_name(), ent.path()));
        }
        entries.sort();
        let mut subdirs = Vec::new();
        for (link, name, p) in entries {
            let name = name.to_string_lossy().to_string();
            if name.starts_with('.') || (link && !follow_links) {
                continue;
            }
            if p.is_dir() {
                // A folder already walked (through another path or a link) is not walked again.
                let id = real_id(&p).map_err(|e| folder_err(&p, e.to_string()))?;
                if seen_dirs.insert(id) {
                    subdirs.push((p, via_link || link));
                }
            } else if format_of(&name).is_some() {
                let rel = p
                    .strip_prefix(root)
                    .expect("below root")
                    .to_string_lossy()
                    .replace('\\', "/");
                files.push((via_link || link, rel, p));
            }
        }
        dirs.extend(subdirs.into_iter().rev());
    }
    // Which path of a real file is the one ingested: a path without links first, then in name
    // order; the rest are duplicates of it.
    files.sort();
    let mut first_of: BTreeMap<(u64, u64, PathBuf), String> = BTreeMap::new();
    let mut duplicate: BTreeMap<String, PathBuf> = BTreeMap::new();
    for (_, rel, path) in &files {
        // An unreadable file has no identity; ingestion will say why it cannot be read.
        if let Ok(real) = real_id(path) {
            match first_of.get(&real) {
                Some(first) => {
                    duplicate.insert(rel.clone(), PathBuf::from(first));
                }
                None => {
                    first_of.insert(real, rel.clone());
                }
            }
        }
    }
    let mut files: Vec<(String, PathBuf)> = files.into_iter().map(|(_, r, p)| (r, p)).collect();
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
    let mut metas: Vec<(String, PathBuf, MetaFile)> = Vec::new();
    for (prefix, path) in meta_files {
        let text = std::fs::read_to_string(&path).map_err(|e| folder_err(&path, e.to_string()))?;
        let de = toml::Deserializer::parse(&text).map_err(|e| SetError::Metadata {
            file: path.display().to_string(),
            field: "(syntax)".into(),
            message: e.to_string(),
        })?;
        let m = serde_path_to_error_like(de, &path)?;
        metas.push((prefix, path, m));
    }
    // Shallow to deep, so deeper files are applied later and win.
    metas.sort_by(|a, b| a.0.len().cmp(&b.0.len()).then(a.0.cmp(&b.0)));
    let id_of = |rel: &str| {
        let s = stem(rel);
        if count[&s] > 1 { rel.to_string() } else { s }
    };
    let mut out = Vec::new();
    for (rel, path) in files {
        let id = id_of(&rel);
        let mut meta = MetaEntry::default();
        for (_, _, m) in metas.iter().filter(|m| id.starts_with(&m.0)) {
            meta = m.defaults.over(&meta);
        }
        for (prefix, _, m) in metas.iter().filter(|m| id.starts_with(&m.0)) {
            if let Some(own) = m.objects.get(&id[prefix.len()..]) {
                meta = own.over(&meta);
            }
        }
        let duplicate_of = duplicate
            .get(&rel)
            .map(|first| id_of(&first.to_string_lossy()));
        out.push(FolderObject {
            meta,
            id,
            rel_path: rel,
            path,
            duplicate_of,
        });
    }
    for (prefix, path, m) in &metas {
        for key in m.objects.keys() {
            let full = format!("{prefix}{key}");
            if !out.iter().any(|o| o.id == full) {
                return Err(SetError::Metadata {
                    file: path.display().to_string(),
                    field: format!("objects.{key}"),
                    message: "no mesh file in the folder has this id".into(),
                });
            }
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
        let objs = scan(d.path(), "objects.toml", true).unwrap();
        let ids: Vec<&str> = objs.iter().map(|o| o.id.as_str()).collect();
        assert_eq!(ids, ["a", "b", "sub/c", "x.obj", "x.stl"]);
        assert_eq!(objs[0].meta.name.as_deref(), Some("A"));
        assert_eq!(objs[0].meta.units.as_deref(), Some("mm"));
        assert_eq!(objs[0].meta.level, Some(3));
        assert_eq!(objs[1].meta.level, Some(3));

        std::fs::write(d.path().join("objects.toml"), "[objects.a]\ncolour = 1\n").unwrap();
        let e = scan(d.path(), "objects.toml", true)
            .unwrap_err()
            .to_string();
        assert!(e.contains("objects.toml") && e.contains("colour"), "{e}");
        std::fs::write(d.path().join("objects.toml"), "[objects.zzz]\nlevel = 1\n").unwrap();
        let e = scan(d.path(), "objects.toml", true)
            .unwrap_err()
            .to_string();
        assert!(e.contains("objects.zzz"), "{e}");
    }

    #[test]
    fn each_set_folder_can_carry_its_own_metadata() {
        let d = tempfile::tempdir().unwrap();
        let ycb = d.path().join("ycb");
        std::fs::create_dir(&ycb).unwrap();
        std::fs::write(ycb.join("a.stl"), "solid a\nendsolid a\n").unwrap();
        std::fs::write(d.path().join("b.stl"), "solid b\nendsolid b\n").unwrap();
        std::fs::write(
            d.path().join("objects.toml"),
            "[defaults]\nunits = \"mm\"\nlevel = 2\n[objects.b]\nname = \"B\"\n",
        )
        .unwrap();
        std::fs::write(
            ycb.join("objects.toml"),
            "[defaults]\nunits = \"m\"\nset = \"ycb\"\nlicence = \"CC-BY-4.0\"\n[objects.a]\nlevel = 3\n",
        )
        .unwrap();
        let objs = scan(d.path(), "objects.toml", true).unwrap();
        let ids: Vec<&str> = objs.iter().map(|o| o.id.as_str()).collect();
        assert_eq!(ids, ["b", "ycb/a"]);
        let (b, a) = (&objs[0].meta, &objs[1].meta);
        assert_eq!(
            (
                b.units.as_deref(),
                b.level,
                b.set.as_deref(),
                b.name.as_deref()
            ),
            (Some("mm"), Some(2), None, Some("B"))
        );
        assert_eq!(
            (
                a.units.as_deref(),
                a.level,
                a.set.as_deref(),
                a.licence.as_deref()
            ),
            (Some("m"), Some(3), Some("ycb"), Some("CC-BY-4.0"))
        );
        // A key of the set's file is relative to the set's folder; a stray one names that file.
        std::fs::write(ycb.join("objects.toml"), "[objects.b]\nlevel = 1\n").unwrap();
        let e = scan(d.path(), "objects.toml", true)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("ycb/objects.toml") && e.contains("objects.b"),
            "{e}"
        );
    }
}
