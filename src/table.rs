//! The per-horizon table that `plan`, `run` and `demo` print on stdout: one header, one row per
//! closed horizon. Formatting only.

use crate::record::HorizonRecord;

/// The table's header line.
pub const TABLE_HEADER: &str =
    "  k      best fitness   max slot err m   min pair m   max pair m   solve ms  stop         verdict";

/// One table row.
pub fn table_row(h: &HorizonRecord) -> String {
    row(h, true)
}

/// One table row; without `timing` the solve time (the one number that differs between two
/// lock-step runs) is shown as `-`.
pub fn row(h: &HorizonRecord, timing: bool) -> String {
    let solve_ms = if timing {
        format!("{:>9.2}", h.solve_ms)
    } else {
        format!("{:>9}", "-")
    };
    format!(
        "{:>3}  {:>16.6e}  {:>15.3}  {:>11.3}  {:>11.3}  {}  {:<11}  {}{}",
        h.k,
        h.best_fitness,
        h.max_slot_error_m,
        h.min_pair_m,
        h.max_pair_m,
        solve_ms,
        h.stop_reason,
        h.verdict.word(),
        if h.excluded.is_empty() {
            String::new()
        } else {
            format!("  excluded {:?}", h.excluded)
        }
    )
}
