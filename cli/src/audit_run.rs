//! What the local audit needs of the process: the signal flags that stop it (SIGINT/SIGTERM:
//! no new log, running workers killed, the summary marked incomplete; a second signal exits at
//! once) and the flags its workers get (`alc_audit::run_local` runs them).

use crate::args::AuditArgs;
use crate::exit::Failure;
use alc_audit::Stop;
use anyhow::anyhow;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// The signal flags: set by SIGINT and SIGTERM; a second one ends the process at once.
#[derive(Debug, Clone)]
pub struct Signals {
    interrupt: Arc<AtomicBool>,
    terminate: Arc<AtomicBool>,
}

impl Signals {
    pub fn install() -> Result<Signals, Failure> {
        use signal_hook::consts::{SIGINT, SIGTERM};
        let s = Signals { interrupt: Arc::new(AtomicBool::new(false)), terminate: Arc::new(AtomicBool::new(false)) };
        let armed = |e: std::io::Error| Failure::from(anyhow!(e).context("installing the signal handlers"));
        // The shutdown is registered first, so it only fires on the second signal.
        signal_hook::flag::register_conditional_shutdown(SIGINT, 130, Arc::clone(&s.interrupt)).map_err(armed)?;
        signal_hook::flag::register(SIGINT, Arc::clone(&s.interrupt)).map_err(armed)?;
        signal_hook::flag::register_conditional_shutdown(SIGTERM, 143, Arc::clone(&s.terminate)).map_err(armed)?;
        signal_hook::flag::register(SIGTERM, Arc::clone(&s.terminate)).map_err(armed)?;
        Ok(s)
    }

    pub fn stop(&self) -> Option<Stop> {
        if self.interrupt.load(Ordering::SeqCst) {
            Some(Stop::Interrupt)
        } else if self.terminate.load(Ordering::SeqCst) {
            Some(Stop::Terminate)
        } else {
            None
        }
    }
}

/// The flags a worker needs besides the configuration file: the outputs asked for and the policy.
pub fn worker_flags(a: &AuditArgs) -> Vec<String> {
    fn name(v: &impl clap::ValueEnum) -> String {
        v.to_possible_value().map(|p| p.get_name().to_owned()).unwrap_or_default()
    }
    let x = &a.analysis.outputs;
    let mut f = Vec::new();
    for (on, flag) in [
        (x.no_plots, "--no-plots"),
        (x.no_parquet, "--no-parquet"),
        (x.no_html, "--no-html"),
        (x.no_annotated_mcap, "--no-annotated-mcap"),
        (a.analysis.run.no_replay_sharing, "--no-replay-sharing"),
    ] {
        if on {
            f.push(flag.to_owned());
        }
    }
    if let Some(list) = &x.plot_format {
        f.push(format!("--plot-format={}", list.iter().map(name).collect::<Vec<_>>().join(",")));
    }
    if let Some(m) = &x.annotated_mcap {
        f.push(format!("--annotated-mcap={}", name(m)));
    }
    for r in &a.fail_on {
        f.push(format!("--fail-on={}", name(r)));
    }
    for r in &a.fail_if {
        f.push(format!("--fail-if={r}"));
    }
    if let Some(p) = a.policy_pipeline {
        f.push(format!("--policy-pipeline={p}"));
    }
    f
}
