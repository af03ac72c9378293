//! `hybridc plot`: the files it writes (PNG that decodes at the figure's size and is not one
//! colour; SVG whose texts name the axes and the legend), the colour of `inf` cells, slices,
//! trajectories, learning curves, and its refusals.
//!
//! References: `tests/models/inf_row.hyb` has, by hand, V(x, 0) = 3 - x and V(x, 1) = inf (no
//! move changes y, the target is (3, 0)); the peg's choices are those `tests/peg.rs` pins. The
//! figure's size (960 x 720) and the `inf` colour (220, 30, 30) are those `docs/outputs.md`
//! states.

mod common;

use common::{assert_success, hybridc};
use std::path::Path;

/// The colour of an `inf` cell, as docs/outputs.md states it.
const INF: [u8; 3] = [220, 30, 30];

/// A decoded PNG: width, height, RGB pixels row by row.
struct Image {
    width: usize,
    height: usize,
    rgb: Vec<[u8; 3]>,
}

impl Image {
    fn at(&self, x: usize, y: usize) -> [u8; 3] {
        self.rgb[y * self.width + x]
    }
}

fn decode(path: &Path) -> Image {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .expect("a PNG");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("a frame");
    let channels = match info.color_type {
        png::ColorType::Rgb => 3,
        png::ColorType::Rgba => 4,
        other => panic!("unexpected colour type {other:?}"),
    };
    let rgb = buf[..info.buffer_size()]
        .chunks(channels)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    Image {
        width: info.width as usize,
        height: info.height as usize,
        rgb,
    }
}

/// The texts of an SVG's `<text>` elements, trimmed.
fn svg_texts(path: &Path) -> Vec<String> {
    let svg = std::fs::read_to_string(path).expect("reads the SVG");
    svg.split("<text")
        .skip(1)
        .filter_map(|t| {
            let body = &t[t.find('>')? + 1..];
            let text = body[..body.find("</text>")?].trim();
            Some(
                text.replace("&apos;", "'")
                    .replace("&quot;", "\"")
                    .replace("&lt;", "<")
                    .replace("&gt;", ">")
                    .replace("&amp;", "&"),
            )
        })
        .collect()
}

fn plot(args: &[&str], out: &Path) -> std::process::Output {
    let mut all = vec!["plot"];
    all.extend(args);
    all.extend(["--out", out.to_str().expect("utf-8")]);
    hybridc(&all)
}

#[test]
fn the_peg_gets_a_readable_value_map_and_a_policy_map_naming_its_actions() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = plot(&["examples/peg_in_hole.hyb"], dir.path());
    assert_success(&o, "plot peg");
    for stem in ["value", "policy"] {
        let png = decode(&dir.path().join(format!("{stem}.png")));
        assert_eq!((png.width, png.height), (960, 720), "{stem}.png size");
        let distinct: std::collections::HashSet<[u8; 3]> = png.rgb.iter().copied().collect();
        assert!(
            distinct.len() > 10,
            "{stem}.png has {} colours",
            distinct.len()
        );
    }
    let value = svg_texts(&dir.path().join("value.svg"));
    for want in [
        "x",
        "z",
        "value",
        "peg_in_hole: value (use actions)",
        "not a state",
    ] {
        assert!(
            value.iter().any(|t| t == want),
            "value.svg lacks `{want}`: {value:?}"
        );
    }
    // Every pinned value of tests/peg.rs is written on its cell.
    for v in [
        "652.661", "726.29", "808.1", "718.69", "804.1", "899", "1000",
    ] {
        assert!(
            value.iter().any(|t| t == v),
            "value.svg lacks the value {v}"
        );
    }
    let policy = svg_texts(&dir.path().join("policy.svg"));
    for want in ["down", "left", "right", "target", "not a state"] {
        assert!(
            policy.iter().any(|t| t == want),
            "policy.svg lacks `{want}`: {policy:?}"
        );
    }
    // `up` is optimal nowhere (tests/peg.rs), so the legend does not list it.
    assert!(!policy.iter().any(|t| t == "up"), "{policy:?}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(stdout.lines().count(), 4, "four files listed: {stdout}");
}

#[test]
fn inf_cells_are_drawn_in_the_inf_colour_and_named_in_the_legend() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = plot(&["tests/models/inf_row.hyb"], dir.path());
    assert_success(&o, "plot inf_row");
    let png = decode(&dir.path().join("value.png"));
    // Two rows of cells fill the plot area (about 96..703 x 42..642 of 960 x 720): a quarter
    // of the height down is the upper row (y = 1, inf), three quarters the lower (finite).
    for x in [0.15, 0.3, 0.45, 0.6, 0.7] {
        let px = (x * png.width as f64) as usize;
        let up = png.at(px, png.height / 4 - 20);
        let low = png.at(px, png.height * 3 / 4 + 20);
        assert_eq!(up, INF, "upper row at x pixel {px}");
        assert_ne!(low, INF, "lower row at x pixel {px}");
    }
    let svg = std::fs::read_to_string(dir.path().join("value.svg")).expect("reads");
    // The four inf cells of the upper row (drawn as one run of one colour) and the legend's
    // swatch.
    assert_eq!(svg.matches("fill=\"#DC1E1E\"").count(), 2, "inf rectangles");
    let texts = svg_texts(&dir.path().join("value.svg"));
    assert!(
        texts.iter().any(|t| t == "inf: no target reachable"),
        "{texts:?}"
    );
    for v in ["3", "2", "1", "0"] {
        assert!(
            texts.iter().any(|t| t == v),
            "the value {v} of the lower row"
        );
    }
    let policy = svg_texts(&dir.path().join("policy.svg"));
    for want in ["right", "target", "inf: no target reachable"] {
        assert!(
            policy.iter().any(|t| t == want),
            "policy.svg lacks `{want}`"
        );
    }
}

/// Three variables, one of them real (11 grid points on [0, 1]).
const THREE: &str = "system three\nstate x: int in 0..2\nstate y: int in 0..1\n\
    state th: real in [0, 1]\ntarget x == 2\naction right { x := x + 1 } cost 1\n\
    solve { grid th: 11 }\n";

fn model_file(dir: &Path, source: &str) -> String {
    let path = dir.join("m.hyb");
    std::fs::write(&path, source).expect("writes");
    path.to_str().expect("utf-8").to_string()
}

fn usage_error(o: &std::process::Output, needle: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "exit 2: {err}");
    assert!(err.contains(needle), "`{needle}` in: {err}");
}

#[test]
fn a_model_of_three_variables_needs_a_slice_on_the_grid() {
    let dir = tempfile::tempdir().expect("tempdir");
    let m = model_file(dir.path(), THREE);
    let out = dir.path().join("plots");
    usage_error(
        &plot(&[&m], &out),
        "give the other state variable `th` a value with --slice th=VALUE (0 to 1)",
    );
    usage_error(
        &plot(&[&m, "--slice", "th=0.05"], &out),
        "not a grid point of `th`; the nearest are 0 and 0.1",
    );
    usage_error(
        &plot(&[&m, "--slice", "th=2"], &out),
        "outside the grid of `th`, which runs from 0 to 1",
    );
    usage_error(
        &plot(&[&m, "--slice", "phi=0"], &out),
        "`phi` is not a state variable",
    );
    usage_error(
        &plot(&[&m, "--slice", "x=1"], &out),
        "`x` is an axis of the view",
    );
    let o = plot(&[&m, "--slice", "th=0.3"], &out);
    assert_success(&o, "plot with a slice");
    let texts = svg_texts(&out.join("value.svg"));
    assert!(
        texts
            .iter()
            .any(|t| t == "three: value (use all) at th=0.3"),
        "{texts:?}"
    );
    // Other axes: x against th, y sliced.
    let o = plot(&[&m, "--axes", "x,th", "--slice", "y=0"], &out);
    assert_success(&o, "plot x against th");
    let texts = svg_texts(&out.join("value.svg"));
    assert!(
        texts.iter().any(|t| t == "th") && texts.iter().any(|t| t == "x"),
        "{texts:?}"
    );
    usage_error(&plot(&[&m, "--axes", "x,x"], &out), "names `x` twice");
    usage_error(
        &plot(&[&m, "--axes", "x,q", "--slice", "th=0"], &out),
        "`q` is not a state variable",
    );
}

#[test]
fn a_trajectory_is_drawn_over_the_value_map_and_a_bad_one_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let traj = dir.path().join("trajectory.csv");
    // A path through the peg's cells (x, z): (1, 3) -> (3, 3) -> (3, 1), in the format of
    // `simulate --out` (t,mode,<state>,<controls>,event,cost).
    std::fs::write(
        &traj,
        "t,mode,x,z,event,cost\n0,main,1,3,start,0\n1,main,2,3,step,1\n2,main,3,3,step,1\n\
         3,main,3,2,step,1\n4,main,3,1,target,1\n",
    )
    .expect("writes");
    let out = dir.path().join("plots");
    let t = traj.to_str().expect("utf-8");
    let o = plot(&["examples/peg_in_hole.hyb", "--trajectory", t], &out);
    assert_success(&o, "plot with a trajectory");
    let svg = std::fs::read_to_string(out.join("value.svg")).expect("reads");
    // The path is drawn twice (a white casing under a black line), through the five points
    // in pixels; the start is a filled circle.
    let lines: Vec<&str> = svg
        .split("<polyline")
        .skip(1)
        .filter(|p| p.contains("stroke=\"#000000\"") && p.contains("stroke-width=\"2\""))
        .collect();
    assert!(
        lines.iter().any(|p| {
            let pts = p.split("points=\"").nth(1).unwrap_or("");
            pts[..pts.find('"').unwrap_or(0)].split_whitespace().count() == 5
        }),
        "a black polyline of five points"
    );
    assert!(svg.contains("<circle"), "the start marker");
    std::fs::write(&traj, "t,mode,x,event\n0,main,1,start\n").expect("writes");
    usage_error(
        &plot(&["examples/peg_in_hole.hyb", "--trajectory", t], &out),
        "has no column `z`",
    );
    std::fs::write(&traj, "t,mode,x,z\n0,main,1,high\n").expect("writes");
    usage_error(
        &plot(&["examples/peg_in_hole.hyb", "--trajectory", t], &out),
        "line 2: `high` in column `z` is not a number",
    );
    std::fs::write(&traj, "t,mode,x,z\n0,side,1,3\n").expect("writes");
    usage_error(
        &plot(&["examples/peg_in_hole.hyb", "--trajectory", t], &out),
        "`side` is not a mode of the model",
    );
    usage_error(
        &plot(
            &["examples/peg_in_hole.hyb", "--trajectory", "no/such.csv"],
            &out,
        ),
        "cannot read no/such.csv",
    );
}

#[test]
fn learning_curves_are_drawn_with_their_names() {
    let dir = tempfile::tempdir().expect("tempdir");
    let a = dir.path().join("a.csv");
    std::fs::write(
        &a,
        "episode,rms_error,max_error,return,steps\n1,1,2,0,5\n2,0.5,1,0,5\n3,0.25,0.5,0,5\n",
    )
    .expect("writes");
    let out = dir.path().join("plots");
    let curve = format!("primitive={}", a.display());
    let o = plot(
        &[
            "examples/peg_in_hole.hyb",
            "--curve",
            &curve,
            "--format",
            "svg",
        ],
        &out,
    );
    assert_success(&o, "plot --curve");
    assert!(
        !out.join("value.png").exists(),
        "--format svg writes no PNG"
    );
    let texts = svg_texts(&out.join("curve.svg"));
    for want in [
        "primitive",
        "episode",
        "rms error (relative to the planner's values)",
    ] {
        assert!(
            texts.iter().any(|t| t == want),
            "curve.svg lacks `{want}`: {texts:?}"
        );
    }
    std::fs::write(&a, "episode,rms_error\n1,x\n").expect("writes");
    usage_error(
        &plot(&["examples/peg_in_hole.hyb", "--curve", &curve], &out),
        "line 2: `x` in column `rms_error` is not a number",
    );
}

#[test]
fn bad_views_and_outputs_are_usage_or_io_errors() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("plots");
    usage_error(
        &plot(&["examples/peg_in_hole.hyb", "--mode", "side"], &out),
        "no mode `side`; the modes are main",
    );
    usage_error(
        &plot(&["examples/peg_in_hole.hyb", "--axes", "x,z,w"], &out),
        "--axes expects one or two state variables",
    );
    let file = dir.path().join("a_file");
    std::fs::write(&file, "").expect("writes");
    let o = plot(&["examples/peg_in_hole.hyb"], &file);
    assert_eq!(o.status.code(), Some(2), "--out is a file");
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot create"));
    let o = plot(&["no/such/model.hyb"], &out);
    assert_eq!(o.status.code(), Some(2), "a missing model");
}

#[test]
fn a_model_of_several_modes_gets_one_map_of_each_kind_per_mode() {
    let dir = tempfile::tempdir().expect("tempdir");
    let o = plot(
        &["tests/models/two_modes.hyb", "--format", "png"],
        dir.path(),
    );
    assert_success(&o, "plot two_modes");
    for stem in ["value_slow", "policy_slow", "value_fast", "policy_fast"] {
        let png = decode(&dir.path().join(format!("{stem}.png")));
        assert_eq!((png.width, png.height), (960, 720), "{stem}");
    }
    let o = plot(
        &[
            "tests/models/two_modes.hyb",
            "--mode",
            "fast",
            "--format",
            "svg",
        ],
        &dir.path().join("fast"),
    );
    assert_success(&o, "plot --mode fast");
    let texts = svg_texts(&dir.path().join("fast/value_fast.svg"));
    assert!(
        texts
            .iter()
            .any(|t| t == "two_modes: value (use all), mode fast"),
        "{texts:?}"
    );
    assert!(!dir.path().join("fast/value_slow.svg").exists());
}

#[test]
fn a_one_variable_model_gets_its_value_as_lines_and_its_policy_by_mode() {
    // V(x) = 3 - x by hand: one step right per unit, cost 1.
    let dir = tempfile::tempdir().expect("tempdir");
    let m = model_file(
        dir.path(),
        "system line\nstate x: int in 0..3\ntarget x == 3\naction right { x := x + 1 } cost 1\n",
    );
    let out = dir.path().join("plots");
    let o = plot(&[&m, "--format", "svg"], &out);
    assert_success(&o, "plot a line");
    let svg = std::fs::read_to_string(out.join("value.svg")).expect("reads");
    // The value line (the first palette colour, #1F77B4) through four points whose pixel
    // heights fall by equal steps as x rises: V = 3 - x is a straight line down.
    let line = svg
        .split("<polyline")
        .skip(1)
        .find(|p| p.contains("#1F77B4"))
        .expect("the value is a line");
    let pts = line.split("points=\"").nth(1).expect("points");
    let pts: Vec<(f64, f64)> = pts[..pts.find('"').expect("closed")]
        .split_whitespace()
        .map(|p| {
            let (x, y) = p.split_once(',').expect("x,y");
            (x.parse().expect("x"), y.parse().expect("y"))
        })
        .collect();
    assert_eq!(pts.len(), 4, "{pts:?}");
    let drop = pts[1].1 - pts[0].1;
    assert!(drop > 50.0, "the value falls with x: {pts:?}");
    for w in pts.windows(2) {
        assert!(
            (w[1].1 - w[0].1 - drop).abs() <= 1.0,
            "equal steps: {pts:?}"
        );
        assert!(w[1].0 > w[0].0, "x rises: {pts:?}");
    }
    let texts = svg_texts(&out.join("value.svg"));
    for want in ["x", "value", "mode main"] {
        assert!(
            texts.iter().any(|t| t == want),
            "value.svg lacks `{want}`: {texts:?}"
        );
    }
    let policy = svg_texts(&out.join("policy.svg"));
    for want in ["mode", "main", "right", "target"] {
        assert!(
            policy.iter().any(|t| t == want),
            "policy.svg lacks `{want}`: {policy:?}"
        );
    }
}

#[test]
fn every_example_is_plotted_with_a_value_and_a_policy_figure_per_mode() {
    // The figures' stems follow docs/outputs.md: one `value` and one `policy` for a model of
    // one variable; per mode `value_MODE` and `policy_MODE` for two variables and several
    // modes; `value` and `policy` for one mode.
    let expected: [(&str, &[&str]); 6] = [
        ("peg_in_hole", &["value", "policy"]),
        ("slip_grid", &["value", "policy"]),
        ("thermostat", &["value", "policy"]),
        ("bouncing_ball", &["value", "policy"]),
        (
            "gearbox",
            &[
                "value_gear1",
                "policy_gear1",
                "value_gear2",
                "policy_gear2",
                "value_gear3",
                "policy_gear3",
            ],
        ),
        ("stairs", &["value", "policy"]),
    ];
    for (name, stems) in expected {
        let dir = tempfile::tempdir().expect("tempdir");
        let o = plot(
            &[&format!("examples/{name}.hyb"), "--format", "png"],
            dir.path(),
        );
        assert_success(&o, name);
        let mut written: Vec<String> = std::fs::read_dir(dir.path())
            .expect("lists")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        written.sort();
        let mut want: Vec<String> = stems.iter().map(|s| format!("{s}.png")).collect();
        want.sort();
        assert_eq!(written, want, "{name}");
        for f in &written {
            let png = decode(&dir.path().join(f));
            let distinct: std::collections::HashSet<[u8; 3]> = png.rgb.iter().copied().collect();
            assert!(distinct.len() > 10, "{name}/{f} is nearly one colour");
        }
    }
}
