//! `report.html` in a real browser: headless Chromium (Debian's `chromium`, installed by
//! scripts/setup.sh) renders it at 1280 px; nothing may overflow the page and every image must
//! load. The checker is shown to catch an overflowing page.

use crate::common::{bin, python, repo_root, scratch};
use serde_json::Value;
use std::path::Path;

fn check(page: &Path) -> Value {
    let o = std::process::Command::new(python())
        .arg(repo_root().join("tests/interop/html_check.py"))
        .arg(page)
        .arg("1280")
        .output()
        .expect("python runs");
    assert!(o.status.success(), "the browser check failed to run:\n{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("JSON")
}

/// Whether the page's own Content-Security-Policy blocks a script injected into it.
fn scripts_blocked(page: &Path) -> bool {
    let o = std::process::Command::new(python())
        .arg(repo_root().join("tests/interop/html_check.py"))
        .arg(page)
        .args(["1280", "--as-is"])
        .output()
        .expect("python runs");
    assert!(o.status.success(), "the browser check failed to run:\n{}", String::from_utf8_lossy(&o.stderr));
    let r: Value = serde_json::from_slice(&o.stdout).expect("JSON");
    r["scripts_blocked"].as_bool() == Some(true)
}

fn assert_fits(r: &Value, images: usize, what: &str) {
    assert_eq!(r["viewport"], 1280, "{what}: {r}");
    assert!(r["scroll_width"].as_i64().is_some_and(|w| w <= 1280), "{what}: the page scrolls sideways: {r}");
    assert_eq!(r["overflowing"].as_array().map(Vec::len), Some(0), "{what}: {r}");
    let imgs = r["images"].as_array().expect("images");
    assert_eq!(imgs.len(), images, "{what}: {r}");
    for i in imgs {
        assert!(
            i["ok"].as_bool().unwrap_or(false) && i["natural_width"].as_i64().is_some_and(|w| w > 0),
            "{what}: an image did not load: {i}"
        );
        assert!(i["shown_width"].as_i64().is_some_and(|w| w <= 1280), "{what}: {i}");
    }
}

#[test]
fn the_html_report_fits_1280_px_and_every_image_loads() {
    let out = scratch("browser").join("attacked");
    let o = bin()
        .current_dir(repo_root())
        .args([
            "analyze",
            "fixtures/sim/straight-drp-left.mcap",
            "--quiet",
            "--no-parquet",
            "--no-annotated-mcap",
            "-o",
        ])
        .arg(&out)
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let plots = std::fs::read_dir(out.join("plots"))
        .expect("plots")
        .filter(|e| e.as_ref().is_ok_and(|e| e.path().extension().is_some_and(|x| x == "png")))
        .count();
    assert!(plots >= 6);
    assert_fits(&check(&out.join("report.html")), plots, "a fresh report");
    // The page's Content-Security-Policy: a script injected into it does not run.
    assert!(scripts_blocked(&out.join("report.html")), "a script ran in report.html");
    // The plots as SVG (`--plot-format png,svg`), decoded by the browser at their sizes.
    let svg_out = scratch("browser-svg").join("svg");
    let o = bin()
        .current_dir(repo_root())
        .args([
            "analyze",
            "fixtures/sim/straight-drp-left.mcap",
            "--quiet",
            "--no-parquet",
            "--no-html",
            "--no-annotated-mcap",
            "--plot-format",
            "png,svg",
            "-o",
        ])
        .arg(&svg_out)
        .output()
        .expect("runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut imgs = String::new();
    let mut want = Vec::new();
    for e in std::fs::read_dir(svg_out.join("plots")).expect("plots") {
        let p = e.expect("entry").path();
        if p.extension().is_some_and(|x| x == "svg") {
            let png = png::Decoder::new(std::io::BufReader::new(
                std::fs::File::open(p.with_extension("png")).expect("its PNG"),
            ))
            .read_info()
            .expect("PNG")
            .info()
            .width;
            imgs.push_str(&format!(
                "<img alt=\"{}\" src=\"plots/{}\" style=\"max-width:100%\">",
                p.display(),
                p.file_name().expect("name").to_string_lossy()
            ));
            want.push(png as i64);
        }
    }
    assert_eq!(want.len(), plots, "one SVG per PNG");
    let page = svg_out.join("svgs.html");
    std::fs::write(&page, format!("<!DOCTYPE html><html><body>{imgs}</body></html>")).expect("writes");
    let r = check(&page);
    assert_fits(&r, plots, "the SVG plots");
    let widths: Vec<i64> =
        r["images"].as_array().expect("images").iter().map(|i| i["natural_width"].as_i64().unwrap_or(0)).collect();
    assert_eq!(widths, want, "each SVG decodes at its PNG's width");
    // The committed example a reader opens without building.
    let example = repo_root().join("reports/example/report.html");
    assert_fits(&check(&example), plots, "reports/example/report.html");
}

#[test]
fn the_checker_sees_an_overflowing_page_and_a_broken_image() {
    let dir = scratch("browser-negative");
    let page = dir.join("bad.html");
    std::fs::write(&page, "<!DOCTYPE html><html><body><div style=\"width:3000px\">wide</div><img alt=\"gone\" src=\"data:image/png;base64,AAAA\"></body></html>").expect("writes");
    let r = check(&page);
    assert!(r["scroll_width"].as_i64().is_some_and(|w| w > 1280), "{r}");
    assert!(r["overflowing"].as_array().is_some_and(|o| !o.is_empty()), "{r}");
    assert_eq!(r["images"][0]["ok"], false, "{r}");
    // A page without our Content-Security-Policy lets its script run: the check that
    // report.html blocks scripts can fail.
    let scripted = dir.join("scripted.html");
    std::fs::write(&scripted, "<!DOCTYPE html><html><body><p>x</p><script>document.title='ran'</script></body></html>")
        .expect("writes");
    assert!(!scripts_blocked(&scripted), "a page without a policy reads as blocking scripts");
}
