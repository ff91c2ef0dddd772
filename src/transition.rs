//! A formation change flown over a set time instead of at once: each vehicle's slot moves in a
//! straight line, at a steady rate, from where it was in the old formation to its slot in the
//! new one (`[formation] change_duration_s`). The planner is handed these moving slots, so it
//! never sees a target tens of metres away across another aircraft's path; the tolerance is
//! still judged against the new slots. This is only the interpolation: when a change starts
//! and which slots it ends at are the driver's ([`crate::driver::Driver::set_slots`]).

/// One formation change under way.
#[derive(Debug, Clone, PartialEq)]
pub struct SlotChange {
    /// The slots flown when the change was asked for (fleet order, relative to the configured
    /// leader).
    from: Vec<[f64; 4]>,
    /// When it started (the first horizon after it was asked for), s.
    start_s: Option<f64>,
    duration_s: f64,
}

impl SlotChange {
    /// A change from `from` that takes `duration_s` (> 0) from its first horizon on.
    pub fn new(from: Vec<[f64; 4]>, duration_s: f64) -> Self {
        Self {
            from,
            start_s: None,
            duration_s,
        }
    }

    /// The slots to plan for at `at_s` on the way to `to`, for a horizon that starts at
    /// `now_s` (the first call starts the change); `None` once the change is over (then `to`
    /// itself). Slots of vehicles the change did not know (a different fleet size) are `to`'s.
    pub fn slots_at(&mut self, to: &[[f64; 4]], now_s: f64, at_s: f64) -> Option<Vec<[f64; 4]>> {
        let start = *self.start_s.get_or_insert(now_s);
        let f = (at_s - start) / self.duration_s;
        if f >= 1.0 || self.from.len() != to.len() {
            return None;
        }
        let f = f.max(0.0);
        Some(
            self.from
                .iter()
                .zip(to)
                .map(|(a, b)| std::array::from_fn(|k| a[k] + f * (b[k] - a[k])))
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_move_in_a_straight_line_at_a_steady_rate_then_the_change_is_over() {
        let from = vec![[0.0; 4], [0.0, 0.0, -25.0, -25.0]];
        let to = vec![[0.0; 4], [0.0, 0.2, -75.0, 75.0]];
        let mut c = SlotChange::new(from.clone(), 10.0);
        // The first horizon starts it: at 2 s past its start, a fifth of the way.
        let s = c.slots_at(&to, 100.0, 102.0).expect("under way");
        assert_eq!(s[0], [0.0; 4]);
        assert_eq!(s[1], [0.0, 0.2 * 0.2, -35.0, -5.0]);
        let s = c.slots_at(&to, 105.0, 107.0).expect("under way");
        assert_eq!(s[1], [0.0, 0.2 * 0.7, -60.0, 45.0]);
        // A time before the start (a clock that stepped back) holds the old slots.
        assert_eq!(c.slots_at(&to, 99.0, 99.5), Some(from));
        assert_eq!(c.slots_at(&to, 108.0, 110.0), None);
    }

    #[test]
    fn a_fleet_of_another_size_takes_the_new_slots_at_once() {
        let mut c = SlotChange::new(vec![[0.0; 4]], 10.0);
        assert_eq!(c.slots_at(&[[0.0; 4], [1.0; 4]], 0.0, 1.0), None);
    }
}
