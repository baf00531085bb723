//! `reports/` holds the example reports of the bundled fixtures, made by
//! `scripts/regen-reports.sh` (an `audit` of fixtures/sim, and the neural example analysed from a
//! generated rendered drive). This test makes them again and fails
//! when any committed file differs, so the examples always show what the tool produces now.

mod common;

use common::{bin, repo_root, scratch};
use std::path::{Path, PathBuf};

fn files(root: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_owned()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).expect("lists").filter_map(Result::ok) {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(root).expect("under root").to_owned());
            }
        }
    }
    out.sort();
    out
}

#[test]
fn example_reports_match_their_generator() {
    let out = scratch("reports").join("reports");
    let mut fixtures: Vec<String> = std::fs::read_dir(repo_root().join("fixtures/sim"))
        .expect("fixtures")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .map(|p| format!("fixtures/sim/{}", p.file_name().expect("name").to_string_lossy()))
        .collect();
    fixtures.sort();
    let o = bin().current_dir(repo_root()).arg("audit").args(&fixtures).args(["-o", out.to_str().expect("utf8"), "--no-html", "--no-parquet", "--quiet"]).output().expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The neural example (arguments as in scripts/regen-reports.sh); its log is generated.
    let generated = repo_root().join("fixtures/generated");
    std::fs::create_dir_all(&generated).expect("fixtures/generated");
    let log = "fixtures/generated/neural-drp-left.mcap";
    let o = bin()
        .current_dir(repo_root())
        .args(["simulate", "--perception", "neural", "--model", "fixtures/model/lane_mlp.onnx", "--attack", "drp", "--patch-start-m", "150", "--duration-s", "12", "-o", log])
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let neural_out = out.join("neural-drp-left");
    let o = bin()
        .current_dir(repo_root())
        .args(["analyze", log, "--model", "fixtures/model/lane_mlp.onnx", "--enter-sigma-m", "0.16", "--no-html", "--no-parquet", "--quiet", "-o", neural_out.to_str().expect("utf8")])
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let committed = repo_root().join("reports");
    let want = files(&out);
    assert_eq!(files(&committed), want, "the set of files in reports/ differs; run scripts/regen-reports.sh");
    assert!(want.iter().filter(|f| f.extension().is_some_and(|x| x == "png")).count() >= 7 * 6);
    for f in &want {
        let a = std::fs::read(committed.join(f)).expect("reads");
        let b = std::fs::read(out.join(f)).expect("reads");
        assert!(a == b, "reports/{} is out of date; run scripts/regen-reports.sh", f.display());
    }
}
