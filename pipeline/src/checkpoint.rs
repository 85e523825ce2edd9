//! Log checkpoints: compacted copies of the commit log, so that opening a store reads a few
//! large objects instead of one small object per entry.
//!
//! A checkpoint covers the entries `from..upto` (a block of `checkpoint_every()` entries, 1,000
//! by default) and lives at `_checkpoints/<from>-<upto>.jsonl.zst`. Like every log object it is
//! created with put-if-absent and never rewritten, and it is written only from a log that has
//! every entry of its block readable: a block with a gap or an undecodable entry, even one a
//! tombstone accounts for, is never checkpointed, and readers read it entry by entry.
//!
//! Why blocks rather than Delta Lake's cumulative snapshots: a snapshot of "every entry so
//! far" every 1,000 commits writes O(N²) bytes (about 7.5 GB over a 100k-entry log of
//! 1.5 KB entries); blocks write each entry once more, and a reader fetches every block with
//! `READ_CONCURRENCY` requests in flight, then lists only the entries past the last block.
//!
//! The writer is whoever commits the last entry of a block (`Log::commit`); `gc` writes any
//! block that is missing (a writer killed between its commit and its checkpoint, or a store
//! from before checkpoints). Two writers of the same block write the same bytes, since a
//! block is the canonical JSON of the decoded entries, so either may win.
//!
//! Format: one header line of JSON (`format`, `from`, `upto`, `bytes`, `blake3`), a newline,
//! then `bytes` bytes of zstd-compressed JSON lines, one `{"n": N, "entry": {...}}` per entry
//! in number order. The blake3 checksum is of the compressed bytes. A checkpoint that fails
//! any check is skipped by readers (the entries are read one by one instead), reported by
//! `verify`, and removed and rewritten by `repair`.
//!
//! A checkpoint is also a second copy of its entries: `Log::load_all` (verify, repair) reads
//! every entry file and takes the checkpoint's copy of one that is missing or undecodable;
//! `repair` writes it back.

use std::sync::OnceLock;

use bytes::Bytes;
use serde::{Deserialize, Serialize};
use serde_json::Value;

pub const CHECKPOINT_PREFIX: &str = "_checkpoints";
/// Entries per checkpoint unless `GRASPFORGE_CHECKPOINT_EVERY` says otherwise (0: write none).
pub const CHECKPOINT_EVERY: u64 = 1000;
pub const CHECKPOINT_FORMAT: u32 = 1;
/// zstd level: JSON entries shrink about 10× at level 3, and decode at hundreds of MB/s.
const ZSTD_LEVEL: i32 = 3;

/// Entries per checkpoint: `GRASPFORGE_CHECKPOINT_EVERY` when set to a whole number, else
/// `CHECKPOINT_EVERY`. Read once per process.
pub fn checkpoint_every() -> u64 {
    static EVERY: OnceLock<u64> = OnceLock::new();
    *EVERY.get_or_init(|| {
        std::env::var("GRASPFORGE_CHECKPOINT_EVERY")
            .ok()
            .and_then(|v| v.trim().parse().ok())
            .unwrap_or(CHECKPOINT_EVERY)
    })
}

pub fn checkpoint_path(from: u64, upto: u64) -> String {
    format!("{CHECKPOINT_PREFIX}/{from:020}-{upto:020}.jsonl.zst")
}

/// The block `(from, upto)` of a `_checkpoints/` path, if it is named like a checkpoint.
pub fn checkpoint_range(path: &str) -> Option<(u64, u64)> {
    let name = path
        .strip_prefix(CHECKPOINT_PREFIX)?
        .strip_prefix('/')?
        .strip_suffix(".jsonl.zst")?;
    let (a, b) = name.split_once('-')?;
    let (from, upto) = (a.parse().ok()?, b.parse().ok()?);
    (from < upto).then_some((from, upto))
}

#[derive(Debug, Serialize, Deserialize)]
struct Header {
    format: u32,
    from: u64,
    upto: u64,
    /// Length of the compressed body after the header line.
    bytes: u64,
    /// blake3 of the compressed body, hex.
    blake3: String,
}

#[derive(Serialize)]
struct LineOut<'a> {
    n: u64,
    entry: &'a Value,
}

#[derive(Deserialize)]
struct LineIn {
    n: u64,
    entry: Value,
}

/// The bytes of the checkpoint of entries `from..upto`; `entries` holds each number of the
/// block once, in order, as the entry's JSON.
pub fn encode(from: u64, upto: u64, entries: &[(u64, Value)]) -> Bytes {
    debug_assert!(entries.iter().map(|e| e.0).eq(from..upto));
    let mut body = Vec::new();
    for (n, entry) in entries {
        serde_json::to_writer(&mut body, &LineOut { n: *n, entry }).expect("entries serialise");
        body.push(b'\n');
    }
    let packed = zstd::bulk::compress(&body, ZSTD_LEVEL).expect("zstd compresses to memory");
    let header = Header {
        format: CHECKPOINT_FORMAT,
        from,
        upto,
        bytes: packed.len() as u64,
        blake3: blake3::hash(&packed).to_hex().to_string(),
    };
    let mut out = serde_json::to_vec(&header).expect("headers serialise");
    out.push(b'\n');
    out.extend_from_slice(&packed);
    Bytes::from(out)
}

/// The entries of a checkpoint named for `from..upto`, as JSON, or what is wrong with it.
pub fn decode(from: u64, upto: u64, b: &[u8]) -> Result<Vec<(u64, Value)>, String> {
    let nl = b.iter().position(|&c| c == b'\n').ok_or("no header line")?;
    let header: Header = serde_json::from_slice(&b[..nl]).map_err(|e| format!("header: {e}"))?;
    if header.format != CHECKPOINT_FORMAT {
        return Err(format!(
            "checkpoint format {} (this build reads {CHECKPOINT_FORMAT})",
            header.format
        ));
    }
    if (header.from, header.upto) != (from, upto) {
        return Err(format!(
            "header covers {}..{}, the name {from}..{upto}",
            header.from, header.upto
        ));
    }
    let packed = &b[nl + 1..];
    if packed.len() as u64 != header.bytes {
        return Err(format!(
            "body is {} bytes, the header says {}",
            packed.len(),
            header.bytes
        ));
    }
    if blake3::hash(packed).to_hex().as_str() != header.blake3 {
        return Err("blake3 checksum of the body differs from the header".into());
    }
    let body = zstd::stream::decode_all(packed).map_err(|e| format!("zstd: {e}"))?;
    let mut out = Vec::with_capacity((upto - from) as usize);
    for (i, line) in body
        .split(|&c| c == b'\n')
        .filter(|l| !l.is_empty())
        .enumerate()
    {
        let l: LineIn = serde_json::from_slice(line).map_err(|e| format!("line {}: {e}", i + 1))?;
        if l.n != from + i as u64 {
            return Err(format!(
                "line {} holds entry {}, expected {}",
                i + 1,
                l.n,
                from + i as u64
            ));
        }
        out.push((l.n, l.entry));
    }
    if out.len() as u64 != upto - from {
        return Err(format!(
            "{} entries, the block has {}",
            out.len(),
            upto - from
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_bad_bytes_are_named() {
        let p = checkpoint_path(1000, 2000);
        assert_eq!(
            p,
            "_checkpoints/00000000000000001000-00000000000000002000.jsonl.zst"
        );
        assert_eq!(checkpoint_range(&p), Some((1000, 2000)));
        assert_eq!(checkpoint_range("_checkpoints/x.jsonl.zst"), None);
        assert_eq!(checkpoint_range(&checkpoint_path(5, 5)), None);

        let entries: Vec<(u64, Value)> = (10..13)
            .map(|n| (n, serde_json::json!({"format": 1, "n": n})))
            .collect();
        let b = encode(10, 13, &entries);
        assert_eq!(decode(10, 13, &b).unwrap(), entries);
        assert!(decode(10, 14, &b).unwrap_err().contains("the name 10..14"));
        let mut flipped = b.to_vec();
        let last = flipped.len() - 1;
        flipped[last] ^= 1;
        assert!(decode(10, 13, &flipped).unwrap_err().contains("checksum"));
        assert!(
            decode(10, 13, &b[..b.len() - 1])
                .unwrap_err()
                .contains("bytes")
        );
    }
}
