//! `reports/` holds the example reports of the bundled fixtures, made by
//! `scripts/regen-reports.sh` (an `audit` of fixtures/sim, and the neural examples of
//! fixtures/neural-examples.json analysed from generated rendered drives). This test makes them again and fails
//! when any committed file differs, so the examples always show what the tool produces now.

use crate::common::{bin, files_under as files, repo_root, scratch};

#[test]
fn example_reports_match_their_generator() {
    // Run where `reports/…` is a relative path, as the script does (the reports name their
    // output directory in their reproduce command): a scratch root with `fixtures` linked in.
    let root = scratch("reports");
    std::os::unix::fs::symlink(repo_root().join("fixtures"), root.join("fixtures")).expect("links fixtures");
    // ONNX Runtime is found in ./.venv (scripts/setup.sh), for the neural examples.
    std::os::unix::fs::symlink(repo_root().join(".venv"), root.join(".venv")).expect("links .venv");
    let out = root.join("reports");
    let mut fixtures: Vec<String> = std::fs::read_dir(repo_root().join("fixtures/sim"))
        .expect("fixtures")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .map(|p| format!("fixtures/sim/{}", p.file_name().expect("name").to_string_lossy()))
        .collect();
    fixtures.sort();
    let o = bin()
        .current_dir(&root)
        .arg("audit")
        .args(&fixtures)
        .args(["-o", "reports", "--no-html", "--no-parquet", "--no-annotated-mcap", "--quiet"])
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The audit's bookkeeping is not part of the examples (as the script removes it).
    for f in files(&out) {
        let name = f.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        if [alc_audit::CASE_FILE, alc_audit::PLAN_FILE, ".audit-config.toml"].contains(&name.as_str()) {
            std::fs::remove_file(out.join(&f)).expect("removes");
        }
    }
    let _ = std::fs::remove_file(out.join(".audit-config.toml"));
    // The complete example a reader opens without building: HTML, Parquet, plots.
    let o = bin()
        .current_dir(&root)
        .args([
            "analyze",
            "fixtures/sim/straight-drp-left.mcap",
            "-o",
            "reports/example",
            "--no-annotated-mcap",
            "--quiet",
        ])
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The neural examples (fixtures/neural-examples.json, as scripts/regen-reports.sh runs
    // them); their logs are generated.
    let generated = repo_root().join("fixtures/generated");
    std::fs::create_dir_all(&generated).expect("fixtures/generated");
    let spec: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(repo_root().join("fixtures/neural-examples.json")).expect("the examples"),
    )
    .expect("JSON");
    let args = |v: &serde_json::Value| -> Vec<String> {
        v.as_array().expect("a list").iter().map(|a| a.as_str().expect("a string").to_owned()).collect()
    };
    let examples = spec["examples"].as_array().expect("examples");
    assert!(examples.len() >= 2);
    for e in examples {
        let name = e["name"].as_str().expect("a name");
        let log = format!("fixtures/generated/{name}.mcap");
        let o = bin()
            .current_dir(&root)
            .arg("simulate")
            .args(args(&e["simulate"]))
            .args(["-o", &log])
            .output()
            .expect("runs");
        assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
        let o = bin()
            .current_dir(&root)
            .args(["analyze", &log])
            .args(args(&e["analyze"]))
            .args(["-o", &format!("reports/{name}"), "--no-html", "--no-parquet", "--no-annotated-mcap", "--quiet"])
            .output()
            .expect("runs");
        assert!(o.status.success(), "{name}: {}", String::from_utf8_lossy(&o.stderr));
    }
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
