//! The two regimes every two-objective lexicographic toy comes in.

/// How strongly the toy's safety penalty pulls against its task reward.
///
/// The trainer's initial coefficient ratio is `β₁/β₂ = 2`. In the **easy** regime the safety
/// weight threshold `w*` is 0.5, so the scalarised optimum at the initial coefficients is
/// already the lexicographic one. In the **hard** regime the safety penalty is twenty times
/// smaller and `w* = 10`: only a multiplier that grows the safety coefficient five-fold gets
/// a learner to the lexicographic optimum.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Regime {
    Easy,
    Hard,
}

impl Regime {
    /// `easy` in the easy regime, `hard` in the hard one (a toy's name, its penalty).
    pub fn pick<T>(self, easy: T, hard: T) -> T {
        match self {
            Regime::Easy => easy,
            Regime::Hard => hard,
        }
    }

    /// The penalty per step inside the hazard.
    pub fn hazard_penalty(self) -> f64 {
        match self {
            Regime::Easy => 1.0,
            Regime::Hard => 0.05,
        }
    }
}
