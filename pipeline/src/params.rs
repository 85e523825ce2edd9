//! Parameters declared once. A stage's parameter struct is written with [`params!`]: each
//! field carries its doc comment, default, unit and (optionally) allowed range, and the
//! macro generates the struct, its `Default`, its documentation for `stages --json` and the
//! docs, and the range and finiteness checks every recipe goes through at parse time.
//!
//! ```ignore
//! graspforge_pipeline::params! {
//!     /// The `centres` stage's parameters.
//!     pub struct CentresParams {
//!         /// Centres per object instance, all points if fewer (released: 300).
//!         pub per_object: u32 = 300, unit "count", range 1..;
//!         /// Instances with fewer cloud points get no centres.
//!         pub min_points: u32 = 10, unit "count";
//!     }
//! }
//! ```

use std::fmt::Display;
use std::ops::{Bound, RangeBounds};

use serde::Serialize;

use crate::stage::ParamProblem;

/// Documentation of one parameter, as `params!` declares it.
#[derive(Debug, Clone, Serialize)]
pub struct ParamDoc {
    pub name: &'static str,
    /// SI unit, or `1` (dimensionless), `count`, `flag`, `choice`, `path`, `list`, `map`.
    pub unit: &'static str,
    pub doc: String,
    /// The allowed range (`[1, ∞)`, `(0, 0.05]`), if one is declared.
    pub range: Option<String>,
}

/// What `params!` implements: the declared facts of a parameter struct.
pub trait Params {
    /// Every field's doc, unit and range, in declaration order.
    fn docs() -> Vec<ParamDoc>;
    /// Declared ranges and finiteness (every float, also inside arrays and maps), with the
    /// field's name as the path.
    fn check_declared(&self) -> Result<(), ParamProblem>;
}

/// A value whose floats can be checked for finiteness (NaN and ±inf are never a parameter:
/// JSON would write them all as null, so they would share one shard key).
/// A choice (an enum) is always finite: `impl Finite for MyChoice {}`.
pub trait Finite {
    fn finite(&self) -> bool {
        true
    }
}

macro_rules! finite_always {
    ($($t:ty),*) => { $(impl Finite for $t { fn finite(&self) -> bool { true } })* };
}
finite_always!(u8, u16, u32, u64, usize, i32, i64, bool, String);

impl Finite for f64 {
    fn finite(&self) -> bool {
        self.is_finite()
    }
}
impl Finite for f32 {
    fn finite(&self) -> bool {
        self.is_finite()
    }
}
impl<T: Finite, const N: usize> Finite for [T; N] {
    fn finite(&self) -> bool {
        self.iter().all(Finite::finite)
    }
}
impl<T: Finite> Finite for Vec<T> {
    fn finite(&self) -> bool {
        self.iter().all(Finite::finite)
    }
}
impl<T: Finite> Finite for Option<T> {
    fn finite(&self) -> bool {
        self.as_ref().is_none_or(Finite::finite)
    }
}
impl<K, V: Finite> Finite for std::collections::BTreeMap<K, V> {
    fn finite(&self) -> bool {
        self.values().all(Finite::finite)
    }
}

/// Strictly positive: `range POSITIVE` on a float field.
pub const POSITIVE: (Bound<f64>, Bound<f64>) = (Bound::Excluded(0.0), Bound::Unbounded);

/// (0, hi]: positive and at most `hi`.
pub const fn up_to(hi: f64) -> (Bound<f64>, Bound<f64>) {
    (Bound::Excluded(0.0), Bound::Included(hi))
}

/// A range as interval notation: `[1, ∞)`, `(0, 0.05]`.
pub fn range_text<T: Display, R: RangeBounds<T>>(r: &R) -> String {
    let lo = match r.start_bound() {
        Bound::Included(x) => format!("[{x}"),
        Bound::Excluded(x) => format!("({x}"),
        Bound::Unbounded => "(-∞".into(),
    };
    let hi = match r.end_bound() {
        Bound::Included(x) => format!("{x}]"),
        Bound::Excluded(x) => format!("{x})"),
        Bound::Unbounded => "∞)".into(),
    };
    format!("{lo}, {hi}")
}

/// `field` is finite, and inside `range` if one is declared.
pub fn check_field<T: Finite + PartialOrd + Display, R: RangeBounds<T>>(
    field: &str,
    value: &T,
    range: Option<&R>,
) -> Result<(), ParamProblem> {
    if !value.finite() {
        return Err(ParamProblem {
            path: field.to_string(),
            message: "must be finite (not nan or inf)".into(),
        });
    }
    if let Some(r) = range {
        let above = match r.start_bound() {
            Bound::Included(lo) => value >= lo,
            Bound::Excluded(lo) => value > lo,
            Bound::Unbounded => true,
        };
        let below = match r.end_bound() {
            Bound::Included(hi) => value <= hi,
            Bound::Excluded(hi) => value < hi,
            Bound::Unbounded => true,
        };
        if !(above && below) {
            return Err(ParamProblem {
                path: field.to_string(),
                message: format!("{value} is outside the allowed range {}", range_text(r)),
            });
        }
    }
    Ok(())
}

/// `field` is finite (for values without an order: arrays, lists, maps, strings).
pub fn check_finite<T: Finite>(field: &str, value: &T) -> Result<(), ParamProblem> {
    if value.finite() {
        Ok(())
    } else {
        Err(ParamProblem {
            path: field.to_string(),
            message: "must be finite (not nan or inf), every number of it".into(),
        })
    }
}

/// The one-line doc of a field from its doc-comment lines.
pub fn join_doc(lines: &[&str]) -> String {
    lines
        .iter()
        .map(|l| l.trim())
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

/// Declare a parameter struct once: see the module docs.
#[macro_export]
macro_rules! params {
    (
        $(#[$smeta:meta])*
        $vis:vis struct $name:ident {
            $(
                $(#[doc = $doc:literal])*
                $fvis:vis $field:ident : $ty:ty = $default:expr , unit $unit:literal
                    $(, range $range:expr)? ;
            )*
        }
    ) => {
        $(#[$smeta])*
        #[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
        #[serde(deny_unknown_fields, default)]
        $vis struct $name {
            $( $(#[doc = $doc])* $fvis $field: $ty, )*
        }

        impl Default for $name {
            fn default() -> Self {
                $name { $( $field: $default, )* }
            }
        }

        impl $crate::params::Params for $name {
            fn docs() -> Vec<$crate::params::ParamDoc> {
                vec![$(
                    $crate::params::ParamDoc {
                        name: stringify!($field),
                        unit: $unit,
                        doc: $crate::params::join_doc(&[$($doc),*]),
                        range: $crate::params_range_text!($($range)?),
                    },
                )*]
            }
            fn check_declared(&self) -> Result<(), $crate::ParamProblem> {
                $( $crate::params_check!(self, $field $(, $range)?); )*
                Ok(())
            }
        }
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! params_range_text {
    () => {
        None
    };
    ($range:expr) => {
        Some($crate::params::range_text(&$range))
    };
}

#[doc(hidden)]
#[macro_export]
macro_rules! params_check {
    ($self:ident, $field:ident) => {
        $crate::params::check_finite(stringify!($field), &$self.$field)?
    };
    ($self:ident, $field:ident, $range:expr) => {
        $crate::params::check_field(stringify!($field), &$self.$field, Some(&$range))?
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    crate::params! {
        /// A test struct.
        pub struct Demo {
            /// How many.
            /// Two lines of doc.
            pub count: u32 = 3, unit "count", range 1..;
            /// A length.
            pub length: f64 = 0.5, unit "m", range 0.0..=1.0;
            /// Corners.
            pub corners: [f64; 2] = [0.0, 1.0], unit "m";
            pub name: String = "x".into(), unit "choice";
        }
    }

    #[test]
    fn one_declaration_gives_defaults_docs_and_checks() {
        let d = Demo::default();
        assert_eq!((d.count, d.length, d.corners), (3, 0.5, [0.0, 1.0]));
        let docs = Demo::docs();
        assert_eq!(docs[0].doc, "How many. Two lines of doc.");
        assert_eq!(docs[0].range.as_deref(), Some("[1, ∞)"));
        assert_eq!(docs[1].range.as_deref(), Some("[0, 1]"));
        assert_eq!(docs[1].unit, "m");
        assert_eq!(docs[3].doc, "");
        assert!(d.check_declared().is_ok());
        let bad = |f: fn(&mut Demo)| {
            let mut d = Demo::default();
            f(&mut d);
            d.check_declared().unwrap_err()
        };
        let e = bad(|d| d.count = 0);
        assert_eq!(
            (e.path.as_str(), e.message.as_str()),
            ("count", "0 is outside the allowed range [1, ∞)")
        );
        assert_eq!(bad(|d| d.length = 1.5).path, "length");
        assert_eq!(
            bad(|d| d.length = f64::NAN).message,
            "must be finite (not nan or inf)"
        );
        assert_eq!(bad(|d| d.corners[1] = f64::INFINITY).path, "corners");
    }
}
