//! Finding and loading the ONNX Runtime library (`load-dynamic`): `$ALC_ORT_DYLIB` or
//! `$ORT_DYLIB_PATH`, then next to the binary (`libonnxruntime.so*` in its directory or its
//! `lib/`), then the project's Python venv (`.venv/lib/python*/site-packages/onnxruntime/capi/`,
//! searched upwards from the binary and from the working directory — `bash scripts/setup.sh`
//! installs it there).

use crate::PerceiveError;
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

/// The ONNX Runtime version this build targets (the `api-31` feature of `ort`).
pub const ORT_VERSION: &str = "1.31.1";

fn lib_in(dir: &Path) -> Option<PathBuf> {
    let mut hits: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                n.starts_with("libonnxruntime.so") || n == "libonnxruntime.dylib" || n == "onnxruntime.dll"
            })
        })
        .collect();
    hits.sort();
    // Prefer the fully versioned file name (the real library, not a link to it).
    hits.into_iter().max_by_key(|p| p.as_os_str().len())
}

fn venv_lib(start: &Path) -> Option<PathBuf> {
    for dir in start.ancestors() {
        let lib = dir.join(".venv/lib");
        let Ok(rd) = std::fs::read_dir(&lib) else { continue };
        let mut pythons: Vec<PathBuf> = rd.filter_map(Result::ok).map(|e| e.path()).collect();
        pythons.sort();
        for py in pythons {
            if let Some(found) = lib_in(&py.join("site-packages/onnxruntime/capi")) {
                return Some(found);
            }
        }
    }
    None
}

/// Where the library is, and how it was found; the error says how to install it.
pub fn find_library() -> Result<(PathBuf, &'static str), PerceiveError> {
    for var in ["ALC_ORT_DYLIB", "ORT_DYLIB_PATH"] {
        if let Some(p) = std::env::var_os(var) {
            let p = PathBuf::from(p);
            return if p.is_file() {
                Ok((p, "environment variable"))
            } else {
                Err(PerceiveError::RuntimeNotAFile { var, path: p })
            };
        }
    }
    let exe_dir = std::env::current_exe().ok().and_then(|e| e.parent().map(Path::to_owned));
    if let Some(dir) = &exe_dir {
        for d in [dir.clone(), dir.join("lib")] {
            if let Some(p) = lib_in(&d) {
                return Ok((p, "next to the binary"));
            }
        }
    }
    let starts: Vec<PathBuf> = exe_dir.into_iter().chain(std::env::current_dir().ok()).collect();
    for s in &starts {
        if let Some(p) = venv_lib(s) {
            return Ok((p, "the project's Python venv"));
        }
    }
    Err(PerceiveError::RuntimeNotFound { version: ORT_VERSION })
}

/// The process-wide ONNX Runtime environment, created on first use.
pub fn environment() -> Result<&'static ort::environment::Environment, PerceiveError> {
    static ENV: OnceLock<Result<ort::environment::Environment, Arc<PerceiveError>>> = OnceLock::new();
    let r = ENV.get_or_init(|| {
        let (path, how) = find_library()?;
        let builder =
            ort::init_from(&path).map_err(|source| PerceiveError::RuntimeLoad { path: path.clone(), how, source })?;
        builder
            .with_name("alc-forensics")
            .build()
            .map_err(|source| Arc::new(PerceiveError::RuntimeEnvironment { source }))
    });
    match r {
        Ok(env) => Ok(env),
        Err(e) => Err(PerceiveError::Runtime(Arc::clone(e))),
    }
}

/// The loaded library's path (after [`environment`] succeeded).
pub fn library_path() -> Option<String> {
    find_library().ok().map(|(p, _)| p.display().to_string())
}
