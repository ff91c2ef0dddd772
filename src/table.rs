//! The per-horizon table that `plan`, `run` and `demo` print on stdout: one header, one row per
//! closed horizon. Formatting only.

use crate::record::HorizonRecord;

/// The table's header line.
pub const TABLE_HEADER: &str =
    "  k      best fitness   max slot err m   min pair m   max pair m   solve ms  stop         verdict";

/// One table row.
pub fn table_row(h: &HorizonRecord) -> String {
    format!(
        "{:>3}  {:>16.6e}  {:>15.3}  {:>11.3}  {:>11.3}  {:>9.2}  {:<11}  {}{}",
        h.k,
        h.best_fitness,
        h.max_slot_error_m,
        h.min_pair_m,
        h.max_pair_m,
        h.solve_ms,
        h.stop_reason,
        h.verdict.word(),
        if h.excluded.is_empty() {
            String::new()
        } else {
            format!("  excluded {:?}", h.excluded)
        }
    )
}
