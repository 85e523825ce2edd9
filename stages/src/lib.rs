//! graspforge's stages, one module each. Each is a pure function of its parameters, seed,
//! upstream shards and (for `objects`) the source files; the engine does the rest.

use std::collections::BTreeMap;

use graspforge_pipeline::{Registry, boxed};

pub mod arrays;
pub mod clouds;
pub mod columns;
pub mod objects;
pub mod scenes;

/// Every stage this build knows, with the numeric crates' versions for provenance.
pub fn registry() -> Registry {
    let mut r = Registry::new();
    r.register(boxed(objects::Objects));
    r.register(boxed(scenes::Scenes));
    r.register(boxed(clouds::Clouds));
    r.numerics = numerics();
    r
}

/// Versions of the numeric crates this build uses (from Cargo.lock at build time).
pub fn numerics() -> BTreeMap<String, String> {
    env!("GRASPFORGE_NUMERICS")
        .split(',')
        .filter_map(|kv| kv.split_once('='))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect()
}
