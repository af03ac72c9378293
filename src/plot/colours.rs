//! The colours of the figures: a continuous map for values, a categorical palette for choices,
//! and the fixed colours of the cells that have no value.
//!
//! Invariant: [`INFINITE`], [`MISSING`] and [`TARGET`] are far from every colour of the value
//! map (viridis: purple through blue and green to yellow) and of the palette, so each reads as
//! itself.

use super::draw::Rgb;

/// A state whose value is infinite (it cannot reach a target): red.
pub const INFINITE: Rgb = (220, 30, 30);
/// A point of the grid that is not a state (forbidden, outside the mode's invariant): light
/// grey.
pub const MISSING: Rgb = (215, 215, 215);
/// A target state in a policy map (it has no choice): black.
pub const TARGET: Rgb = (20, 20, 20);

/// Viridis at eleven evenly spaced points (matplotlib's table, sampled).
const VIRIDIS: [Rgb; 11] = [
    (68, 1, 84),
    (72, 36, 117),
    (65, 68, 135),
    (53, 95, 141),
    (42, 120, 142),
    (33, 145, 140),
    (34, 168, 132),
    (68, 191, 112),
    (122, 209, 81),
    (189, 223, 38),
    (253, 231, 37),
];

/// The value map's colour at `t` in [0, 1] (clamped), linear between the table's points.
pub fn value(t: f64) -> Rgb {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let pos = t * (VIRIDIS.len() - 1) as f64;
    let k = (pos.floor() as usize).min(VIRIDIS.len() - 2);
    let f = pos - k as f64;
    let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
    let mix = |p: u8, q: u8| (p as f64 + (q as f64 - p as f64) * f).round() as u8;
    (mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// Distinct colours for choices (Tableau's palette without its red and grey, then darker and
/// lighter variants).
const PALETTE: [Rgb; 16] = [
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (188, 189, 34),
    (23, 190, 207),
    (174, 199, 232),
    (255, 187, 120),
    (152, 223, 138),
    (197, 176, 213),
    (196, 156, 148),
    (247, 182, 210),
    (219, 219, 141),
    (158, 218, 229),
];

/// The colour of the `k`-th choice (cycling after the palette's sixteen).
pub fn category(k: usize) -> Rgb {
    PALETTE[k % PALETTE.len()]
}
