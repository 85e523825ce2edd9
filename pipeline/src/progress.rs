//! Progress bars (indicatif): one per stage, with counts, rate and ETA. Hidden with `--quiet`
//! or when stderr is not a terminal.

use std::io::IsTerminal;

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};

fn target(quiet: bool) -> ProgressDrawTarget {
    if quiet || !std::io::stderr().is_terminal() {
        ProgressDrawTarget::hidden()
    } else {
        ProgressDrawTarget::stderr_with_hz(8)
    }
}

/// A stage's bar of shards and, for stages that count items inside their shards, a second
/// bar of items below it.
pub fn stage_bars(
    stage: &str,
    len: u64,
    quiet: bool,
    item_unit: Option<&str>,
) -> (ProgressBar, Option<ItemBar>) {
    let mp = MultiProgress::with_draw_target(target(quiet));
    let bar = mp.add(stage_bar(stage, len));
    let items = item_unit.map(|unit| {
        let b = ItemBar::new(stage, unit, len);
        ItemBar {
            bar: mp.add(b.bar),
            ..b
        }
    });
    (bar, items)
}

fn stage_bar(stage: &str, len: u64) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix:>12.bold} [{bar:32.cyan/blue}] {pos}/{len} shards  {per_sec}  ETA {eta}  {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    bar.set_prefix(stage.to_string());
    bar
}

/// A bar of the items inside a stage's shards (see `ItemProgress`), drawn below the stage's
/// shard bar. Its length is extrapolated from the shards that have announced their counts.
pub struct ItemBar {
    pub bar: ProgressBar,
    shards: u64,
    state: std::sync::Mutex<(u64, u64)>,
}

impl ItemBar {
    fn new(stage: &str, unit: &str, shards: u64) -> Self {
        let bar = ProgressBar::new(0);
        bar.set_style(
            ProgressStyle::with_template(&format!(
                "{{prefix:>12.bold}} [{{bar:32.green/blue}}] {{pos}}/~{{len}} {unit}  {{per_sec}}  ETA {{eta}}  {{msg}}"
            ))
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar.set_prefix(stage.to_string());
        ItemBar {
            bar,
            shards: shards.max(1),
            state: std::sync::Mutex::new((0, 0)),
        }
    }
}

impl crate::stage::ItemProgress for ItemBar {
    fn items(&self, total: u64) {
        let mut s = self.state.lock().expect("item bar lock");
        s.0 += total;
        s.1 += 1;
        let estimate = (s.0 as f64 / s.1 as f64 * self.shards as f64).round() as u64;
        self.bar.set_length(estimate.max(s.0));
    }
    fn done(&self, n: u64) {
        self.bar.inc(n);
    }
    fn message(&self, msg: &str) {
        self.bar.set_message(msg.to_string());
    }
}
