//! The one verdict of a run, for `plan`, `run` and `demo` alike: is the formation reached, held,
//! lost or never reached? Re-judged at the end of every horizon from whether every UAV was within
//! the position, speed and heading tolerances of its slot (and none was left out). Pure
//! bookkeeping: what "within" means is [`crate::rhc::Tolerances`]; this only remembers when.
//!
//! Horizon numbers are the table's `k` (0-based): "reached at horizon 3" means at the end of
//! horizon 3, after 4 horizons flown.
//!
//! A horizon at whose end the vehicles flown were all within tolerance but some vehicle was
//! left out (lost, out of guided mode, someone else's) is *incomplete*, never "reached": a run
//! that ends so is [`Verdict::Incomplete`] (exit 3, as for lost), and the final line lists the
//! vehicles missing (see [`crate::driver::Driver::verdict_line`]).

use serde::{Deserialize, Serialize};

/// What the run amounts to so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Verdict {
    /// No horizon ended within tolerance.
    NeverReached { horizons: usize },
    /// The last horizon judged was the first within tolerance of the current streak.
    Reached { at: usize },
    /// Within tolerance at the end of every horizon from `since` through `through`.
    Held { since: usize, through: usize },
    /// Reached at `reached_at` (the start of the last streak), out of tolerance again from
    /// `lost_at` to the end.
    Lost { reached_at: usize, lost_at: usize },
    /// The vehicles flown were within tolerance at the end of every horizon from `since`
    /// through `through`, but `missing` vehicles were left out at the end (lost, or not
    /// under our control): not the formation asked for.
    Incomplete {
        since: usize,
        through: usize,
        missing: usize,
    },
}

impl Default for Verdict {
    fn default() -> Self {
        Verdict::NeverReached { horizons: 0 }
    }
}

impl Verdict {
    /// One word: `reached`, `held`, `lost`, `never-reached`.
    pub fn word(&self) -> &'static str {
        match self {
            Verdict::NeverReached { .. } => "never-reached",
            Verdict::Reached { .. } => "reached",
            Verdict::Held { .. } => "held",
            Verdict::Lost { .. } => "lost",
            Verdict::Incomplete { .. } => "incomplete",
        }
    }

    /// Whether the run ended with the formation in place.
    pub fn in_formation(&self) -> bool {
        matches!(self, Verdict::Reached { .. } | Verdict::Held { .. })
    }

    /// The process exit status that says which (see README): 0 reached or held, 1 never
    /// reached, 3 reached then lost, or incomplete. (2 is an error.)
    pub fn exit_code(&self) -> u8 {
        match self {
            Verdict::Reached { .. } | Verdict::Held { .. } => 0,
            Verdict::NeverReached { .. } => 1,
            Verdict::Lost { .. } | Verdict::Incomplete { .. } => 3,
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Verdict::NeverReached { horizons } => {
                write!(f, "formation never reached in {horizons} horizons")
            }
            Verdict::Reached { at } => write!(
                f,
                "formation reached at horizon {at} (after {} horizons)",
                at + 1
            ),
            Verdict::Held { since, through } => write!(
                f,
                "formation reached at horizon {since} and held through horizon {through}"
            ),
            Verdict::Lost {
                reached_at,
                lost_at,
            } => write!(
                f,
                "formation LOST: reached at horizon {reached_at}, out of tolerance from horizon {lost_at} to the end"
            ),
            Verdict::Incomplete {
                since,
                through,
                missing,
            } => write!(
                f,
                "formation INCOMPLETE: the vehicles flown were in tolerance from horizon {since} through horizon {through}, but {missing} vehicle(s) were left out"
            ),
        }
    }
}

/// Remembers the judgement of every horizon as it ends.
#[derive(Debug, Clone, Default)]
pub struct Judge {
    judged: usize,
    /// First horizon of the current run of horizons within tolerance.
    streak: Option<usize>,
    /// Start of the last streak, and the horizon that ended it.
    last_streak: Option<(usize, Option<usize>)>,
    last: Option<usize>,
    first: Option<usize>,
    /// First horizon of the current run in which the vehicles flown were within tolerance
    /// (whether or not some were left out), and how many were left out at the last.
    partial: Option<(usize, usize)>,
}

impl Judge {
    /// Record horizon `k`'s judgement; returns the verdict so far.
    pub fn judge(&mut self, k: usize, within: bool) -> Verdict {
        self.judge_with_missing(k, within, 0)
    }

    /// Record horizon `k`: whether the vehicles flown ended it within tolerance, and how many
    /// vehicles were left out (0: the whole formation was judged).
    pub fn judge_with_missing(&mut self, k: usize, flown_within: bool, missing: usize) -> Verdict {
        self.partial = match (flown_within, self.partial) {
            (true, Some((since, _))) => Some((since, missing)),
            (true, None) => Some((k, missing)),
            (false, _) => None,
        };
        let within = flown_within && missing == 0;
        self.judged += 1;
        self.last = Some(k);
        if within {
            self.first.get_or_insert(k);
            let start = *self.streak.get_or_insert(k);
            self.last_streak = Some((start, None));
        } else if let Some(start) = self.streak.take() {
            self.last_streak = Some((start, Some(k)));
        }
        self.verdict()
    }

    /// The verdict so far.
    pub fn verdict(&self) -> Verdict {
        if let (Some(k), Some((since, missing))) = (self.last, self.partial) {
            if missing > 0 {
                return Verdict::Incomplete {
                    since,
                    through: k,
                    missing,
                };
            }
        }
        match (self.last, self.streak, self.last_streak) {
            (Some(k), Some(s), _) if s == k => Verdict::Reached { at: k },
            (Some(k), Some(s), _) => Verdict::Held {
                since: s,
                through: k,
            },
            (_, None, Some((reached_at, Some(lost_at)))) => Verdict::Lost {
                reached_at,
                lost_at,
            },
            _ => Verdict::NeverReached {
                horizons: self.judged,
            },
        }
    }

    /// The first horizon ever judged within tolerance.
    pub fn first_reached(&self) -> Option<usize> {
        self.first
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reached_held_lost_never() {
        let mut j = Judge::default();
        assert_eq!(j.verdict(), Verdict::NeverReached { horizons: 0 });
        assert_eq!(j.judge(0, false), Verdict::NeverReached { horizons: 1 });
        assert_eq!(j.judge(1, true), Verdict::Reached { at: 1 });
        assert_eq!(
            j.judge(2, true),
            Verdict::Held {
                since: 1,
                through: 2
            }
        );
        let lost = j.judge(3, false);
        assert_eq!(
            lost,
            Verdict::Lost {
                reached_at: 1,
                lost_at: 3
            }
        );
        assert_eq!(lost.exit_code(), 3);
        assert_eq!(
            j.judge(4, false),
            Verdict::Lost {
                reached_at: 1,
                lost_at: 3
            }
        );
        assert_eq!(j.judge(5, true), Verdict::Reached { at: 5 });
        assert!(j.verdict().in_formation());
        assert_eq!(j.verdict().exit_code(), 0);
        assert_eq!(Verdict::NeverReached { horizons: 3 }.exit_code(), 1);
    }

    #[test]
    fn left_out_vehicles_make_it_incomplete_never_reached() {
        let mut j = Judge::default();
        assert_eq!(j.judge_with_missing(0, true, 0), Verdict::Reached { at: 0 });
        let v = j.judge_with_missing(1, true, 1);
        assert_eq!(
            v,
            Verdict::Incomplete {
                since: 0,
                through: 1,
                missing: 1
            }
        );
        assert!(!v.in_formation() && v.exit_code() == 3 && v.word() == "incomplete");
        assert!(v.to_string().contains("INCOMPLETE"));
        // Out of tolerance: lost (it was reached at horizon 0).
        assert!(matches!(
            j.judge_with_missing(2, false, 1),
            Verdict::Lost { .. }
        ));
        // Back, all of them: reached again.
        assert_eq!(j.judge_with_missing(3, true, 0), Verdict::Reached { at: 3 });
        let mut j = Judge::default();
        assert!(matches!(
            j.judge_with_missing(0, true, 2),
            Verdict::Incomplete { missing: 2, .. }
        ));
        assert_eq!(j.first_reached(), None);
    }

    #[test]
    fn says_the_horizon_numbers() {
        let v = Verdict::Lost {
            reached_at: 4,
            lost_at: 9,
        };
        assert_eq!(
            v.to_string(),
            "formation LOST: reached at horizon 4, out of tolerance from horizon 9 to the end"
        );
        let json = serde_json::to_string(&v).expect("serializes");
        assert_eq!(json, r#"{"kind":"lost","reached_at":4,"lost_at":9}"#);
    }
}
