//! A heading-control problem as a newcomer writes it, against its closed form: a unit-speed
//! vehicle steered by its heading `h` (the control, 33 levels over [-pi, pi]) to the disk of
//! radius 0.1 around the origin. The minimum time from `p` is `|p| - 0.1` (straight at the
//! target). The flow reads `cos(h)` and `sin(h)`: the compiled kernels compute these math
//! calls once per choice (constants folded at compile time), so this also checks that path.

mod common;

use common::hybridc;

const EIKONAL: &str = "system eikonal\nconst PI = 3.141592653589793\n\
    state x: real in [-1, 1]\nstate y: real in [-1, 1]\ncontrol h: real in [-PI, PI]\n\
    target x * x + y * y <= 0.01\nflow { x' = cos(h); y' = sin(h) }\ncost 1\n\
    solve {\n  grid x: 41\n  grid y: 41\n  control h: 33\n  scheme rk4\n}\n";

#[test]
fn minimum_time_to_a_disk_matches_the_distance() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("eikonal.hyb");
    std::fs::write(&file, EIKONAL).unwrap();
    let out = dir.path().join("out");
    let o = hybridc(&[
        "run",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("values.csv")).unwrap();
    let mut errors = Vec::new();
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (x, y): (f64, f64) = (f[1].parse().unwrap(), f[2].parse().unwrap());
        let v: f64 = f[3].parse().unwrap();
        let d = x.hypot(y);
        // Every state can reach the disk inside the box: no `inf`.
        assert!(v.is_finite(), "{line}");
        if (0.3..=0.95).contains(&d) {
            errors.push(v - (d - 0.1));
        }
        // On the axes the straight path is on the grid and on a heading level: exact.
        if (x + 0.9).abs() < 1e-9 && y.abs() < 1e-9 {
            assert!((v - 0.8).abs() < 1e-9, "{line}");
        }
    }
    // A first-order upper scheme: never below the true time, at most 0.1 (two cells) above,
    // 0.06 above on average at this grid (measured 0.058).
    let worst_low = errors.iter().copied().fold(f64::INFINITY, f64::min);
    let worst_high = errors.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mean = errors.iter().map(|e| e.abs()).sum::<f64>() / errors.len() as f64;
    assert!(worst_low > -1e-9, "{worst_low}");
    assert!(worst_high < 0.1 + 1e-9, "{worst_high}");
    assert!(mean < 0.065, "{mean}");
}
