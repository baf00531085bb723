//! The outputs of an analysis, written into one directory:
//!
//! | file | what |
//! |---|---|
//! | `report.json` | the versioned machine report ([`alc_analyze::Report`]; schema `schemas/report.schema.json`) |
//! | `frames.parquet` | one row per frame ([`table`]; columns in `schemas/frames.md`) |
//! | `report.md`, `report.html` | the human report (the HTML is self-contained) |
//! | `plots/*.png` | the plots ([`plots::PLOTS`] names them and their sizes) |
//!
//! of one analysis, nothing else (the audit's batch outputs are `alc_audit`'s, drawn with this
//! crate's plotting toolkit, [`plots::draw`]). Outputs are written atomically ([`staging`]).

pub mod annotated;
pub mod contract;
pub mod doc;
mod document;
mod error;
pub mod plots;
pub mod staging;
pub mod table;

pub use annotated::{AnnotatedMcap, write_annotated};
pub use document::{GLOSSARY, Reproduce, findings, iso_utc, report_doc, verdict_block};
pub use error::ReportError;
pub use staging::Staged;

use alc_analyze::{Analysis, Report, RunOptions};
use std::path::{Path, PathBuf};

/// The image formats of the plots (PNG is always written: the HTML embeds it).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
pub enum PlotFormat {
    Png,
    /// SVG beside each PNG.
    Svg,
}

/// What to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OutputOptions {
    pub plots: bool,
    pub parquet: bool,
    pub markdown: bool,
    pub html: bool,
    /// SVG beside each PNG plot (`--plot-format png,svg`).
    pub svg: bool,
    /// `annotated.mcap` (`None`: not written).
    pub annotated: Option<AnnotatedMcap>,
}

impl Default for OutputOptions {
    fn default() -> Self {
        OutputOptions {
            plots: true,
            parquet: true,
            markdown: true,
            html: true,
            svg: false,
            annotated: Some(AnnotatedMcap::Full),
        }
    }
}

/// The files written, in writing order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Written {
    pub files: Vec<PathBuf>,
}

/// `report.json` as written: pretty JSON with a trailing newline, under its contract
/// ([`contract`]: format name and version, seconds beside nanoseconds, floats without noise).
pub fn report_json(report: &Report) -> Result<String, ReportError> {
    Ok(contract::to_string_pretty(
        contract::REPORT,
        serde_json::to_value(report)?,
        report.input.start_time_ns.map(|t| t.0),
    ))
}

/// The JSON Schema of `report.json`, generated from the Rust types and closed.
pub fn report_schema() -> String {
    contract::schema_of(contract::REPORT)
}

fn write(path: &Path, bytes: &[u8], written: &mut Written) -> Result<(), ReportError> {
    std::fs::write(path, bytes).map_err(|e| ReportError::io(path, e))?;
    written.files.push(path.to_owned());
    Ok(())
}

/// Writes an analysis's outputs into `dir`, atomically ([`staging`]): a process killed at any
/// point leaves the previous folder or the complete new one, never a partial one under `dir`.
/// An existing `dir` is replaced only when it is empty or an output folder itself.
pub fn write_outputs(
    analysis: &Analysis,
    dir: &Path,
    opts: OutputOptions,
    run: &RunOptions,
) -> Result<Written, ReportError> {
    Ok(Written { files: stage_outputs(analysis, dir, opts, run)?.commit()? })
}

/// Writes an analysis's outputs into the staging folder of `dir`, for the caller to add files
/// to and commit ([`Staged::commit`]).
/// The files are the same for any `run.threads`.
pub fn stage_outputs(
    analysis: &Analysis,
    dir: &Path,
    opts: OutputOptions,
    run: &RunOptions,
) -> Result<Staged, ReportError> {
    let mut staged = Staged::begin(dir)?;
    let stage = staged.path().to_owned();
    let mut written = Written::default();
    write(&stage.join("report.json"), report_json(&analysis.report)?.as_bytes(), &mut written)?;
    // The whole configuration, for the report's reproduce command.
    let toml = analysis
        .report
        .config
        .to_toml()
        .map_err(|e| ReportError::io(&stage.join("config.toml"), std::io::Error::other(e)))?;
    write(&stage.join("config.toml"), toml.as_bytes(), &mut written)?;
    // frames.parquet, the plots and annotated.mcap (all but its attachments, which are the
    // report and the plots) are independent: with more than one thread the annotated file is
    // written on this one while the table and the plots are made on the others. The files are
    // the same for any thread count.
    let parquet = || -> Result<Option<PathBuf>, ReportError> {
        if !opts.parquet {
            return Ok(None);
        }
        let path = stage.join("frames.parquet");
        let mut df = table::frames_dataframe(analysis)?;
        table::write_parquet(&mut df, &path, table::frames_metadata(analysis))?;
        Ok(Some(path))
    };
    let threads = run.threads.max(1);
    let render =
        |threads: usize| if opts.plots { plots::render_all_on(analysis, opts.svg, threads) } else { Ok(Vec::new()) };
    let annotated = || opts.annotated.map(|mode| annotated::begin_annotated(analysis, &stage, mode)).transpose();
    let (table, plots, annotated) = if threads > 1 {
        std::thread::scope(|s| {
            let table_and_plots = s.spawn(move || (parquet(), render(threads - 1)));
            let annotated = annotated();
            let (table, plots) = table_and_plots.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
            (table, plots, annotated)
        })
    } else {
        (parquet(), render(1), annotated())
    };
    let annotated = annotated?;
    written.files.extend(table?);
    let plots = plots?;
    if !plots.is_empty() {
        let pdir = stage.join("plots");
        std::fs::create_dir_all(&pdir).map_err(|e| ReportError::io(&pdir, e))?;
        for p in &plots {
            write(&pdir.join(p.spec.file), &p.png, &mut written)?;
            if let Some(svg) = &p.svg {
                write(&pdir.join(p.spec.file.replace(".png", ".svg")), svg.as_bytes(), &mut written)?;
            }
        }
    }
    if opts.markdown || opts.html {
        let doc = report_doc(analysis, &plots, &Reproduce { dir: dir.to_owned(), opts });
        if opts.markdown {
            write(&stage.join("report.md"), doc.markdown().as_bytes(), &mut written)?;
        }
        if opts.html {
            write(&stage.join("report.html"), doc.html().as_bytes(), &mut written)?;
        }
    }
    if let Some(annotated) = annotated {
        let attach: Vec<PathBuf> = written
            .files
            .iter()
            .filter(|f| f.extension().is_some_and(|e| e == "json" || e == "png"))
            .cloned()
            .collect();
        let path = annotated.finish(analysis, &attach)?;
        written.files.push(path);
        written.files.push(stage.join("foxglove-layout.json"));
    }
    for f in written.files {
        staged.record(f);
    }
    Ok(staged)
}
