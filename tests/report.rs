//! `--report DIR` of `run`, `learn` and `simulate`: one self-contained `report.html` (no
//! script, no link, no file it loads), with the summary, the warnings, the figures as inline
//! SVG and the seed's tables, rendered in headless Chromium: the screenshot is not blank, the
//! figures' colours are on it, and the page logs nothing to the console.
//!
//! Chromium (Debian's `chromium`, which `.ci/run` installs) is needed for the rendering tests:
//! without it they are skipped with a loud message, except under CI (`CI` set), where its
//! absence fails them. References: the peg's values are those `tests/peg.rs` pins by hand;
//! `tests/models/inf_row.hyb` has, by hand, four states of value `inf`.

mod common;

use common::{assert_success, hybridc};
use std::path::{Path, PathBuf};
use std::process::Command;

fn report(args: &[&str], dir: &Path) -> String {
    let mut all = args.to_vec();
    all.extend(["--report", dir.to_str().expect("utf-8")]);
    let o = hybridc(&all);
    assert_success(&o, &all.join(" "));
    std::fs::read_to_string(dir.join("report.html")).expect("report.html written")
}

/// Asserts the page loads nothing: no script, no stylesheet link, no source or reference
/// attribute, and no address but the SVG namespace.
fn self_contained(html: &str) {
    for banned in [
        "<script", "<link", "<img", "<iframe", " src=", " href=", "@import", "url(",
    ] {
        assert!(!html.contains(banned), "the report contains `{banned}`");
    }
    let addresses = html.matches("http").count();
    let namespaces = html.matches("xmlns=\"http://www.w3.org/2000/svg\"").count();
    assert_eq!(addresses, namespaces, "only SVG namespaces name an address");
}

#[test]
fn a_run_report_has_the_summary_the_figures_and_the_tables() {
    let dir = tempfile::tempdir().expect("tempdir");
    let html = report(&["run", "examples/peg_in_hole.hyb"], dir.path());
    self_contained(&html);
    assert!(html.starts_with("<!DOCTYPE html>"));
    for want in [
        "<h2>Summary</h2>",
        "expected value 713.2004", // the mean of the five start values of tests/peg.rs
        "<h2>Warnings</h2>",
        "<figure id=\"value\">",
        "<figure id=\"policy\">",
        "<svg",
        "<td>652.661</td><td>726.29</td><td>808.1</td><td>726.29</td><td>652.661</td>",
        "<td>*</td><td>*</td><td>G</td><td>*</td><td>*</td>",
        "<td>right</td><td>right</td><td>down</td><td>left</td><td>left</td>",
    ] {
        assert!(html.contains(want), "the report lacks `{want}`");
    }
    // (652.661 + 726.29 + 808.1 + 726.29 + 652.661) / 5 = 713.2004.
}

#[test]
fn a_run_report_lists_the_warnings() {
    let dir = tempfile::tempdir().expect("tempdir");
    let html = report(&["run", "tests/models/inf_row.hyb"], dir.path());
    assert!(
        html.contains("4 of 8 states (50.0%) have no finite value"),
        "the infeasible share warning"
    );
    assert!(
        html.contains("inf: no target reachable"),
        "the legend names inf"
    );
}

#[test]
fn learn_and_simulate_reports_show_the_curve_and_the_trajectory() {
    let dir = tempfile::tempdir().expect("tempdir");
    let html = report(
        &["learn", "examples/peg_in_hole.hyb", "--episodes", "50"],
        &dir.path().join("learn"),
    );
    self_contained(&html);
    for want in [
        "<figure id=\"curve\">",
        "learned value (use actions)",
        "greedy policy",
    ] {
        assert!(html.contains(want), "the learn report lacks `{want}`");
    }
    let html = report(
        &[
            "simulate",
            "examples/thermostat.hyb",
            "--from",
            "T=12,mode=on",
            "--steps",
            "50",
        ],
        &dir.path().join("sim"),
    );
    self_contained(&html);
    assert!(
        html.contains("<figure id=\"trajectory\">"),
        "the trajectory figure"
    );
}

#[test]
fn a_report_directory_that_cannot_be_made_is_an_io_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("file");
    std::fs::write(&file, "").expect("writes");
    let o = hybridc(&[
        "run",
        "examples/peg_in_hole.hyb",
        "--report",
        file.to_str().expect("utf-8"),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot write"));
}

/// The headless browser, or `None` (with a loud message) where there is none outside CI.
fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    let found = ["chromium", "chromium-browser"].iter().find_map(|name| {
        std::env::split_paths(&path)
            .map(|d| d.join(name))
            .find(|p| p.is_file())
    });
    if found.is_none() {
        assert!(
            std::env::var_os("CI").is_none(),
            "chromium is not installed, and CI is set: .ci/run must install it"
        );
        // Written past the test harness's capture, so that it shows in a passing run.
        use std::io::Write;
        let _ = std::io::stderr().write_all(
            b"\n\n*** SKIPPED: chromium is not installed; the report's rendering is NOT tested. \
              Install it (apt-get install chromium) or run .ci/run. ***\n\n",
        );
    }
    found
}

/// Renders the page in headless Chromium; the screenshot's pixels and the browser's stderr.
fn render(browser: &Path, page: &Path, shot: &Path) -> (Vec<[u8; 3]>, String) {
    let profile = tempfile::tempdir().expect("tempdir");
    let o = Command::new("timeout")
        .arg("120")
        .arg(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--enable-logging=stderr",
            "--v=0",
            "--window-size=1100,3000",
        ])
        .arg(format!("--user-data-dir={}", profile.path().display()))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("chromium runs");
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "chromium failed: {stderr}");
    let file = std::fs::File::open(shot).expect("a screenshot");
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("a frame");
    assert_eq!((info.width, info.height), (1100, 3000), "the window size");
    let channels = if info.color_type == png::ColorType::Rgba {
        4
    } else {
        3
    };
    let pixels = buf[..info.buffer_size()]
        .chunks(channels)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    (pixels, stderr)
}

fn near(a: [u8; 3], b: [u8; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| x.abs_diff(y) <= 4)
}

#[test]
fn the_report_renders_in_headless_chromium() {
    let Some(browser) = chromium() else { return };
    let dir = tempfile::tempdir().expect("tempdir");
    report(&["run", "tests/models/inf_row.hyb"], dir.path());
    let page = dir.path().join("report.html");
    let (pixels, stderr) = render(&browser, &page, &dir.path().join("shot.png"));
    assert!(
        !stderr.contains(":CONSOLE"),
        "the page logged to the console: {stderr}"
    );
    let white = pixels.iter().filter(|p| **p == [255, 255, 255]).count();
    let share = 1.0 - white as f64 / pixels.len() as f64;
    assert!(
        share > 0.05,
        "the screenshot is nearly blank ({share:.3} not white)"
    );
    // The inf cells' red (220, 30, 30) and the viridis ends of the lower row's values: purple
    // (68, 1, 84) at the target's 0 and yellow (253, 231, 37) at the largest value, 3.
    for (colour, what) in [
        ([220, 30, 30], "the inf red"),
        ([68, 1, 84], "viridis purple"),
        ([253, 231, 37], "viridis yellow"),
    ] {
        let n = pixels.iter().filter(|p| near(**p, colour)).count();
        assert!(n > 1000, "{what} covers {n} pixels");
    }
}

#[test]
fn a_model_of_three_variables_is_reported_at_the_middle_of_the_third() {
    // th has 11 grid points on [0, 1]; the middle one (index 5) is 0.5.
    let dir = tempfile::tempdir().expect("tempdir");
    let model = dir.path().join("three.hyb");
    std::fs::write(
        &model,
        "system three\nstate x: int in 0..2\nstate y: int in 0..1\nstate th: real in [0, 1]\n\
         target x == 2\naction right { x := x + 1 } cost 1\nsolve { grid th: 11 }\n",
    )
    .expect("writes");
    let html = report(
        &["run", model.to_str().expect("utf-8")],
        &dir.path().join("r"),
    );
    assert!(
        html.contains("three: value (use all) at th=0.5"),
        "the slice in the title"
    );
    assert!(
        !html.contains("<h2>Tables</h2>"),
        "no seed table for three variables"
    );
}
