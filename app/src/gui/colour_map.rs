//! The amplitude colour map of the views: dark blue through green to yellow, close to
//! matplotlib's viridis, legible on dark and light backgrounds.

use egui::Color32;

/// The colour of `fraction` (0 = no motion, 1 = the largest amplitude); clamped.
pub fn amplitude_colour(fraction: f64) -> Color32 {
    const STOPS: [(f64, [u8; 3]); 5] = [
        (0.0, [68, 1, 84]),
        (0.25, [59, 82, 139]),
        (0.5, [33, 145, 140]),
        (0.75, [94, 201, 98]),
        (1.0, [253, 231, 37]),
    ];
    let f = fraction.clamp(0.0, 1.0);
    let i = STOPS
        .iter()
        .position(|(s, _)| *s >= f)
        .unwrap_or(STOPS.len() - 1)
        .max(1);
    let ((s0, c0), (s1, c1)) = (STOPS[i - 1], STOPS[i]);
    let t = if s1 > s0 { (f - s0) / (s1 - s0) } else { 0.0 };
    let mix = |a: u8, b: u8| (a as f64 + (b as f64 - a as f64) * t).round() as u8;
    Color32::from_rgb(mix(c0[0], c1[0]), mix(c0[1], c1[1]), mix(c0[2], c1[2]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_and_middle_of_the_map() {
        assert_eq!(amplitude_colour(0.0), Color32::from_rgb(68, 1, 84));
        assert_eq!(amplitude_colour(1.0), Color32::from_rgb(253, 231, 37));
        assert_eq!(amplitude_colour(2.0), amplitude_colour(1.0));
        assert_eq!(amplitude_colour(0.5), Color32::from_rgb(33, 145, 140));
        assert_eq!(amplitude_colour(0.125), Color32::from_rgb(64, 42, 112));
    }
}
