//! `hybridc simulate` follows the solver: among jumps that hold at once it takes the one the
//! Bellman update takes, and it stops at a target reached within a rounding of a cell.

mod common;

use common::hybridc;

/// Runs `simulate` and returns (the total cost, how the run ended).
fn simulated(file: &str, from: &str) -> (f64, String) {
    let o = hybridc(&["simulate", file, "--from", from]);
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let total = text
        .lines()
        .find(|l| l.starts_with("total cost"))
        .and_then(|l| l.split_whitespace().nth(2))
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN);
    let ended = text
        .lines()
        .find(|l| l.starts_with("rows"))
        .unwrap_or_default()
        .to_string();
    (total, ended)
}

/// A walker falling at unit speed from x = 3; at x = 0 two jumps hold at once: `slow`
/// (back to x = 1, cost 5) and `fast` (to x = 9.6, past the target x >= 9.5, cost 1). The
/// value is 3 (the fall) + 1 (the fast jump) = 4, whichever jump is declared first.
fn two_jumps(slow_first: bool) -> String {
    let slow = "  jump slow when x <= 0 -> fall { x := 1 } cost 5\n";
    let fast = "  jump fast when x <= 0 -> fall { x := 9.6 } cost 1\n";
    let (a, b) = if slow_first {
        (slow, fast)
    } else {
        (fast, slow)
    };
    format!(
        "system pick\nstate x: real in [0, 10]\ncontrol u in {{1}}\ntarget x >= 9.5\n\
         start in fall where x == 3\nmode fall {{\n  flow {{ x' = -u }}\n  cost 1\n{a}{b}}}\n\
         solve {{\n  grid x: 101\n  dt 0.1\n}}\n"
    )
}

#[test]
fn among_simultaneous_jumps_the_simulation_takes_the_solvers() {
    let dir = tempfile::tempdir().unwrap();
    for slow_first in [true, false] {
        let file = dir.path().join(format!("pick{slow_first}.hyb"));
        std::fs::write(&file, two_jumps(slow_first)).unwrap();
        let (total, ended) = simulated(file.to_str().unwrap(), "x=3");
        assert!(ended.contains("ended by `target`"), "{ended}");
        assert!(
            (total - 4.0).abs() < 1e-6,
            "slow first {slow_first}: {total}"
        );
    }
}

#[test]
fn the_stairs_end_at_the_door() {
    // The walk reaches x = 5.4999999999999885 by fine steps: within a billionth of a cell of
    // the target `x >= 5.5`, so the run ends there (it used to idle for ~1000 s). Its total
    // is within 2% of the value function at the start (12.75).
    let (total, ended) = simulated("examples/stairs.hyb", "x=0,mode=floor");
    assert!(ended.contains("ended by `target`"), "{ended}");
    assert!((total - 12.75).abs() / 12.75 < 0.02, "{total}");
}
