//! Tables of the `objects` stage.

use super::*;

pub const OBJECTS: &str = "objects";
pub const OBJECT_MESHES: &str = "object_meshes";
pub const OBJECT_HULLS: &str = "object_hulls";

table! {
    pub fn objects() {
        name: OBJECTS,
        version: 4,
        doc: "One row per accepted object. Key: object_id. The object frame has its origin at the centre of mass, axes as in the source file, metres.",
        let f64v = |n| fixed_list_of(DataType::Float64, n);
        fields: vec![
            field("object_id", DataType::Utf8, false, "", "stable id: the file's path in its folder without extension, or `builtin/<kind>-<n>`"),
            field("name", DataType::Utf8, false, "", "display name (metadata `name`, else the id)"),
            field("source", DataType::Utf8, false, "", "`folder` or `builtin`"),
            field("set", DataType::Utf8, true, "", "object set (metadata `set`; `builtin` for the generator); null where the metadata does not say"),
            field("licence", DataType::Utf8, true, "", "licence of the mesh (metadata `licence`, an SPDX id where one exists); null where the metadata does not say"),
            field("file", DataType::Utf8, true, "", "path of the mesh file relative to the folder (null for builtin)"),
            field("kind", DataType::Utf8, false, "", "`mesh` for files; the primitive kind for builtin objects"),
            field("level", DataType::UInt8, false, "", "grasp difficulty level 1 (easy) to 4 (adversarial), the Dex-Net 4.0 rubric"),
            field("level_source", DataType::Utf8, false, "", "where the level comes from: `metadata`, `recipe` (objects.level), `generator` (built-in kinds) or `geometry` (objects.level = 0)"),
            field("level_rule", DataType::Utf8, true, "", "for `geometry`: `solid` (1), `varied` (2), `low_solidity` or `thin_part` (3); docs/reference.md"),
            field("units", DataType::Utf8, false, "", "length unit of the source file (m, cm, mm, in)"),
            field("scale", DataType::Float64, false, "m/unit", "factor applied to source coordinates to get metres (unit × metadata scale)"),
            field("mesh_blake3", DataType::Utf8, false, "", "blake3 of the source bytes (or of the generator's spec for builtin)"),
            field("input_vertices", DataType::UInt32, false, "", "vertices as read"),
            field("input_triangles", DataType::UInt32, false, "", "triangles as read (polygons fan-triangulated)"),
            field("vertices", DataType::UInt32, false, "", "vertices after merging duplicates"),
            field("triangles", DataType::UInt32, false, "", "triangles after dropping degenerate ones"),
            field("merged_vertices", DataType::UInt32, false, "", "vertices removed by merging"),
            field("dropped_triangles", DataType::UInt32, false, "", "degenerate or duplicate triangles removed"),
            field("watertight", DataType::Boolean, false, "", "every edge shared by exactly two consistently oriented triangles"),
            field("boundary_edges", DataType::UInt32, false, "", "edges used by one triangle"),
            field("non_manifold_edges", DataType::UInt32, false, "", "edges used by three or more triangles, or twice in the same direction"),
            field("manifold", DataType::Boolean, false, "", "no edge is used by three or more triangles or twice in the same direction"),
            field("topology", DataType::Utf8, false, "", "reason code: `closed` (watertight), `open` (manifold with boundary edges) or `non_manifold`; anything but `closed` takes its volume and mass from its voxel fill"),
            field("flipped", DataType::Boolean, false, "", "triangle winding was inverted (negative signed volume) and was flipped"),
            field("convex", DataType::Boolean, false, "", "mesh volume within 1% of its convex hull's"),
            field("volume", DataType::Float64, false, "m^3", "enclosed volume used for mass"),
            field("mass_source", DataType::Utf8, false, "", "`mesh` (watertight: exact mesh integrals) or `voxel_fill` (not watertight: the sealed voxel fill, docs/reference.md \"Objects\")"),
            field("fill_seal", DataType::UInt8, true, "cells", "for `voxel_fill`: the seal (2, 4 or 8 cells of objects.fill_resolution) at which the fill held; null for closed meshes"),
            field("density", DataType::Float64, false, "kg/m^3", "density used for mass"),
            field("mass", DataType::Float64, false, "kg", "volume × density"),
            field("friction", DataType::Float64, false, "", "Coulomb friction coefficient for physics"),
            field("com_in_source", f64v(3), false, "m", "centre of mass in the (scaled) source frame: source point = object point + this"),
            field("extents", f64v(3), false, "m", "axis-aligned bounding box size in the object frame"),
            field("aabb_min", f64v(3), false, "m", "bounding box minimum corner in the object frame"),
            field("inertia", f64v(9), false, "kg*m^2", "inertia tensor about the centre of mass, object axes, row-major 3×3"),
            field("hull_count", DataType::UInt32, false, "", "convex parts in object_hulls"),
            field("hull_volume", DataType::Float64, false, "m^3", "summed volume of the convex parts (≥ volume; overlap and voxel error included)"),
        ],
    }
}

table! {
    pub fn object_meshes() {
        name: OBJECT_MESHES,
        version: 1,
        doc: "One row per accepted object: the cleaned render mesh in the object frame. Key: object_id; joins objects.object_id.",
        fields: vec![
            field("object_id", DataType::Utf8, false, "", "joins objects.object_id"),
            field("vertices", list_of(DataType::Float32), false, "m", "flat x,y,z triples in the object frame"),
            field("triangles", list_of(DataType::UInt32), false, "", "flat vertex-index triples, counter-clockwise seen from outside"),
        ],
    }
}

table! {
    pub fn object_hulls() {
        name: OBJECT_HULLS,
        version: 1,
        doc: "One row per convex part of an object's decomposition, for physics. Key: (object_id, part).",
        fields: vec![
            field("object_id", DataType::Utf8, false, "", "joins objects.object_id"),
            field("part", DataType::UInt32, false, "", "part index, 0-based"),
            field("vertices", list_of(DataType::Float32), false, "m", "flat x,y,z triples of the hull's vertices, object frame"),
            field("triangles", list_of(DataType::UInt32), false, "", "flat vertex-index triples of the hull's faces"),
            field("volume", DataType::Float64, false, "m^3", "volume of this part"),
        ],
    }
}
