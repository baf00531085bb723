//! Every setting's flag, in one place. A setting's name, type, default and doc live in the
//! library's configuration type (`AnalyzeConfig`, `SimulateSettings`); a line here adds only the
//! flag that sets its key ([`alc_core::settings`]). `--help`, `--print-config`, the settings table
//! (docs/settings.md) and the configuration a report records all come from the two.
//!
//! Adding a setting: the field (with its doc) in the configuration type, one line here; the
//! tests fail until both exist.

use alc_core::settings::{Form, Registry, Setting};
use alc_plan::FrameSourceMode;
use clap::builder::{PossibleValue, TypedValueParser};
use std::sync::OnceLock;

fn v(key: &str, flag: &'static str, value_name: &'static str) -> Setting {
    Setting::new(key, flag, value_name, Form::Value)
}

fn table_of(v: impl serde::Serialize) -> Option<toml::Table> {
    toml::Table::try_from(v).ok()
}

/// A frame source kind with its defaults.
fn source_kind(kind: &str) -> Option<toml::Table> {
    FrameSourceMode::KINDS
        .into_iter()
        .map(table_of)
        .find(|t| t.as_ref().and_then(|t| t.get("kind")).and_then(toml::Value::as_str) == Some(kind))
        .flatten()
}

/// An MPC mode with its defaults.
fn mpc_mode(mode: &str) -> Option<toml::Table> {
    [alc_control::MpcMode::Rti, alc_control::MpcMode::CONVERGE]
        .into_iter()
        .map(table_of)
        .find(|t| t.as_ref().and_then(|t| t.get("mode")).and_then(toml::Value::as_str) == Some(mode))
        .flatten()
}

fn pipeline_doc(name: &str) -> Option<&'static str> {
    alc_engine::Pipeline::from_name(name).map(|p| p.def().what)
}

fn variant_names() -> Vec<&'static str> {
    alc_engine::Pipeline::variants().map(alc_engine::Pipeline::name).collect()
}

/// The paper's method and its variants' settings (`analyze`, `audit`, and `simulate`'s
/// mitigating stacks).
fn mitigation() -> Vec<Setting> {
    vec![
        v("conf_threshold", "conf-threshold", "CONF"),
        v("sigma_trigger_m", "sigma-trigger-m", "M|off"),
        Setting::new("source", "frame-source", "KIND", Form::Tag { fill: source_kind }),
        v("source.size", "cache-size", "K").doc("The state cache's size k, frames (`frame-source = cache`)."),
        Setting::new("source.reproject", "no-reproject", "", Form::Switch(false)).doc(
            "Use cached frames as they were, without re-projecting them for the ego motion (`frame-source = cache`).",
        ),
        v("source.max_hold_s", "max-hold-s", "S")
            .doc("The longest a held frame is used, s (`frame-source = hold_blend` or `hold_best`)."),
        v("source.weight", "hold-weight", "W")
            .doc("The weight on the held frame's lanes, 0..1 (`frame-source = hold_blend` or `hold_best`)."),
        v("source.lookback_s", "lookback-s", "S")
            .doc("How far back the best frame is looked for, s (`frame-source = hold_best`)."),
        v("bounds", "bound-fit", "FIT"),
        v("desired_path", "desired-path", "MODE"),
        v("speed_adaptation", "speed-adaptation", "on|off"),
        v("speed_adaptation.alpha_max_mps2", "alpha-max", "MPS2"),
        v("speed_adaptation.v_min_mps", "v-min", "MPS"),
    ]
}

/// Monte Carlo dropout (`analyze --model`, `simulate --perception neural`).
fn mc_dropout() -> Vec<Setting> {
    vec![
        v("samples", "mc-samples", "T"),
        v("rate", "dropout-rate", "P"),
        v("seed", "mc-seed", "N").doc("Seed of the dropout masks."),
    ]
}

/// The closed loop's vehicle model and MPC (the replays of `analyze`, the drive of `simulate`).
fn closed_loop() -> Vec<Setting> {
    vec![
        v("plant", "plant", "PLANT"),
        Setting::new("mpc_mode", "mpc", "MODE", Form::Tag { fill: mpc_mode }),
        v("mpc_mode.max_iter", "mpc-max-iter", "N")
            .doc("The most Gauss-Newton iterations per step (`mpc = converge`)."),
        v("mpc_mode.tol", "mpc-tol", "RADPS")
            .doc("Converged when the largest control change is below this, rad/s (`mpc = converge`)."),
    ]
}

/// Every `analyze`/`audit` setting, keys of `AnalyzeConfig`.
fn analysis_settings() -> Vec<Setting> {
    let mut s = vec![
        Setting::new("topics", "topic", "STREAM=TOPIC", Form::Entry),
        v("log_profile", "profile", "PROFILE"),
        v("detector.enter_confidence", "enter-confidence", "CONF"),
        v("detector.exit_confidence", "exit-confidence", "CONF"),
        v("detector.enter_sigma_m", "enter-sigma-m", "M"),
        v("detector.min_duration_s", "min-window-s", "S"),
        v("detector.merge_gap_s", "merge-gap-s", "S"),
        v("detector.intent_sigma_factor", "intent-sigma-factor", "K"),
    ];
    s.extend(mitigation().into_iter().map(|x| x.under("mitigation")));
    s.push(Setting::new("variants", "variants", "LIST", Form::List { all: variant_names }).value_doc(pipeline_doc));
    s.extend(closed_loop().into_iter().map(|x| x.under("replay")));
    s.extend([
        v("replay.mapping", "frame-mapping", "MAPPING"),
        v("replay.history_s", "history-s", "S"),
        v("lane_width_m", "lane-width-m", "M"),
        v("departure_threshold_m", "departure-threshold-m", "M"),
        v("profile_bin_m", "profile-bin-m", "M"),
        v("neural.model", "model", "MODEL.onnx"),
    ]);
    s.extend(mc_dropout().into_iter().map(|x| x.under("neural.mc")));
    s.extend([
        v("neural.reperception", "reperception", "HOW"),
        v("neural.mismatch_threshold_m", "mismatch-threshold-m", "M"),
        v("neural.camera_height_m", "camera-height-m", "M"),
        Setting::new("limits", "limit", "NAME=VALUE", Form::Entry),
    ]);
    s
}

/// The settings of `analyze` and `audit`.
pub fn analysis() -> &'static Registry {
    static R: OnceLock<Registry> = OnceLock::new();
    R.get_or_init(|| Registry::of::<alc_analyze::AnalyzeConfig>(analysis_settings()))
}

/// Every `simulate` setting, keys of `SimulateSettings`.
fn simulation_settings() -> Vec<Setting> {
    let mut s = vec![
        v("road", "road", "ROAD"),
        v("curvature_per_m", "curvature-per-m", "PER_M"),
        v("speed_mps", "speed-mps", "MPS"),
        v("duration_s", "duration-s", "S"),
        v("lane_width_m", "lane-width-m", "M"),
        v("start_offset_m", "start-offset-m", "M"),
        v("attack", "attack", "ATTACK"),
        v("attack_side", "attack-side", "SIDE"),
        v("patch_start_m", "patch-start-m", "M"),
        v("patch_length_m", "patch-length-m", "M"),
        v("attack_strength", "attack-strength", "K"),
        v("patch_texture", "patch-texture", "PNG"),
        v("seed", "seed", "N"),
        v("grid_step_m", "grid-step-m", "M"),
        v("stack", "stack", "PIPELINE").value_doc(pipeline_doc),
    ];
    s.extend(closed_loop());
    s.extend(mitigation().into_iter().map(|x| x.under("mitigation")));
    s.extend([
        v("encoding", "encoding", "ENCODING"),
        Setting::new("camera", "camera", "", Form::Switch(true)),
        v("perception", "perception", "PERCEPTION"),
        v("model", "model", "MODEL.onnx"),
    ]);
    s.extend(mc_dropout().into_iter().map(|x| x.under("mc")));
    s.extend([
        v("lane_changes", "lane-changes", "AT:SIDE,…"),
        v("overrides", "overrides", "AT:S:DEG,…"),
        v("engaged_from_s", "engaged-from-s", "S"),
    ]);
    s
}

/// The settings of `simulate`.
pub fn simulation() -> &'static Registry {
    static R: OnceLock<Registry> = OnceLock::new();
    R.get_or_init(|| Registry::of::<alc_sim::SimulateSettings>(simulation_settings()))
}

/// The keys of an analysis configuration `inspect` uses: which topics and layouts are read, and
/// the limits of the read.
pub const INSPECT_KEYS: [&str; 3] = ["topics", "log_profile", "limits"];

/// How a setting is one clap argument: its flag, help (the doc and the default), value parser.
fn arg(reg: &'static Registry, i: usize, heading: &str) -> clap::Arg {
    let s = &reg.settings[i];
    let d = reg.describe(i);
    let mut help = d.doc.clone();
    help.push_str(&format!(" [default: {}]", d.default));
    let numeric = matches!(
        d.shape,
        alc_core::settings::Shape::Number
            | alc_core::settings::Shape::Integer { .. }
            | alc_core::settings::Shape::Optional(_)
            | alc_core::settings::Shape::OffOr(_)
    );
    let a = clap::Arg::new(s.flag).long(s.flag).help(help).help_heading(heading.to_owned());
    match s.form {
        Form::Switch(_) => a.action(clap::ArgAction::SetTrue),
        Form::Value | Form::Tag { .. } => a
            .value_name(s.value_name)
            .action(clap::ArgAction::Set)
            .allow_negative_numbers(numeric)
            .value_parser(SettingParser { reg, i }),
        Form::List { .. } => a
            .value_name(s.value_name)
            .action(clap::ArgAction::Append)
            .value_delimiter(',')
            .value_parser(SettingParser { reg, i }),
        Form::Entry => {
            a.value_name(s.value_name).action(clap::ArgAction::Append).value_parser(SettingParser { reg, i })
        }
    }
}

/// The help section a setting is listed under: its table in the configuration file.
fn heading(key: &str) -> String {
    match key.split_once('.') {
        Some((table, _)) if table != "limits" && table != "topics" => format!("Settings: [{table}]"),
        _ => "Settings".to_owned(),
    }
}

/// Parses a setting's value as its key's type.
#[derive(Clone)]
struct SettingParser {
    reg: &'static Registry,
    i: usize,
}

impl TypedValueParser for SettingParser {
    type Value = toml::Value;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<toml::Value, clap::Error> {
        let raw = value.to_str().ok_or_else(|| clap::Error::new(clap::error::ErrorKind::InvalidUtf8).with_cmd(cmd))?;
        self.reg.parse(self.i, raw).map_err(|why| {
            let flag = arg.and_then(clap::Arg::get_long).unwrap_or_default();
            clap::Error::raw(clap::error::ErrorKind::InvalidValue, format!("invalid value for --{flag}: {why}\n"))
                .with_cmd(cmd)
        })
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = PossibleValue> + '_>> {
        let d = self.reg.describe(self.i);
        if d.values.is_empty() {
            return None;
        }
        let list = matches!(self.reg.settings[self.i].form, Form::List { .. });
        let extra = if list { vec![("all", "every one"), ("none", "none of them")] } else { Vec::new() };
        let values: Vec<PossibleValue> = extra
            .into_iter()
            .map(|(n, h)| PossibleValue::new(n).help(h))
            .chain(d.values.into_iter().map(|(n, h)| PossibleValue::new(n).help(h)))
            .collect();
        Some(Box::new(values.into_iter()))
    }
}

/// The flags of `reg`'s settings whose key starts with one of `only` (all when empty), as
/// clap arguments.
pub fn args(reg: &'static Registry, only: &[&str]) -> Vec<clap::Arg> {
    (0..reg.settings.len())
        .filter(|&i| wanted(&reg.settings[i].key, only))
        .map(|i| arg(reg, i, &heading(&reg.settings[i].key)))
        .collect()
}

fn wanted(key: &str, only: &[&str]) -> bool {
    only.is_empty() || only.iter().any(|k| key == *k || key.starts_with(&format!("{k}.")))
}

/// The settings given on a command line: (setting, its values in command-line order).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Given(pub Vec<(usize, Vec<toml::Value>)>);

impl Given {
    /// The flags of `reg` present in `m`.
    pub fn from_matches(reg: &Registry, only: &[&str], m: &clap::ArgMatches) -> Given {
        let mut out = Vec::new();
        for (i, s) in reg.settings.iter().enumerate() {
            if !wanted(&s.key, only) {
                continue;
            }
            match s.form {
                Form::Switch(on) => {
                    if m.get_flag(s.flag) {
                        out.push((i, vec![toml::Value::Boolean(on)]));
                    }
                }
                _ => {
                    if let Some(vals) = m.get_many::<toml::Value>(s.flag) {
                        out.push((i, vals.cloned().collect()));
                    }
                }
            }
        }
        Given(out)
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The flags given, as `--flag` names (for messages).
    pub fn flags(&self, reg: &Registry) -> Vec<String> {
        self.0.iter().map(|(i, _)| format!("--{}", reg.settings[*i].flag)).collect()
    }
}

/// A clap argument group of a registry's settings (those under `$only`, all when empty), which
/// the commands flatten.
macro_rules! settings_group {
    ($(#[$doc:meta])* $name:ident, $reg:expr, $only:expr) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Default, PartialEq)]
        pub struct $name(pub Given);

        impl clap::FromArgMatches for $name {
            fn from_arg_matches(m: &clap::ArgMatches) -> Result<Self, clap::Error> {
                Ok($name(Given::from_matches($reg, $only, m)))
            }

            fn update_from_arg_matches(&mut self, m: &clap::ArgMatches) -> Result<(), clap::Error> {
                *self = Self::from_arg_matches(m)?;
                Ok(())
            }
        }

        impl clap::Args for $name {
            fn augment_args(cmd: clap::Command) -> clap::Command {
                cmd.args(args($reg, $only))
            }

            fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
                Self::augment_args(cmd)
            }
        }
    };
}

settings_group!(
    /// `analyze`'s and `audit`'s settings (flattened into both).
    AnalysisSettings,
    analysis(),
    &[]
);
settings_group!(
    /// `inspect`'s settings (the topics, layouts and limits of an analysis configuration).
    InspectSettings,
    analysis(),
    &INSPECT_KEYS
);
settings_group!(
    /// `simulate`'s settings.
    SimulationSettings,
    simulation(),
    &[]
);

/// A configuration: a file's (`--config`), parsed and checked as `T`, then the flags given on
/// top of it. `parse` reads a file's text into `T` (its errors carry the file's line and
/// column); the result is `T` as the merged table deserialises.
pub fn configure<T: serde::de::DeserializeOwned>(
    reg: &Registry,
    file: Option<&std::path::Path>,
    given: &Given,
    parse: impl Fn(&str) -> Result<T, toml::de::Error>,
) -> anyhow::Result<T> {
    use anyhow::Context;
    let mut root = toml::Table::new();
    if let Some(path) = file {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading the configuration `{}`", path.display()))?;
        parse(&text).with_context(|| format!("configuration `{}`", path.display()))?;
        root = text.parse().with_context(|| format!("configuration `{}`", path.display()))?;
    }
    reg.apply(&mut root, &given.0)?;
    toml::Value::Table(root).try_into().map_err(|e: toml::de::Error| {
        let from = if given.is_empty() { String::new() } else { format!(" with {}", given.flags(reg).join(" ")) };
        let file = file.map_or_else(String::new, |p| format!(" `{}`", p.display()));
        anyhow::anyhow!("the configuration{file}{from} does not read: {}", e.message().trim())
    })
}

#[cfg(test)]
/// The settings table of one registry, as Markdown (docs/settings.md).
pub fn table_markdown(reg: &Registry) -> String {
    let mut out = String::from("| flag | key | default | what |\n|---|---|---|---|\n");
    for i in 0..reg.settings.len() {
        let s = &reg.settings[i];
        let d = reg.describe(i);
        let flag = match s.form {
            Form::Switch(_) => format!("`--{}`", s.flag),
            _ => format!("`--{} {}`", s.flag, s.value_name.replace('|', "\\|")),
        };
        let mut what = d.doc.replace('\n', " ").replace('|', "\\|");
        if !d.values.is_empty() {
            let names: Vec<String> = d.values.iter().map(|(n, _)| format!("`{n}`")).collect();
            what.push_str(&format!(" Values: {}.", names.join(", ")));
        }
        let key = match s.form {
            Form::Entry => format!("`{}.NAME`", s.key),
            _ => format!("`{}`", s.key),
        };
        out.push_str(&format!("| {flag} | {key} | `{}` | {what} |\n", d.default.replace('|', "\\|")));
    }
    out
}

#[cfg(test)]
/// docs/settings.md: every setting of `analyze`/`audit` and of `simulate` (flag, key, default,
/// doc), then each command's options that are not settings.
pub fn settings_doc() -> String {
    let mut out = String::from(
        "# Settings\n\nGenerated by `cargo test -p alc-forensics settings_doc` from the configuration types \
         (each field's name, type, default and doc) and `cli/src/settings.rs` (its flag); \
         `ALC_UPDATE_DOCS=1` rewrites it. Every setting is a key of the configuration file \
         (`--config FILE.toml`, `--print-config`, `alc-forensics config`) and has exactly one flag, \
         which overrides the file; a flag declares no default of its own.\n\n\
         ## `analyze` and `audit`\n\nKeys of the analysis configuration (`AnalyzeConfig`, recorded in \
         `report.json` and `config.toml`). `inspect` takes the `topics`, `log_profile` and `limits` ones.\n\n",
    );
    out.push_str(&table_markdown(analysis()));
    out.push_str(
        "\n## `simulate`\n\nKeys of `simulate`'s settings (`SimulateSettings`; `alc-forensics config --simulate`).\n\n",
    );
    out.push_str(&table_markdown(simulation()));
    out.push_str(
        "\n## Command options\n\nWhat each command writes and how it runs: flags only, not in a configuration file.\n",
    );
    let cmd = crate::args::command();
    for sub in cmd.get_subcommands().filter(|s| s.get_name() != "help") {
        let options: Vec<String> = command_options(sub)
            .into_iter()
            .map(|a| {
                let flag = a.get_long().map_or_else(|| a.get_id().to_string().to_uppercase(), |l| format!("--{l}"));
                let help =
                    a.get_help().map(|h| h.to_string().replace('\n', " ").replace('|', "\\|")).unwrap_or_default();
                format!("| `{flag}` | {help} |\n")
            })
            .collect();
        if options.is_empty() {
            continue;
        }
        out.push_str(&format!("\n### `{}`\n\n| option | what |\n|---|---|\n", sub.get_name()));
        out.extend(options);
    }
    out
}

#[cfg(test)]
/// A command's arguments that are not settings (and not `--help`/`--version`), visible ones.
pub fn command_options(sub: &clap::Command) -> Vec<&clap::Arg> {
    let settings: Vec<&str> = analysis().settings.iter().chain(simulation().settings.iter()).map(|s| s.flag).collect();
    sub.get_arguments()
        .filter(|a| !a.is_hide_set() && !matches!(a.get_id().as_str(), "help" | "version"))
        .filter(|a| a.get_long().is_none_or(|l| !settings.contains(&l)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_doc() {
        let text = super::settings_doc();
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/settings.md");
        if std::env::var_os("ALC_UPDATE_DOCS").is_some() {
            std::fs::write(&path, &text).expect("writes docs/settings.md");
        }
        let committed = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(
            committed == text,
            "docs/settings.md is out of date; regenerate with ALC_UPDATE_DOCS=1 cargo test -p alc-forensics settings_doc"
        );
    }

    #[test]
    fn the_settings_table_is_clap_and_the_configuration_keys() {
        // Every setting a flag of its commands, every key of both configurations a setting.
        let cmd = crate::args::command();
        for (reg, commands) in [(analysis(), &["analyze", "audit"][..]), (simulation(), &["simulate"])] {
            for name in commands {
                let sub = cmd.find_subcommand(name).expect("a command");
                let longs: Vec<&str> = sub.get_arguments().filter_map(clap::Arg::get_long).collect();
                for s in &reg.settings {
                    assert!(longs.contains(&s.flag), "`{name}` has no --{}", s.flag);
                }
            }
            let missing: Vec<String> = reg.keys().into_iter().filter(|k| !reg.covered(k)).collect();
            assert!(missing.is_empty(), "keys without a flag: {missing:?}");
        }
        let inspect = cmd.find_subcommand("inspect").expect("inspect");
        let longs: Vec<&str> = inspect.get_arguments().filter_map(clap::Arg::get_long).collect();
        for s in analysis().settings.iter().filter(|s| wanted(&s.key, &INSPECT_KEYS)) {
            assert!(longs.contains(&s.flag), "inspect has no --{}", s.flag);
        }
        assert!(!longs.contains(&"enter-confidence"), "inspect takes only what a read uses");
    }

    #[test]
    fn every_analysis_key_has_one_flag_and_every_flag_one_key() {
        for reg in [analysis(), simulation()] {
            let keys = reg.keys();
            let missing: Vec<&String> = keys.iter().filter(|k| !reg.covered(k)).collect();
            assert!(missing.is_empty(), "configuration keys without a flag: {missing:?}");
            for s in &reg.settings {
                assert!(
                    reg.node(&s.key).is_some(),
                    "`--{}` sets `{}`, which the configuration does not have",
                    s.flag,
                    s.key
                );
            }
            let mut flags: Vec<&str> = reg.settings.iter().map(|s| s.flag).collect();
            flags.sort_unstable();
            let n = flags.len();
            flags.dedup();
            assert_eq!(flags.len(), n, "a flag is declared twice");
        }
    }

    #[test]
    fn every_setting_has_exactly_one_doc() {
        for reg in [analysis(), simulation()] {
            for (i, s) in reg.settings.iter().enumerate() {
                assert!(
                    !(s.doc.is_some() && reg.node(&s.key).is_some_and(|n| n.has_own_doc())),
                    "`{}` has a doc in its field and in the settings table",
                    s.key
                );
                assert!(!reg.describe(i).doc.trim().is_empty(), "`--{}` has no doc", s.flag);
            }
        }
    }
}
