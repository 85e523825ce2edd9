//! Cache keys and seeds.
//!
//! A shard key is blake3 over a canonical, length-prefixed encoding of everything that can
//! change the shard's bytes (see docs/storage.md, "Shard keys"). Every field is written as
//! `u64 little-endian byte length ‖ bytes`, so no two field sequences encode alike.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// Domain tags: bump the suffix if the encoding itself changes.
pub const SHARD_KEY_DOMAIN: &str = "graspforge/shard-key/v1";
pub const SEED_DOMAIN: &str = "graspforge/seed/v1";

/// A 32-byte blake3 digest, shown as 64 lowercase hex digits.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ShardKey(pub [u8; 32]);

impl ShardKey {
    pub fn hex(&self) -> String {
        blake3::Hash::from_bytes(self.0).to_hex().to_string()
    }
    pub fn parse(s: &str) -> Option<Self> {
        blake3::Hash::from_hex(s)
            .ok()
            .map(|h| ShardKey(*h.as_bytes()))
    }
}

impl std::fmt::Debug for ShardKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ShardKey({})", &self.hex()[..16])
    }
}
impl std::fmt::Display for ShardKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.hex())
    }
}
impl Serialize for ShardKey {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.hex())
    }
}
impl<'de> Deserialize<'de> for ShardKey {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        ShardKey::parse(&s).ok_or_else(|| serde::de::Error::custom(format!("not a shard key: {s}")))
    }
}

/// Length-prefixed field encoder feeding blake3.
pub struct KeyEncoder(blake3::Hasher);

impl KeyEncoder {
    pub fn new(domain: &str) -> Self {
        let mut e = KeyEncoder(blake3::Hasher::new());
        e.bytes(domain.as_bytes());
        e
    }
    pub fn bytes(&mut self, b: &[u8]) -> &mut Self {
        self.0.update(&(b.len() as u64).to_le_bytes());
        self.0.update(b);
        self
    }
    pub fn str(&mut self, s: &str) -> &mut Self {
        self.bytes(s.as_bytes())
    }
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.bytes(&v.to_le_bytes())
    }
    pub fn finish(&self) -> [u8; 32] {
        *self.0.finalize().as_bytes()
    }
}

/// Canonical JSON: object keys sorted (serde_json's map is a BTreeMap here), no whitespace,
/// numbers in serde_json's shortest round-trip form.
pub fn canonical_json(v: &Value) -> String {
    fn sort(v: &Value) -> Value {
        match v {
            Value::Object(m) => {
                let sorted: std::collections::BTreeMap<String, Value> =
                    m.iter().map(|(k, v)| (k.clone(), sort(v))).collect();
                Value::Object(sorted.into_iter().collect())
            }
            Value::Array(a) => Value::Array(a.iter().map(sort).collect()),
            other => other.clone(),
        }
    }
    serde_json::to_string(&sort(v)).expect("JSON values always serialise")
}

/// An upstream shard a shard reads, as it enters the key.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct UpstreamKey {
    pub stage: String,
    pub shard_id: String,
    pub key: ShardKey,
}

/// Everything that goes into a shard key.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct KeyInputs {
    pub stage: String,
    pub stage_version: u32,
    /// (table, schema version), sorted by table.
    pub schemas: Vec<(String, u32)>,
    /// The stage's key parameters, canonical JSON.
    pub params: Value,
    pub seed: u64,
    pub shard_id: String,
    /// Digest of the shard's external inputs (e.g. the mesh file's bytes), if any.
    pub fingerprint: Option<String>,
    /// Sorted.
    pub upstream: Vec<UpstreamKey>,
}

impl KeyInputs {
    pub fn key(&self) -> ShardKey {
        let mut e = KeyEncoder::new(SHARD_KEY_DOMAIN);
        e.str(&self.stage).u64(self.stage_version as u64);
        e.u64(self.schemas.len() as u64);
        for (t, v) in &self.schemas {
            e.str(t).u64(*v as u64);
        }
        e.str(&canonical_json(&self.params));
        e.u64(self.seed);
        e.str(&self.shard_id);
        match &self.fingerprint {
            None => e.u64(0),
            Some(f) => e.u64(1).str(f),
        };
        e.u64(self.upstream.len() as u64);
        for u in &self.upstream {
            e.str(&u.stage).str(&u.shard_id).bytes(&u.key.0);
        }
        ShardKey(e.finish())
    }
}

/// The seed of one item's random draws: derived from (recipe seed, stage, item id) only, so it
/// does not depend on thread count, scheduling or which other items exist.
pub fn derive_seed(recipe_seed: u64, stage: &str, item: &str) -> u64 {
    let mut e = KeyEncoder::new(SEED_DOMAIN);
    e.u64(recipe_seed).str(stage).str(item);
    let h = e.finish();
    u64::from_le_bytes(h[..8].try_into().expect("8 bytes"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs() -> KeyInputs {
        KeyInputs {
            stage: "s".into(),
            stage_version: 1,
            schemas: vec![("t".into(), 1)],
            params: serde_json::json!({"b": 1, "a": [1.5, "x"]}),
            seed: 7,
            shard_id: "x".into(),
            fingerprint: None,
            upstream: vec![],
        }
    }

    #[test]
    fn every_field_changes_the_key() {
        let base = inputs().key();
        let mut v = inputs();
        v.stage_version = 2;
        assert_ne!(v.key(), base);
        let mut v = inputs();
        v.schemas[0].1 = 2;
        assert_ne!(v.key(), base);
        let mut v = inputs();
        v.params = serde_json::json!({"b": 2, "a": [1.5, "x"]});
        assert_ne!(v.key(), base);
        let mut v = inputs();
        v.seed = 8;
        assert_ne!(v.key(), base);
        let mut v = inputs();
        v.shard_id = "y".into();
        assert_ne!(v.key(), base);
        let mut v = inputs();
        v.fingerprint = Some(String::new());
        assert_ne!(v.key(), base, "an empty fingerprint differs from none");
        let mut v = inputs();
        v.upstream.push(UpstreamKey {
            stage: "u".into(),
            shard_id: "0".into(),
            key: base,
        });
        assert_ne!(v.key(), base);
    }

    #[test]
    fn key_ignores_json_key_order_and_is_stable() {
        let mut v = inputs();
        v.params = serde_json::json!({"a": [1.5, "x"], "b": 1});
        assert_eq!(v.key(), inputs().key());
        // Pinned: the encoding is part of the storage format (docs/storage.md).
        assert_eq!(canonical_json(&inputs().params), r#"{"a":[1.5,"x"],"b":1}"#);
    }

    #[test]
    fn length_prefix_separates_fields() {
        let mut a = KeyEncoder::new("d");
        a.str("ab").str("c");
        let mut b = KeyEncoder::new("d");
        b.str("a").str("bc");
        assert_ne!(a.finish(), b.finish());
    }

    #[test]
    fn seeds_differ_by_each_part() {
        let s = derive_seed(1, "objects", "a");
        assert_ne!(s, derive_seed(2, "objects", "a"));
        assert_ne!(s, derive_seed(1, "scenes", "a"));
        assert_ne!(s, derive_seed(1, "objects", "b"));
        assert_eq!(s, derive_seed(1, "objects", "a"));
    }
}
