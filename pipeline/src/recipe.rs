//! Recipes: a TOML file naming the stages to run, their parameters and a seed.
//!
//! ```toml
//! seed = 7
//! store = "graspforge-store"      # optional
//! [stages.objects]
//! source = "builtin"
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::{PipelineError, Result};
use crate::stage::{AnyParams, Registry};

/// A recipe as written: unvalidated stage tables.
#[derive(Debug, Clone)]
pub struct RecipeFile {
    /// Where it came from, for error messages.
    pub origin: String,
    pub path: Option<PathBuf>,
    pub seed: u64,
    pub store: Option<String>,
    pub description: Option<String>,
    /// Stage name → its parameter table, in file order.
    pub stages: Vec<(String, toml::Table)>,
    /// Key paths (`stages.objects.density`) set by `--set`, with the assignment: errors about
    /// them name the `--set`, not the file.
    pub overrides: Vec<(String, String)>,
}

const TOP_LEVEL: &[&str] = &["seed", "store", "description", "stages"];

impl RecipeFile {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| PipelineError::File {
            path: path.to_path_buf(),
            message: format!("cannot read recipe: {e}"),
        })?;
        let mut r = Self::parse(&text, &path.display().to_string())?;
        r.path = Some(path.to_path_buf());
        Ok(r)
    }

    pub fn parse(text: &str, origin: &str) -> Result<Self> {
        let err = |path: &str, message: String| PipelineError::Recipe {
            origin: origin.to_string(),
            path: path.to_string(),
            message,
        };
        let doc: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| err("(syntax)", e.to_string()))?;
        for k in doc.keys() {
            if !TOP_LEVEL.contains(&k.as_str()) {
                return Err(err(
                    k,
                    format!("unknown key (expected one of: {})", TOP_LEVEL.join(", ")),
                ));
            }
        }
        let seed = match doc.get("seed") {
            None => return Err(err("seed", "missing: a recipe names its seed".into())),
            Some(toml::Value::Integer(i)) if *i >= 0 => *i as u64,
            Some(v) => {
                return Err(err(
                    "seed",
                    format!("expected a non-negative integer, found {v}"),
                ));
            }
        };
        let store = match doc.get("store") {
            None => None,
            Some(toml::Value::String(s)) => Some(s.clone()),
            Some(v) => return Err(err("store", format!("expected a string, found {v}"))),
        };
        let description = doc
            .get("description")
            .and_then(|v| v.as_str())
            .map(str::to_string);
        let mut stages = Vec::new();
        match doc.get("stages") {
            None => {
                return Err(err(
                    "stages",
                    "missing: a recipe names at least one stage".into(),
                ));
            }
            Some(toml::Value::Table(t)) => {
                for (name, v) in t {
                    match v {
                        toml::Value::Table(p) => stages.push((name.clone(), p.clone())),
                        other => {
                            return Err(err(
                                &format!("stages.{name}"),
                                format!("expected a table, found {other}"),
                            ));
                        }
                    }
                }
            }
            Some(v) => return Err(err("stages", format!("expected a table, found {v}"))),
        }
        Ok(RecipeFile {
            origin: origin.to_string(),
            path: None,
            seed,
            store,
            description,
            stages,
            overrides: vec![],
        })
    }

    /// Apply `--set STAGE.PARAM=VALUE` (or `seed=N`). VALUE is read as a TOML value, else as a
    /// string. A stage the recipe does not name is added.
    pub fn apply_set(&mut self, assignment: &str) -> Result<()> {
        let origin = format!("--set {assignment}");
        let err = |path: &str, message: &str| PipelineError::Recipe {
            origin: origin.clone(),
            path: path.to_string(),
            message: message.to_string(),
        };
        let (lhs, rhs) = assignment
            .split_once('=')
            .ok_or_else(|| err("(syntax)", "expected STAGE.PARAM=VALUE"))?;
        let lhs = lhs.trim();
        let value = parse_value(rhs.trim());
        if lhs == "seed" {
            match value {
                toml::Value::Integer(i) if i >= 0 => self.seed = i as u64,
                _ => return Err(err("seed", "expected a non-negative integer")),
            }
            return Ok(());
        }
        let mut parts = lhs.split('.');
        let stage = parts
            .next()
            .filter(|s| !s.is_empty())
            .ok_or_else(|| err(lhs, "expected STAGE.PARAM"))?;
        let keys: Vec<&str> = parts.collect();
        if keys.is_empty() || keys.iter().any(|k| k.is_empty()) {
            return Err(err(
                lhs,
                "expected STAGE.PARAM (a parameter after the stage name)",
            ));
        }
        let table = match self.stages.iter_mut().find(|(n, _)| n == stage) {
            Some((_, t)) => t,
            None => {
                self.stages.push((stage.to_string(), toml::Table::new()));
                &mut self.stages.last_mut().expect("just pushed").1
            }
        };
        let mut cur = table;
        for k in &keys[..keys.len() - 1] {
            let entry = cur
                .entry(k.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            cur = match entry {
                toml::Value::Table(t) => t,
                _ => return Err(err(lhs, &format!("`{k}` is not a table"))),
            };
        }
        cur.insert(keys[keys.len() - 1].to_string(), value);
        self.overrides.push((format!("stages.{lhs}"), origin));
        Ok(())
    }
}

impl RecipeFile {
    /// An error about a key that a `--set` wrote names that `--set`.
    fn blame_override(&self, e: PipelineError) -> PipelineError {
        match e {
            PipelineError::Recipe {
                path,
                message,
                origin,
            } => {
                let origin = self
                    .overrides
                    .iter()
                    .rev()
                    .find(|(p, _)| path == *p || path.starts_with(&format!("{p}.")))
                    .map(|(_, o)| o.clone())
                    .unwrap_or(origin);
                PipelineError::Recipe {
                    origin,
                    path,
                    message,
                }
            }
            other => other,
        }
    }
}

fn parse_value(s: &str) -> toml::Value {
    match format!("v = {s}").parse::<toml::Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| toml::Value::String(s.to_string())),
        Err(_) => toml::Value::String(s.to_string()),
    }
}

/// A stage of a resolved recipe: validated, typed parameters.
#[derive(Clone)]
pub struct ResolvedStage {
    pub name: String,
    pub params: AnyParams,
    /// The full parameters (defaults filled in), as JSON.
    pub params_json: Value,
}

/// A recipe validated against a registry, its stages in dependency order.
#[derive(Clone)]
pub struct Recipe {
    pub origin: String,
    pub seed: u64,
    pub store: Option<String>,
    pub description: Option<String>,
    pub stages: Vec<ResolvedStage>,
    /// Set by `until` when it left stages out: a run's recipe records it, so the commands
    /// that read the recorded recipe (`status`, `tag`, `diff`, `timing-report`) can say which
    /// stages it does not cover.
    pub cut: Option<Cut>,
}

/// A recipe cut by `run --until`: the stage it stopped at and the recipe's stages it left out,
/// in a dependency order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Cut {
    pub until: String,
    pub left_out: Vec<String>,
}

impl Cut {
    /// `describe` for a report on the recipe a store's last run recorded, which a recipe
    /// file would replace.
    pub fn describe_last_run(&self) -> String {
        format!(
            "{} (pass the recipe file for the whole recipe)",
            self.describe()
        )
    }

    /// One line for a report on a cut recipe.
    pub fn describe(&self) -> String {
        format!(
            "the recipe was cut by --until {}: {} {} not in it",
            self.until,
            self.left_out.join(", "),
            if self.left_out.len() == 1 {
                "is"
            } else {
                "are"
            }
        )
    }
}

/// What is recorded in the store (`_meta/recipe.json`) so `status` can plan without the file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RecipeRecord {
    pub origin: String,
    pub seed: u64,
    pub description: Option<String>,
    /// Stage name → full parameters.
    pub stages: BTreeMap<String, Value>,
    /// Dependency order.
    pub order: Vec<String>,
    /// The run was cut by `--until`; absent otherwise (and in records made before the field).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cut: Option<Cut>,
}

impl Recipe {
    /// The same recipe with `--set` overrides applied and validated again (e.g. a store's
    /// recorded recipe, which has no file to edit).
    pub fn with_sets(&self, sets: &[String], registry: &Registry) -> Result<Recipe> {
        if sets.is_empty() {
            return Ok(self.clone());
        }
        let mut file = RecipeFile {
            origin: self.origin.clone(),
            path: None,
            seed: self.seed,
            store: None,
            description: self.description.clone(),
            stages: self
                .stages
                .iter()
                .map(|s| {
                    (
                        s.name.clone(),
                        toml::Table::try_from(&s.params_json).expect("params are tables"),
                    )
                })
                .collect(),
            overrides: vec![],
        };
        for s in sets {
            file.apply_set(s)?;
        }
        let mut r = Recipe::resolve(&file, registry)?;
        // A `--set` on a stage a cut left out brings that stage back (with its defaults).
        r.cut = self.cut.clone().and_then(|mut c| {
            c.left_out
                .retain(|n| !r.stages.iter().any(|s| &s.name == n));
            (!c.left_out.is_empty()).then_some(c)
        });
        Ok(r)
    }

    /// Validate stage names, parameters and the graph.
    pub fn resolve(file: &RecipeFile, registry: &Registry) -> Result<Self> {
        let mut parsed: BTreeMap<String, ResolvedStage> = BTreeMap::new();
        for (name, table) in &file.stages {
            let stage = registry.get(name).ok_or_else(|| PipelineError::Recipe {
                origin: file.origin.clone(),
                path: format!("stages.{name}"),
                message: format!("unknown stage (known: {})", registry.names().join(", ")),
            })?;
            let prefix = format!("stages.{name}");
            let (params, params_json) = stage
                .parse_params(table.clone(), &file.origin, &prefix)
                .map_err(|e| file.blame_override(e))?;
            parsed.insert(
                name.clone(),
                ResolvedStage {
                    name: name.clone(),
                    params,
                    params_json,
                },
            );
        }
        let names: Vec<String> = file.stages.iter().map(|(n, _)| n.clone()).collect();
        let order = crate::dag::order(&names, registry)?;
        let stages = order
            .into_iter()
            .map(|n| parsed.remove(&n).expect("parsed every stage"))
            .collect();
        Ok(Recipe {
            origin: file.origin.clone(),
            seed: file.seed,
            store: file.store.clone(),
            description: file.description.clone(),
            stages,
            cut: None,
        })
    }

    /// Keep only `until` and the stages it depends on.
    pub fn until(mut self, until: &str, registry: &Registry) -> Result<Self> {
        if !self.stages.iter().any(|s| s.name == until) {
            return Err(PipelineError::Dag(format!(
                "--until {until}: the recipe has no stage named {until}"
            )));
        }
        let keep = crate::dag::ancestors(until, registry);
        let (kept, left): (Vec<_>, Vec<_>) = self
            .stages
            .into_iter()
            .partition(|s| keep.contains(&s.name));
        self.stages = kept;
        // Cutting a cut recipe again leaves out what the first cut did as well, after these
        // (which it may read).
        let mut left_out: Vec<String> = left.into_iter().map(|s| s.name).collect();
        left_out.extend(self.cut.map(|c| c.left_out).unwrap_or_default());
        self.cut = (!left_out.is_empty()).then(|| Cut {
            until: until.to_string(),
            left_out,
        });
        Ok(self)
    }

    pub fn record(&self) -> RecipeRecord {
        RecipeRecord {
            origin: self.origin.clone(),
            seed: self.seed,
            description: self.description.clone(),
            stages: self
                .stages
                .iter()
                .map(|s| (s.name.clone(), s.params_json.clone()))
                .collect(),
            order: self.stages.iter().map(|s| s.name.clone()).collect(),
            cut: self.cut.clone(),
        }
    }

    /// Rebuild from a stored record (re-validated against the registry).
    pub fn from_record(rec: &RecipeRecord, registry: &Registry, origin: &str) -> Result<Self> {
        let mut stages = Vec::new();
        for name in &rec.order {
            let json = rec.stages.get(name).ok_or_else(|| PipelineError::Corrupt {
                path: origin.to_string(),
                message: format!("stage {name} listed in order but has no parameters"),
            })?;
            let table: toml::Table =
                toml::Table::try_from(json).map_err(|e| PipelineError::Corrupt {
                    path: origin.to_string(),
                    message: format!("stages.{name}: {e}"),
                })?;
            stages.push((name.clone(), table));
        }
        let file = RecipeFile {
            origin: origin.to_string(),
            path: None,
            seed: rec.seed,
            store: None,
            description: rec.description.clone(),
            stages,
            overrides: vec![],
        };
        Ok(Recipe {
            cut: rec.cut.clone(),
            ..Self::resolve(&file, registry)?
        })
    }
}
