//! Settings declared once. A configuration type (serde + schemars + `Default`) holds each
//! setting's name, type, default and doc; a [`Setting`] adds only the command-line flag that sets
//! its key. Every flag is an assignment to a key of the configuration file, typed as the file
//! types it: `--enter-confidence 0.8` is `detector.enter_confidence = 0.8`.
//!
//! A [`Registry`] joins the two: it types and checks a flag's value from the schema, describes
//! each setting (doc, default, values) for `--help` and the generated settings table, applies the
//! flags given on top of a configuration file's table, and lists every key of the configuration
//! so that a test can check that each has exactly one flag.
//!
//! ```
//! use alc_core::settings::{Form, Registry, Setting};
//!
//! #[derive(Debug, Default, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
//! #[serde(default, deny_unknown_fields)]
//! struct Cfg {
//!     /// How fast, m/s.
//!     speed_mps: f64,
//! }
//! let reg = Registry::of::<Cfg>(vec![Setting::new("speed_mps", "speed", "MPS", Form::Value)]);
//! let mut table = toml::Table::new();
//! let value = reg.parse(0, "12.5").unwrap();
//! reg.apply(&mut table, &[(0, vec![value])]).unwrap();
//! let cfg: Cfg = toml::Value::Table(table).try_into().unwrap();
//! assert_eq!(cfg.speed_mps, 12.5);
//! assert_eq!(reg.describe(0).default, "0.0");
//! ```

use serde_json::Value as Json;
use std::collections::BTreeSet;
use toml::{Table, Value};

/// How a flag sets its key.
#[derive(Debug, Clone, Copy)]
pub enum Form {
    /// `--flag VALUE`: the key's value, parsed as the configuration file types it (a number, an
    /// integer, a boolean, one of an enum's names, `off` where the setting can be switched off;
    /// `on`/`off` for a component that is a table or `off`).
    Value,
    /// `--flag` (no value): sets the boolean key to this value.
    Switch(bool),
    /// `--flag A,B,…`, `none` or `all`: the key's array, in the order of its items' enum, each
    /// once; `all` is what the function returns.
    List { all: fn() -> Vec<&'static str> },
    /// `--flag NAME=VALUE`, repeatable: one entry of the key's table (a map, or a struct whose
    /// fields it sets by name).
    Entry,
    /// `--flag VARIANT`: the tag of an internally tagged table; choosing another variant
    /// replaces the table with `fill(VARIANT)` (the variant with its defaults).
    Tag { fill: fn(&str) -> Option<Table> },
}

/// One flag of a configuration key.
#[derive(Debug, Clone)]
pub struct Setting {
    /// The key in the configuration file, dotted (`detector.enter_confidence`).
    pub key: String,
    /// The long flag, without `--`.
    pub flag: &'static str,
    /// The value's placeholder in `--help` (`M`, `CONF`).
    pub value_name: &'static str,
    pub form: Form,
    /// The help text where the configuration type's field has no doc of its own (a setting has
    /// one doc: the field's, or this).
    pub doc: Option<&'static str>,
    /// The doc of each value, where the value's type has none in its schema (registry names).
    pub value_doc: Option<fn(&str) -> Option<&'static str>>,
}

impl Setting {
    pub fn new(key: impl Into<String>, flag: &'static str, value_name: &'static str, form: Form) -> Setting {
        Setting { key: key.into(), flag, value_name, form, doc: None, value_doc: None }
    }

    /// The same setting with its help text given here (its field has no doc).
    pub fn doc(mut self, doc: &'static str) -> Setting {
        self.doc = Some(doc);
        self
    }

    /// The same setting with the docs of its values given by `f`.
    pub fn value_doc(mut self, f: fn(&str) -> Option<&'static str>) -> Setting {
        self.value_doc = Some(f);
        self
    }

    /// The same setting under `prefix.` (a group of settings shared by two configurations).
    pub fn under(mut self, prefix: &str) -> Setting {
        if !prefix.is_empty() {
            self.key = format!("{prefix}.{}", self.key);
        }
        self
    }
}

/// What the schema says a key holds.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Number,
    Integer {
        min: Option<i64>,
    },
    Bool,
    Text,
    /// One of these names (with their docs).
    Enum(Vec<(String, String)>),
    /// One of these names, or any other text (which the configuration type then checks).
    EnumOrText(Vec<(String, String)>),
    /// `"off"` or the inner setting.
    OffOr(Box<Shape>),
    /// May be absent (TOML has no null).
    Optional(Box<Shape>),
    Array(Box<Shape>),
    /// A table with named fields: (name, required).
    Struct(Vec<(String, bool)>),
    /// A table of any keys.
    Map(Box<Shape>),
    /// An internally tagged table: the tag's name and the variants (name, doc, fields).
    Tagged {
        tag: String,
        variants: Vec<(String, String, Vec<String>)>,
    },
    /// Anything else (accepted as text).
    Other,
}

/// A setting described for `--help` and the settings table.
#[derive(Debug, Clone, PartialEq)]
pub struct Described {
    /// The help text: the field's doc (or the setting's own), one paragraph per line.
    pub doc: String,
    /// The library default, as the configuration file writes it (`unset` when absent).
    pub default: String,
    /// The names a value may take, with their docs (enums, tags, lists of an enum).
    pub values: Vec<(String, String)>,
    pub shape: Shape,
}

/// Why flags could not be applied.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--{flag}: {why}")]
pub struct SettingsError {
    pub flag: String,
    pub why: String,
}

/// The settings of one configuration type: its flags, schema and defaults.
#[derive(Debug, Clone)]
pub struct Registry {
    pub settings: Vec<Setting>,
    schema: Json,
    defaults: Table,
}

impl Registry {
    /// The registry of `T`'s flags.
    ///
    /// # Panics
    /// When `T`'s default does not serialise to a TOML table (a bug in the type, caught by any
    /// test that builds the registry).
    #[expect(clippy::expect_used, reason = "a configuration type's default must be a table")]
    pub fn of<T: schemars::JsonSchema + serde::Serialize + Default>(settings: Vec<Setting>) -> Registry {
        let schema = serde_json::to_value(schemars::schema_for!(T)).expect("a schema is JSON");
        let defaults = Table::try_from(T::default()).expect("the default configuration is a TOML table");
        Registry { settings, schema, defaults }
    }

    /// The library defaults as a table.
    pub fn defaults(&self) -> &Table {
        &self.defaults
    }

    /// The setting with this flag.
    pub fn by_flag(&self, flag: &str) -> Option<usize> {
        self.settings.iter().position(|s| s.flag == flag)
    }

    /// The schema node of a dotted key (`None`: no such key).
    pub fn node(&self, key: &str) -> Option<Node<'_>> {
        let mut node = Node::new(&self.schema, &self.schema);
        for seg in key.split('.') {
            node = node.child(seg)?;
        }
        Some(node)
    }

    /// What a setting's key holds.
    pub fn shape(&self, i: usize) -> Shape {
        self.node(&self.settings[i].key).map_or(Shape::Other, |n| n.shape())
    }

    /// The doc, default and values of setting `i`.
    pub fn describe(&self, i: usize) -> Described {
        let s = &self.settings[i];
        let node = self.node(&s.key);
        let doc = s.doc.map(str::to_owned).or_else(|| node.as_ref().and_then(Node::doc)).unwrap_or_default();
        let shape = node.as_ref().map_or(Shape::Other, Node::shape);
        let default = match get(&self.defaults, &s.key) {
            Some(v) => display(v, &shape),
            None => self.absent_default(s, node.as_ref(), &shape),
        };
        let values = match (&shape, &s.form) {
            (Shape::Enum(v), _) => v.clone(),
            (Shape::EnumOrText(v), _) => {
                let mut v = v.clone();
                v.push(("FILE.toml".to_owned(), "a file (what the type takes besides its names)".to_owned()));
                v
            }
            (Shape::OffOr(inner), _) => {
                let mut v = match inner.as_ref() {
                    Shape::Enum(v) => v.clone(),
                    Shape::Struct(_) => vec![("on".to_owned(), "on, with the settings below".to_owned())],
                    _ => Vec::new(),
                };
                if !v.is_empty() {
                    v.push(("off".to_owned(), "switched off".to_owned()));
                }
                v
            }
            (Shape::Tagged { variants, .. }, _) => variants.iter().map(|(n, d, _)| (n.clone(), d.clone())).collect(),
            (Shape::Array(item), Form::List { all }) => match item.as_ref() {
                // What a list may hold: `all`'s names.
                Shape::Enum(v) => {
                    let all = all();
                    v.iter().filter(|(n, _)| all.contains(&n.as_str())).cloned().collect()
                }
                _ => Vec::new(),
            },
            _ => Vec::new(),
        };
        let values = match s.value_doc {
            Some(f) => values
                .into_iter()
                .map(|(n, d)| {
                    let d = if d.is_empty() { f(&n).unwrap_or_default().to_owned() } else { d };
                    (n, d)
                })
                .collect(),
            None => values,
        };
        Described { doc, default, values, shape }
    }

    /// The default of a key the default configuration does not hold: its field's serde default
    /// (a table that is absent until it is set), or per variant of the tagged table it is in.
    fn absent_default(&self, s: &Setting, node: Option<&Node<'_>>, shape: &Shape) -> String {
        if let Some(v) = node.and_then(|n| n.default).and_then(|d| Value::try_from(d.clone()).ok()) {
            return display(&v, shape);
        }
        let Some((parent, field)) = s.key.rsplit_once('.') else { return "unset".to_owned() };
        let tag = self.settings.iter().find(|t| t.key == parent && matches!(t.form, Form::Tag { .. }));
        if let (Some(Setting { form: Form::Tag { fill }, .. }), Some(Shape::Tagged { variants, .. })) =
            (tag, self.node(parent).map(|n| n.shape()))
        {
            let per: Vec<String> = variants
                .iter()
                .filter_map(|(name, _, _)| {
                    let v = fill(name)?.get(field).cloned()?;
                    Some(format!("{} ({name})", display(&v, shape)))
                })
                .collect();
            if !per.is_empty() {
                return per.join(", ");
            }
        }
        "unset".to_owned()
    }

    /// Parses one value of setting `i` (for `Entry`, `NAME=VALUE`; for `List`, one item, `all`
    /// or `none`) into what it writes, or says why not.
    pub fn parse(&self, i: usize, raw: &str) -> Result<Value, String> {
        let s = &self.settings[i];
        let shape = self.shape(i);
        match s.form {
            Form::Switch(on) => Ok(Value::Boolean(on)),
            Form::Value => parse_as(&shape, raw),
            Form::Tag { .. } => match &shape {
                Shape::Tagged { variants, .. } => {
                    if variants.iter().any(|(n, _, _)| n == raw) {
                        Ok(Value::String(raw.to_owned()))
                    } else {
                        Err(format!("`{raw}` is not one of {}", names(variants.iter().map(|v| v.0.as_str()))))
                    }
                }
                _ => Err(format!("`{}` is not a tagged table", s.key)),
            },
            Form::List { .. } => match raw {
                "all" | "none" => Ok(Value::String(raw.to_owned())),
                _ => match &shape {
                    Shape::Array(item) => parse_as(item, raw),
                    _ => Err(format!("`{}` is not a list", s.key)),
                },
            },
            Form::Entry => {
                let (name, value) = raw.split_once('=').ok_or_else(|| format!("`{raw}` is not NAME=VALUE"))?;
                let node = self.node(&format!("{}.{name}", s.key));
                let value = match (&shape, node) {
                    (Shape::Map(inner), _) => parse_as(inner, value)?,
                    (Shape::Struct(fields), Some(n)) if fields.iter().any(|(f, _)| f == name) => {
                        parse_as(&n.shape(), value)?
                    }
                    (Shape::Struct(fields), _) => {
                        return Err(format!("`{name}` is not one of {}", names(fields.iter().map(|f| f.0.as_str()))));
                    }
                    _ => return Err(format!("`{}` is not a table", s.key)),
                };
                let mut t = Table::new();
                t.insert(name.to_owned(), value);
                Ok(Value::Table(t))
            }
        }
    }

    /// Applies the flags given (setting index, its parsed values in command-line order) to a
    /// configuration's table, in registry order, and checks that every table a flag created has
    /// its required keys.
    pub fn apply(&self, root: &mut Table, given: &[(usize, Vec<Value>)]) -> Result<(), SettingsError> {
        let mut given: Vec<&(usize, Vec<Value>)> = given.iter().collect();
        given.sort_by_key(|(i, _)| *i);
        let mut created: Vec<(String, usize)> = Vec::new();
        for (i, values) in given {
            let s = &self.settings[*i];
            let err = |why: String| SettingsError { flag: s.flag.to_owned(), why };
            for value in values {
                match s.form {
                    Form::Value | Form::Switch(_) => {
                        let value = match (self.shape(*i), value) {
                            (Shape::OffOr(inner), Value::String(on)) if on == "on" && *inner != Shape::Text => {
                                match get(root, &s.key) {
                                    Some(Value::Table(t)) => Value::Table(t.clone()),
                                    _ => get(&self.defaults, &s.key).cloned().unwrap_or(Value::Table(Table::new())),
                                }
                            }
                            (_, v) => v.clone(),
                        };
                        self.check_variant(root, &s.key).map_err(err)?;
                        self.set(root, &s.key, value, *i, &mut created);
                    }
                    Form::Tag { fill } => {
                        let Shape::Tagged { tag, .. } = self.shape(*i) else {
                            return Err(err(format!("`{}` is not a tagged table", s.key)));
                        };
                        let Value::String(variant) = value else { continue };
                        let tag_of =
                            |t: Option<&Value>| t.and_then(|t| t.get(&tag)).and_then(Value::as_str).map(str::to_owned);
                        let current = match get(root, &s.key) {
                            Some(t) => tag_of(Some(t)),
                            None => tag_of(get(&self.defaults, &s.key)),
                        };
                        if current.as_deref() != Some(variant.as_str()) {
                            let mut t = fill(variant).unwrap_or_default();
                            t.insert(tag.clone(), Value::String(variant.clone()));
                            self.set(root, &s.key, Value::Table(t), *i, &mut created);
                        }
                    }
                    Form::List { all } => {
                        let items = self.list(*i, values, all).map_err(err)?;
                        self.set(root, &s.key, Value::Array(items), *i, &mut created);
                        break;
                    }
                    Form::Entry => {
                        let Value::Table(entry) = value else { continue };
                        for (name, v) in entry {
                            self.set(root, &format!("{}.{name}", s.key), v.clone(), *i, &mut created);
                        }
                    }
                }
            }
        }
        for (path, by) in created {
            let fields = match self.node(&path).map(|n| n.shape()) {
                Some(Shape::Struct(f)) => f,
                Some(Shape::Optional(inner) | Shape::OffOr(inner)) => match *inner {
                    Shape::Struct(f) => f,
                    _ => continue,
                },
                _ => continue,
            };
            for (field, required) in fields {
                let key = format!("{path}.{field}");
                if required && get(root, &key).is_none() {
                    let flag = self
                        .settings
                        .iter()
                        .find(|s| s.key == key)
                        .map_or(String::new(), |s| format!(" (`--{}`)", s.flag));
                    return Err(SettingsError {
                        flag: self.settings[by].flag.to_owned(),
                        why: format!("sets `{}`, which needs `{key}`{flag}", self.settings[by].key),
                    });
                }
            }
        }
        Ok(())
    }

    /// A key inside a tagged table must be a field of the variant the table holds (serde
    /// ignores the fields of another variant).
    fn check_variant(&self, root: &Table, key: &str) -> Result<(), String> {
        let Some((parent, field)) = key.rsplit_once('.') else { return Ok(()) };
        let Some(Shape::Tagged { tag, variants }) = self.node(parent).map(|n| n.shape()) else { return Ok(()) };
        let table = get(root, parent).or_else(|| get(&self.defaults, parent));
        let Some(current) = table.and_then(|t| t.get(&tag)).and_then(Value::as_str) else { return Ok(()) };
        let has = |v: &(String, String, Vec<String>)| v.2.iter().any(|f| f == field);
        if variants.iter().any(|v| v.0 == current && has(v)) {
            return Ok(());
        }
        let owners: Vec<&str> = variants.iter().filter(|v| has(v)).map(|v| v.0.as_str()).collect();
        Err(format!(
            "sets `{key}`, but `{parent}.{tag}` is `{current}`, which has no `{field}` (it belongs to {})",
            names(owners.into_iter())
        ))
    }

    fn list(&self, i: usize, values: &[Value], all: fn() -> Vec<&'static str>) -> Result<Vec<Value>, String> {
        let mut wanted: Vec<String> = Vec::new();
        for v in values {
            match v.as_str() {
                Some("none") => {}
                Some("all") => wanted.extend(all().into_iter().map(str::to_owned)),
                Some(s) => wanted.push(s.to_owned()),
                None => return Err(format!("`{v}` is not a name")),
            }
        }
        // In the order of the items' enum, each once.
        let order: Vec<String> = match self.shape(i) {
            Shape::Array(item) => match *item {
                Shape::Enum(v) => v.into_iter().map(|(n, _)| n).collect(),
                _ => wanted.clone(),
            },
            _ => wanted.clone(),
        };
        let wanted: BTreeSet<String> = wanted.into_iter().collect();
        Ok(order.into_iter().filter(|n| wanted.contains(n)).map(Value::String).collect())
    }

    /// Sets `key` in `root`, creating the tables on the way (a table that was `off` or absent
    /// starts from the default's table at that place, else empty).
    fn set(&self, root: &mut Table, key: &str, value: Value, by: usize, created: &mut Vec<(String, usize)>) {
        let segs: Vec<&str> = key.split('.').collect();
        let mut table = root;
        for (d, seg) in segs.iter().enumerate().take(segs.len() - 1) {
            let path = segs[..=d].join(".");
            if !matches!(table.get(*seg), Some(Value::Table(_))) {
                let start = match get(&self.defaults, &path) {
                    Some(Value::Table(t)) => t.clone(),
                    _ => Table::new(),
                };
                created.push((path, by));
                table.insert((*seg).to_owned(), Value::Table(start));
            }
            let Some(Value::Table(next)) = table.get_mut(*seg) else { return };
            table = next;
        }
        if let Some(last) = segs.last() {
            table.insert((*last).to_owned(), value);
        }
    }

    /// Every key of the configuration a flag could set: leaves, tagged tables (their tag) and
    /// their variants' fields, components that can be `off`, maps (`topics`).
    pub fn keys(&self) -> Vec<String> {
        let mut out = Vec::new();
        Node::new(&self.schema, &self.schema).collect_keys("", &mut out);
        out
    }

    /// Whether `key` is set by a flag: its own, or an `Entry` flag of a table above it.
    pub fn covered(&self, key: &str) -> bool {
        self.settings
            .iter()
            .any(|s| s.key == key || (matches!(s.form, Form::Entry) && key.starts_with(&format!("{}.", s.key))))
    }
}

fn names<'a>(it: impl Iterator<Item = &'a str>) -> String {
    it.map(|n| format!("`{n}`")).collect::<Vec<_>>().join(", ")
}

/// A value as a configuration file writes it, for `--help` and the settings table.
fn display(v: &Value, shape: &Shape) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Array(a) if a.is_empty() => "none".to_owned(),
        Value::Array(a) => a.iter().map(|x| display(x, &Shape::Other)).collect::<Vec<_>>().join(","),
        Value::Table(t) => match shape {
            Shape::Tagged { tag, .. } => t.get(tag).map_or_else(String::new, |x| display(x, &Shape::Other)),
            Shape::Map(_) if t.is_empty() => "none".to_owned(),
            Shape::OffOr(_) => "on".to_owned(),
            _ => v.to_string(),
        },
        other => other.to_string(),
    }
}

/// The value at a dotted key.
pub fn get<'a>(root: &'a Table, key: &str) -> Option<&'a Value> {
    let mut segs = key.split('.');
    let mut v = root.get(segs.next()?)?;
    for seg in segs {
        v = v.as_table()?.get(seg)?;
    }
    Some(v)
}

fn parse_as(shape: &Shape, raw: &str) -> Result<Value, String> {
    match shape {
        Shape::Number => raw
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .map(Value::Float)
            .ok_or_else(|| format!("`{raw}` is not a number")),
        Shape::Integer { min } => match raw.parse::<i64>() {
            Ok(v) if min.is_none_or(|m| v >= m) => Ok(Value::Integer(v)),
            Ok(v) => Err(format!("{v} is below {}", min.unwrap_or_default())),
            Err(_) => Err(format!("`{raw}` is not an integer")),
        },
        Shape::Bool => raw.parse::<bool>().map(Value::Boolean).map_err(|_| format!("`{raw}` is not true or false")),
        Shape::Enum(values) => {
            if values.iter().any(|(n, _)| n == raw) {
                Ok(Value::String(raw.to_owned()))
            } else {
                Err(format!("`{raw}` is not one of {}", names(values.iter().map(|v| v.0.as_str()))))
            }
        }
        Shape::OffOr(inner) => match (raw, inner.as_ref()) {
            ("off", _) => Ok(Value::String("off".to_owned())),
            ("on", Shape::Struct(_)) => Ok(Value::String("on".to_owned())),
            (_, Shape::Struct(_)) => Err(format!("`{raw}` is neither `on` nor `off`")),
            (_, inner) => parse_as(inner, raw).map_err(|why| format!("{why} (or `off`)")),
        },
        Shape::Optional(inner) => parse_as(inner, raw),
        _ => Ok(Value::String(raw.to_owned())),
    }
}

/// A node of a JSON Schema, with `$ref`s resolved against the root (and the doc of the place
/// that refers to it kept).
#[derive(Debug, Clone)]
pub struct Node<'a> {
    root: &'a Json,
    here: &'a Json,
    /// The referring property's own description, which wins over the referred type's.
    doc: Option<&'a str>,
    /// The referring property's default (serde's, for a field of a table that may be absent).
    default: Option<&'a Json>,
}

impl<'a> Node<'a> {
    fn new(root: &'a Json, here: &'a Json) -> Node<'a> {
        let doc = here.get("description").and_then(Json::as_str);
        let default = here.get("default");
        let mut n = Node { root, here, doc, default };
        n.resolve();
        n
    }

    fn resolve(&mut self) {
        for _ in 0..16 {
            let Some(r) = self.here.get("$ref").and_then(Json::as_str) else { return };
            let Some(name) = r.strip_prefix("#/$defs/") else { return };
            let Some(target) = self.root.get("$defs").and_then(|d| d.get(name)) else { return };
            self.here = target;
        }
    }

    fn other(&self, here: &'a Json) -> Node<'a> {
        Node::new(self.root, here)
    }

    /// Whether the place itself (the field) carries a doc, rather than only its type.
    pub fn has_own_doc(&self) -> bool {
        self.doc.is_some()
    }

    /// The doc: the referring property's, else the type's.
    pub fn doc(&self) -> Option<String> {
        let own = || match self.shape() {
            // The wrapper's description says what `off` is, not what the setting is.
            Shape::OffOr(_) | Shape::Optional(_) => None,
            _ => self.here.get("description").and_then(Json::as_str),
        };
        let text = self.doc.or_else(own)?;
        Some(clean_doc(text))
    }

    fn options(&self, kind: &str) -> Vec<Node<'a>> {
        self.here
            .get(kind)
            .and_then(Json::as_array)
            .map_or_else(Vec::new, |a| a.iter().map(|o| self.other(o)).collect())
    }

    /// The one string the node allows (`const`, or an `enum` of one).
    fn const_str(&self) -> Option<&'a str> {
        if let Some(c) = self.here.get("const") {
            return c.as_str();
        }
        match self.here.get("enum").and_then(Json::as_array).map(Vec::as_slice) {
            Some([one]) => one.as_str(),
            _ => None,
        }
    }

    fn types(&self) -> Vec<&'a str> {
        match self.here.get("type") {
            Some(Json::String(t)) => vec![t.as_str()],
            Some(Json::Array(a)) => a.iter().filter_map(Json::as_str).collect(),
            _ => Vec::new(),
        }
    }

    fn properties(&self) -> Option<&'a serde_json::Map<String, Json>> {
        self.here.get("properties").and_then(Json::as_object)
    }

    /// The tag of an internally tagged `oneOf`: a property every option fixes with a `const`.
    fn tag(&self) -> Option<String> {
        let options = self.options("oneOf");
        let first = options.first()?.properties()?;
        first
            .iter()
            .find(|(name, p)| {
                p.get("const").is_some()
                    && options
                        .iter()
                        .all(|o| o.properties().and_then(|ps| ps.get(*name)).and_then(|p| p.get("const")).is_some())
            })
            .map(|(name, _)| name.clone())
    }

    /// What the node holds.
    pub fn shape(&self) -> Shape {
        if let Some(tag) = self.tag() {
            let variants = self
                .options("oneOf")
                .iter()
                .map(|o| {
                    let props = o.properties();
                    let name = props.and_then(|p| p.get(&tag)).and_then(|p| p.get("const")).and_then(Json::as_str);
                    let fields = props.map_or_else(Vec::new, |p| p.keys().filter(|k| **k != tag).cloned().collect());
                    (
                        name.unwrap_or_default().to_owned(),
                        o.here.get("description").and_then(Json::as_str).map(clean_doc).unwrap_or_default(),
                        fields,
                    )
                })
                .collect();
            return Shape::Tagged { tag, variants };
        }
        let consts: Vec<Node<'a>> = self.options("oneOf");
        if !consts.is_empty() && consts.iter().all(|o| o.const_str().is_some()) {
            return Shape::Enum(
                consts
                    .iter()
                    .map(|o| (o.const_str().unwrap_or_default().to_owned(), o.doc().unwrap_or_default()))
                    .collect(),
            );
        }
        if let Some(values) = self.here.get("enum").and_then(Json::as_array) {
            return Shape::Enum(
                values.iter().filter_map(Json::as_str).map(|v| (v.to_owned(), String::new())).collect(),
            );
        }
        let any = self.options("anyOf");
        if any.len() == 2 {
            let off = any.iter().position(|o| o.const_str() == Some(crate::off_or::OFF));
            let null = any.iter().position(|o| o.types() == ["null"]);
            if let Some(k) = off.or(null) {
                let inner = Box::new(any[1 - k].shape());
                return if off.is_some() { Shape::OffOr(inner) } else { Shape::Optional(inner) };
            }
            if let (Shape::Enum(v), Shape::Text) = (any[0].shape(), any[1].shape()) {
                return Shape::EnumOrText(v);
            }
        }
        let types = self.types();
        let nullable = types.contains(&"null");
        let base = match types.iter().find(|t| **t != "null").copied() {
            Some("number") => Shape::Number,
            Some("integer") => {
                Shape::Integer { min: self.here.get("minimum").and_then(Json::as_f64).map(|m| m as i64) }
            }
            Some("boolean") => Shape::Bool,
            Some("string") => Shape::Text,
            Some("array") => {
                Shape::Array(Box::new(self.here.get("items").map_or(Shape::Other, |i| self.other(i).shape())))
            }
            Some("object") => match self.properties() {
                Some(p) => {
                    let required: Vec<&str> = self
                        .here
                        .get("required")
                        .and_then(Json::as_array)
                        .map_or_else(Vec::new, |r| r.iter().filter_map(Json::as_str).collect());
                    Shape::Struct(p.keys().map(|k| (k.clone(), required.contains(&k.as_str()))).collect())
                }
                None => Shape::Map(Box::new(
                    self.here.get("additionalProperties").map_or(Shape::Other, |a| self.other(a).shape()),
                )),
            },
            _ => Shape::Other,
        };
        if nullable { Shape::Optional(Box::new(base)) } else { base }
    }

    /// The node of a field (through `off`/absent wrappers and every variant of a tagged table).
    pub fn child(&self, name: &str) -> Option<Node<'a>> {
        if let Some(p) = self.properties().and_then(|p| p.get(name)) {
            return Some(self.other(p));
        }
        for kind in ["anyOf", "oneOf"] {
            for o in self.options(kind) {
                if let Some(c) = o.child(name) {
                    return Some(c);
                }
            }
        }
        None
    }

    fn collect_keys(&self, prefix: &str, out: &mut Vec<String>) {
        let join = |name: &str| if prefix.is_empty() { name.to_owned() } else { format!("{prefix}.{name}") };
        let Some(props) = self.properties() else { return };
        for (name, p) in props {
            let key = join(name);
            let node = self.other(p);
            match node.shape() {
                Shape::Struct(_) => node.collect_keys(&key, out),
                Shape::Optional(inner) if matches!(*inner, Shape::Struct(_)) => {
                    for o in node.options("anyOf") {
                        o.collect_keys(&key, out);
                    }
                    node.collect_keys(&key, out);
                }
                Shape::OffOr(inner) if matches!(*inner, Shape::Struct(_)) => {
                    out.push(key.clone());
                    for o in node.options("anyOf") {
                        o.collect_keys(&key, out);
                    }
                }
                Shape::Tagged { variants, .. } => {
                    out.push(key.clone());
                    let mut fields: Vec<&String> = variants.iter().flat_map(|v| &v.2).collect();
                    fields.sort();
                    fields.dedup();
                    out.extend(fields.into_iter().map(|f| format!("{key}.{f}")));
                }
                _ => out.push(key),
            }
        }
    }
}

/// A doc comment as help text: rustdoc's hard line breaks joined, links unwrapped.
fn clean_doc(text: &str) -> String {
    let paragraphs: Vec<String> =
        text.split("\n\n").map(|p| p.lines().map(str::trim).collect::<Vec<_>>().join(" ")).collect();
    paragraphs.join("\n").replace("[`", "`").replace("`]", "`")
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::{Deserialize, Serialize};

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
    #[serde(rename_all = "snake_case", tag = "kind", deny_unknown_fields)]
    enum Source {
        /// Only now.
        Current,
        /// A cache.
        Cache { size: usize, reproject: bool },
    }

    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
    #[serde(rename_all = "snake_case")]
    enum Fit {
        /// Least absolute.
        L1,
        /// Least squares.
        Wls,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
    #[serde(default, deny_unknown_fields)]
    struct Speed {
        /// Deceleration, m/s².
        alpha: f64,
        /// Floor, m/s.
        v_min: f64,
    }

    impl Default for Speed {
        fn default() -> Self {
            Speed { alpha: 2.5, v_min: 15.0 }
        }
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
    #[serde(deny_unknown_fields)]
    struct Model {
        /// The file.
        path: String,
        /// Samples.
        #[serde(default)]
        samples: u32,
    }

    #[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
    #[serde(default, deny_unknown_fields)]
    struct Cfg {
        /// Topic per stream.
        topics: std::collections::BTreeMap<String, String>,
        /// Threshold.
        threshold: f64,
        /// Sigma, m, or off.
        #[serde(with = "crate::off_or")]
        #[schemars(with = "crate::off_or::OffOr<f64>")]
        sigma: Option<f64>,
        source: Source,
        /// The fit, or off.
        #[serde(with = "crate::off_or")]
        #[schemars(with = "crate::off_or::OffOr<Fit>")]
        fit: Option<Fit>,
        /// Speed adaptation, or off.
        #[serde(with = "crate::off_or")]
        #[schemars(with = "crate::off_or::OffOr<Speed>")]
        speed: Option<Speed>,
        /// Extras.
        extras: Vec<Fit>,
        #[serde(skip_serializing_if = "Option::is_none")]
        model: Option<Model>,
    }

    impl Default for Cfg {
        fn default() -> Self {
            Cfg {
                topics: Default::default(),
                threshold: 0.9,
                sigma: None,
                source: Source::Cache { size: 7, reproject: true },
                fit: Some(Fit::L1),
                speed: Some(Speed::default()),
                extras: vec![Fit::L1, Fit::Wls],
                model: None,
            }
        }
    }

    fn fill(kind: &str) -> Option<Table> {
        let v = match kind {
            "cache" => Source::Cache { size: 7, reproject: true },
            _ => Source::Current,
        };
        Table::try_from(v).ok()
    }

    fn registry() -> Registry {
        Registry::of::<Cfg>(vec![
            Setting::new("topics", "topic", "STREAM=TOPIC", Form::Entry),
            Setting::new("threshold", "threshold", "X", Form::Value),
            Setting::new("sigma", "sigma", "M|off", Form::Value),
            Setting::new("source", "source", "KIND", Form::Tag { fill }).doc("Where lanes come from."),
            Setting::new("source.size", "cache-size", "K", Form::Value).doc("Frames cached."),
            Setting::new("source.reproject", "no-reproject", "", Form::Switch(false)).doc("Do not re-project."),
            Setting::new("fit", "fit", "FIT", Form::Value),
            Setting::new("speed", "speed", "on|off", Form::Value),
            Setting::new("speed.alpha", "alpha", "A", Form::Value),
            Setting::new("speed.v_min", "v-min", "V", Form::Value),
            Setting::new("extras", "extras", "LIST", Form::List { all: || vec!["l1", "wls"] }),
            Setting::new("model.path", "model", "FILE", Form::Value),
            Setting::new("model.samples", "samples", "T", Form::Value),
        ])
    }

    fn run(reg: &Registry, file: &str, flags: &[(&str, &[&str])]) -> Result<Cfg, String> {
        let mut root: Table = file.parse().map_err(|e| format!("{e}"))?;
        let given: Vec<(usize, Vec<Value>)> = flags
            .iter()
            .map(|(f, vs)| {
                let i = reg.by_flag(f).expect("flag");
                (i, vs.iter().map(|v| reg.parse(i, v).expect("parses")).collect())
            })
            .collect();
        reg.apply(&mut root, &given).map_err(|e| e.to_string())?;
        Value::Table(root).try_into().map_err(|e: toml::de::Error| e.to_string())
    }

    #[test]
    fn every_key_is_listed_and_every_setting_resolves() {
        let reg = registry();
        let keys = reg.keys();
        assert_eq!(
            keys,
            [
                "topics",
                "threshold",
                "sigma",
                "source",
                "source.reproject",
                "source.size",
                "fit",
                "speed",
                "speed.alpha",
                "speed.v_min",
                "extras",
                "model.path",
                "model.samples"
            ]
        );
        assert!(keys.iter().all(|k| reg.covered(k)), "{keys:?}");
        for i in 0..reg.settings.len() {
            assert!(reg.node(&reg.settings[i].key).is_some(), "{}", reg.settings[i].key);
            assert!(!reg.describe(i).doc.is_empty(), "{}", reg.settings[i].key);
        }
    }

    #[test]
    fn described_from_the_type() {
        let reg = registry();
        let d = reg.describe(reg.by_flag("fit").expect("fit"));
        assert_eq!(d.doc, "The fit, or off.");
        assert_eq!(d.default, "l1");
        assert_eq!(d.values.iter().map(|v| v.0.as_str()).collect::<Vec<_>>(), ["l1", "wls", "off"]);
        assert_eq!(d.values[0].1, "Least absolute.");
        assert_eq!(reg.describe(reg.by_flag("sigma").expect("sigma")).default, "off");
        assert_eq!(reg.describe(reg.by_flag("speed").expect("speed")).default, "on");
        assert_eq!(reg.describe(reg.by_flag("source").expect("source")).default, "cache");
        assert_eq!(reg.describe(reg.by_flag("model").expect("model")).default, "unset");
        assert_eq!(reg.describe(reg.by_flag("extras").expect("extras")).default, "l1,wls");
        assert_eq!(reg.describe(reg.by_flag("topic").expect("topic")).default, "none");
    }

    #[test]
    fn flags_override_the_file_only_where_given() {
        let reg = registry();
        let none = run(&reg, "", &[]).expect("valid");
        assert_eq!(none, Cfg::default());
        let file = "threshold = 0.5\nsigma = 0.3\nfit = \"wls\"\nspeed = \"off\"\n";
        let kept = run(&reg, file, &[]).expect("valid");
        assert_eq!((kept.threshold, kept.sigma, kept.fit, kept.speed.clone()), (0.5, Some(0.3), Some(Fit::Wls), None));
        let c = run(&reg, file, &[("threshold", &["0.7"]), ("sigma", &["off"])]).expect("valid");
        assert_eq!((c.threshold, c.sigma, c.fit), (0.7, None, Some(Fit::Wls)));
        // A sub-setting of a component that is off turns it on with its defaults.
        let c = run(&reg, file, &[("v-min", &["18"])]).expect("valid");
        assert_eq!(c.speed, Some(Speed { alpha: 2.5, v_min: 18.0 }));
        let c = run(&reg, file, &[("speed", &["on"])]).expect("valid");
        assert_eq!(c.speed, Some(Speed::default()));
        assert!(reg.parse(reg.by_flag("sigma").expect("sigma"), "high").is_err());
        assert!(reg.parse(reg.by_flag("fit").expect("fit"), "l2").is_err());
        assert!(reg.parse(reg.by_flag("cache-size").expect("k"), "-1").is_err());
    }

    #[test]
    fn tags_switches_lists_and_entries() {
        let reg = registry();
        let c = run(&reg, "", &[("cache-size", &["5"]), ("no-reproject", &[""])]).expect("valid");
        assert_eq!(c.source, Source::Cache { size: 5, reproject: false });
        let c = run(&reg, "", &[("source", &["current"])]).expect("valid");
        assert_eq!(c.source, Source::Current);
        let e = run(&reg, "", &[("source", &["current"]), ("cache-size", &["5"])]).expect_err("no size in current");
        assert!(e.contains("size"), "{e}");
        let c = run(&reg, "[source]\nkind = \"current\"\n", &[("source", &["cache"]), ("cache-size", &["3"])])
            .expect("valid");
        assert_eq!(c.source, Source::Cache { size: 3, reproject: true });
        let c = run(&reg, "", &[("extras", &["wls", "l1", "wls"])]).expect("valid");
        assert_eq!(c.extras, [Fit::L1, Fit::Wls], "enum order, each once");
        assert!(run(&reg, "", &[("extras", &["none"])]).expect("valid").extras.is_empty());
        let c = run(&reg, "[topics]\na = \"/x\"\n", &[("topic", &["b=/y", "a=/z"])]).expect("valid");
        assert_eq!(c.topics.into_iter().collect::<Vec<_>>(), [("a".into(), "/z".into()), ("b".into(), "/y".into())]);
        assert!(reg.parse(reg.by_flag("topic").expect("topic"), "novalue").is_err());
    }

    #[test]
    fn a_table_a_flag_creates_needs_its_required_keys() {
        let reg = registry();
        let e = run(&reg, "", &[("samples", &["4"])]).expect_err("needs the path");
        assert_eq!(e, "--samples: sets `model.samples`, which needs `model.path` (`--model`)");
        let c = run(&reg, "", &[("samples", &["4"]), ("model", &["m.onnx"])]).expect("valid");
        assert_eq!(c.model, Some(Model { path: "m.onnx".into(), samples: 4 }));
        let c = run(&reg, "[model]\npath = \"a\"\n", &[("samples", &["4"])]).expect("valid");
        assert_eq!(c.model, Some(Model { path: "a".into(), samples: 4 }));
    }
}
