//! Pause points for crash tests.
//!
//! With `GRASPFORGE_PAUSE_AT=<point>:<n>` in the environment, the n-th time (1-based, counted
//! over the whole process) any worker reaches `<point>`, it prints
//! `graspforge: paused at <point> #<n>` to stderr and sleeps forever, so a test can SIGKILL the
//! process at exactly that point. With `GRASPFORGE_RESUME_FILE=<path>` too, it goes on once
//! that file exists (a test of what another process may do meanwhile). Points: `before-run` (shard planned, nothing written),
//! `after-files` (files written, not committed), `after-commit` (entry written), `scratch-saved`
//! (a shard's working file saved, e.g. a training epoch checkpoint).
//! Without the variable this is one relaxed atomic load per call.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

pub const ENV: &str = "GRASPFORGE_PAUSE_AT";
pub const RESUME_ENV: &str = "GRASPFORGE_RESUME_FILE";

struct Pause {
    point: String,
    nth: u64,
    seen: AtomicU64,
}

fn config() -> &'static Option<Pause> {
    static CFG: OnceLock<Option<Pause>> = OnceLock::new();
    CFG.get_or_init(|| {
        let v = std::env::var(ENV).ok()?;
        let (point, n) = v.rsplit_once(':')?;
        Some(Pause {
            point: point.to_string(),
            nth: n.parse().ok()?,
            seen: AtomicU64::new(0),
        })
    })
}

pub fn point(name: &str) {
    if let Some(p) = config()
        && p.point == name
    {
        let n = p.seen.fetch_add(1, Ordering::SeqCst) + 1;
        if n == p.nth {
            eprintln!("graspforge: paused at {name} #{n}");
            let resume = std::env::var_os(RESUME_ENV).map(std::path::PathBuf::from);
            loop {
                match &resume {
                    Some(f) if f.exists() => return,
                    Some(_) => std::thread::sleep(std::time::Duration::from_millis(20)),
                    None => std::thread::sleep(std::time::Duration::from_secs(3600)),
                }
            }
        }
    }
}
