//! The probe the frontier and constraint rules start with: for the first `explore_frac` of
//! training the policy learns at the floor weights what they prefer — in the hard regime the
//! task-greedy behaviour the threshold is about — and with `restart` the networks then start
//! again from scratch, since a policy settled on the probe's behaviour would not leave it.

use crate::lagrange::LppoConfig;

/// `explore_frac` and `restart` of `[lppo]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Probe {
    /// The probe's length, a fraction of training (0 = none).
    pub explore_frac: f64,
    /// Whether fresh networks take over at its end.
    pub restart: bool,
}

impl Probe {
    pub fn new(cfg: &LppoConfig) -> Self {
        Probe {
            explore_frac: cfg.explore_frac,
            restart: cfg.restart,
        }
    }

    /// Whether there is a probe at all.
    pub fn runs(&self) -> bool {
        self.explore_frac > 0.0
    }

    /// Whether the networks restart at the probe's end.
    pub fn restarts(&self) -> bool {
        self.restart && self.runs()
    }

    /// Whether the update that took training from `before` to `after` ended the probe and the
    /// networks restart now.
    pub fn restarts_between(&self, before: f64, after: f64) -> bool {
        self.restarts() && before < self.explore_frac && after >= self.explore_frac
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_networks_restart_on_the_update_that_ends_the_probe_and_only_with_restart() {
        let probe = Probe {
            explore_frac: 0.2,
            restart: true,
        };
        assert!(probe.restarts_between(0.19, 0.2));
        assert!(!probe.restarts_between(0.1, 0.19));
        assert!(!probe.restarts_between(0.2, 0.21), "once");
        let kept = Probe {
            restart: false,
            ..probe
        };
        assert!(kept.runs() && !kept.restarts_between(0.19, 0.2));
        let none = Probe {
            explore_frac: 0.0,
            restart: true,
        };
        assert!(!none.runs() && !none.restarts_between(-0.1, 0.0));
    }
}
