//! Series styles: twelve colours (Tableau 10 plus two dark ones) combined with four dash
//! patterns, so up to 48 series (the 45 pairs of a 10-UAV fleet) get distinct looks. Style `i`
//! is always the same, so UAV `i` has the same colour in every figure.

const COLOURS: [&str; 12] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf", "#393b79", "#843c39",
];

const DASHES: [Option<&str>; 4] = [None, Some("7 3"), Some("2 2"), Some("9 3 2 3")];

/// Colour of style `i`.
pub fn colour(i: usize) -> &'static str {
    COLOURS[i % COLOURS.len()]
}

/// Dash pattern of style `i` (solid for the first twelve).
pub fn dash(i: usize) -> Option<&'static str> {
    DASHES[(i / COLOURS.len()) % DASHES.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_48_styles_are_distinct() {
        let mut seen = std::collections::HashSet::new();
        for i in 0..48 {
            assert!(seen.insert((colour(i), dash(i))), "style {i} repeats");
        }
    }
}
