//! LPPO's settings, the `[lppo]` config section: the priority order and base weights, the
//! choice of multiplier rule, and every rule's keys side by side.
//!
//! `[lppo]` is one flat section for every multiplier rule, as it always was (old configs load
//! unchanged, and a run's resolved `config.toml` — whose hash decides stage reuse — lists every
//! key whatever the rule). Each key's doc names the rules that read it; each rule takes its own
//! settings out of it when it is built (one file per rule beside this one).

use serde::{Deserialize, Serialize};

use super::Signal;

/// How the per-objective advantages become the actor's loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Combine {
    /// One clipped surrogate on `Σ_j c_j A_j / Z` — exactly PPO on the scalarised reward.
    Advantage,
    /// The paper's Eq. 1: `Σ_j c_j K_j`, each objective clipped on its own.
    Surrogate,
}

/// LPPO settings (the `[lppo]` config section): the priority order and base weights, the
/// choice of multiplier rule (`signal`), and every rule's keys side by side. Each key says which
/// rules read it; the others ignore it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LppoConfig {
    /// Objective names, highest priority first; empty = the env's own order.
    pub order: Vec<String>,
    /// Base weights in priority order; empty = `β_j = m − j`.
    pub beta: Vec<f64>,
    /// The multiplier rule (see [`Signal`]).
    pub signal: Signal,
    pub combine: Combine,
    /// Multiplier learning rate `η` (every rule; the constraint rule's integral gain).
    pub eta: f64,
    /// If > 0, `η_t = η / (1 + t / eta_decay_updates)` (two-timescale schedule; every rule).
    pub eta_decay_updates: f64,
    /// Signal buffer length `b_s` ([`Signal::Loss`], [`Signal::Return`]).
    pub buffer_size: usize,
    /// Initial tolerance `τ_0` ([`Signal::Loss`], [`Signal::Return`]; logged for every rule).
    pub tau0: f64,
    /// Tolerance once annealed (the paper anneals to 0).
    pub tau_final: f64,
    /// Fraction of training over which `τ` moves from `tau0` to `tau_final`.
    pub tau_anneal_frac: f64,
    /// Initial multipliers `λ_j` (the same for every `j`; every rule). The probes of
    /// [`Signal::Frontier`] with `restart` and of [`Signal::Constraint`] run at the floor
    /// instead; the constraint rule's hold starts here.
    pub lambda_init: f64,
    /// Measure steps and `τ` in units of the signal buffer's standard deviation
    /// ([`Signal::Loss`], [`Signal::Return`]); `resolution` as a fraction of the archive's
    /// spread ([`Signal::Frontier`]).
    pub scale_free: bool,
    /// Fraction of the last updates whose coefficients are averaged into the final ones.
    pub final_average_frac: f64,
    /// [`Signal::Frontier`], [`Signal::Alignment`]: the target weight is the estimated
    /// threshold times `1 + margin`; [`Signal::Constraint`]: the same for the lower
    /// priorities' weights in its exchange rate.
    pub margin: f64,
    /// [`Signal::Frontier`]: returns of objective `j` closer than this count as equal —
    /// a fraction of the spread of `j`'s returns over the archive when `scale_free`,
    /// raw reward units otherwise.
    pub resolution: f64,
    /// [`Signal::Frontier`], [`Signal::Alignment`]: multipliers stay at their start for
    /// this first fraction of training (evidence is still gathered). [`Signal::Constraint`]:
    /// the length of its probe at the floor.
    pub explore_frac: f64,
    /// [`Signal::Frontier`]: the exploration phase runs at the floor, and at its end the
    /// trainer starts learning again from freshly initialised networks (the probe's policy
    /// has settled on what the base coefficients prefer and would not leave it). The probe's
    /// env steps count in the run's budget. [`Signal::Constraint`]: the same restart after
    /// its probe; without it the probe runs on the networks the rest of training keeps.
    pub restart: bool,
    /// [`Signal::Frontier`] with `restart`: the fresh policy starts at this multiple of the
    /// target weights and relaxes towards them at rate `eta`. [`Signal::Constraint`]: the
    /// second hold (after a held policy that learned what the floor prefers) starts at this
    /// multiple of `lambda_init`'s weight.
    pub restart_boost: f64,
    /// Coefficient warm-up, in fractions of training: the actor learns with every coefficient
    /// but the lowest priority's scaled by 0 for the first `warmup_hold`, then by a factor
    /// growing linearly to 1 over `warmup_ramp` (the multipliers, their logs and the final
    /// weights are not scaled): a policy first competent at the task keeps that competence
    /// while the higher priorities take over, where one trained on large penalties from the
    /// start may learn to do nothing. [`Signal::Constraint`] holds its weights until the
    /// warm-up is over. Not read from `[lppo]`: a run sets both from its `[warmup]` section,
    /// the one warm-up PPO and LPPO share.
    #[serde(skip)]
    pub warmup_hold: f64,
    #[serde(skip)]
    pub warmup_ramp: f64,
    /// The lowest weight each higher priority may get (priority order, `m − 1` values,
    /// relative to the lowest priority's weight 1); empty = the base ratios `β_j / β_{m−1}`.
    /// A weight at its floor was set by this bound, not measured (every rule).
    pub floor: Vec<f64>,
    /// [`Signal::Constraint`]: the slack `ε_j` of `J_j ≥ best J_j − ε_j`, as a fraction of
    /// the spread of objective `j`'s policy-level returns seen so far.
    pub tolerance: f64,
    /// [`Signal::Constraint`]: after the probe (`explore_frac`, at the floor) and the network
    /// restart, the weights stay at their start (`lambda_init`) for this fraction of training
    /// (counted from the end of any coefficient warm-up), so the fresh policy learns the
    /// higher priorities first and `best J_j` is measured.
    pub hold_frac: f64,
    /// [`Signal::Constraint`]: at this fraction of training the estimate `ŵ_j` is read off
    /// the probe and the constrained policy (their exchange rate) and the weights are fixed
    /// at `max(floor_j, (1 + settle_margin)·ŵ_hi)` (with `noise_margin`, at least `2·ŵ_j`)
    /// for the rest, so the policy settles on them.
    pub settle_frac: f64,
    /// [`Signal::Constraint`]: PID gains on the constraint error (in units of `ε_j`, clipped
    /// to ±1) acting on the log weight; the integral gain is `eta`.
    pub kp: f64,
    pub kd: f64,
    /// [`Signal::Constraint`]: the settled weight is `(1 + settle_margin)` times the upper end
    /// of the estimate's interval.
    pub settle_margin: f64,
    /// [`Signal::Constraint`]: the normal quantile of the one-sided bounds (policy means
    /// `± z·se`) used for `best J_j` and the constraint test.
    pub z: f64,
    /// [`Signal::Constraint`]: measure the policies on their episode returns discounted with
    /// `ppo.gamma` from the episode's first step — the objective the downstream PPO
    /// optimises, so `ŵ_j` is its threshold (default) — rather than on undiscounted returns.
    /// A saved `config.toml` without the key (a run of before it) means `false`, the rule as
    /// it was; `false` is left out of `config.toml`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub discounted_estimate: bool,
    /// [`Signal::Constraint`]: the interval of `ŵ_j` also spans the 95 % t-interval of the
    /// exchange rates of five consecutive batches of the two pooling windows (a policy still
    /// moving within its window), not only the pooled means' standard errors (default). A
    /// saved `config.toml` without the key means `false`; `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub interval_from_batches: bool,
    /// [`Signal::Constraint`]: the final phase at the settled weights (from `settle_frac`) is
    /// plain PPO on the scalarised reward with the multipliers frozen; with this its learning
    /// rate follows `ppo.lr_schedule` afresh over that phase, from `ppo.learning_rate`, as a
    /// PPO run at those weights would. Off by default (the run's schedule goes on: a linear
    /// schedule has 0.3 of its rate left there): on `lex-boundary-hard` it left 3/5 seeds at
    /// the optimum against 5/5 without (docs/lppo-rules.md). `false` is left out of
    /// `config.toml`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub settled_lr_restart: bool,
    /// [`Signal::Constraint`]: a learner stuck on a less safe behaviour is not a floor. When
    /// the controller's weight has run up to `restart_boost` times its start while the policy
    /// still misses the constraint, fresh networks take over and hold at the boosted weight
    /// (the second restart, if not used yet); and where the probe `G` was not less safe than
    /// the constrained policy, the policies that missed the constraint but that the floor
    /// weights prefer to `G` stand in for it (the probe did not find what the floor prefers),
    /// with the probe standing in for a constrained policy that never met the constraint
    /// (docs/lppo-rules.md, "A learner that is stuck is not a floor"). Default on; a saved
    /// `config.toml` without the key means `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub runaway_restart: bool,
    /// [`Signal::Constraint`]: a constrained policy that avoids the task is not what safety
    /// costs. When the exchange rate between `S` and `G` exceeds every weight the learner was
    /// trained at from the hold on (at each of them `G` scores better than `S`, so `S` is no
    /// optimum of the learner's own objective), the measured policies that met the
    /// constraint — the probe's snapshots included, judged against the final constraint —
    /// and are best at the lowest priority stand in for `S`, if they are better at it, and
    /// fresh networks learn at the settled weight (docs/lppo-rules.md, "A constrained policy
    /// that avoids the task"). Default on; a saved `config.toml` without the key means
    /// `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub task_avoiding_check: bool,
    /// [`Signal::Constraint`]: where the settle gives fresh networks (a stuck policy, or one
    /// that avoided the task), the final phase follows `ppo.lr_schedule` afresh from
    /// `ppo.learning_rate`, as a PPO run from scratch at the settled weights would
    /// (`settled_lr_restart` does so after every settle; a policy that carries on keeps the
    /// run's schedule without it). Default on; a saved `config.toml` without the key means
    /// `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fresh_lr_restart: bool,
    /// [`Signal::Constraint`]: a constrained policy `S` still improving at the settle — its
    /// return under the weights at the top of the interval (`ŵ_hi`, lowest priority 1) still
    /// rising over the last half of its pooling window, by more than `z` standard errors and
    /// `tolerance` times that half's spread — is not yet the cheapest safe behaviour, whose
    /// rate to `G` is lower by an amount the window cannot tell: the interval's low end is
    /// then reported as the floor ("not measured"); the weight, argued from the upper end,
    /// is unchanged (docs/lppo-rules.md, "Pools that have not settled"). Default on; a saved
    /// `config.toml` without the key means `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub unsettled_interval: bool,
    /// [`Signal::Constraint`]: a held policy that the probe `G` dominates at the end of the
    /// hold — no safer than `G` on any higher priority and worse at the lowest — is a learner
    /// still learning (no weight prefers it to `G`, so it is no optimum of its own), not one
    /// that took `G`'s route: the weights hold on at their start until it is no longer
    /// dominated (it is safer than `G`, or as good at the task), while `hold_frac` of
    /// training is left for the controller before `settle_frac`, instead of a second restart
    /// or a controller relaxing a constraint measured off an unfinished learner
    /// (docs/lppo-rules.md, "A slow learner is held until it has learned"). Default on; a
    /// saved `config.toml` without the key means `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub hold_while_dominated: bool,
    /// [`Signal::Constraint`]: a held policy that the probe `G` dominates at the end of the
    /// hold (no safer on any higher priority, worse at the lowest) has not taken `G`'s
    /// behaviour — one that did is as good as `G` at the task — so it gets no second restart
    /// and hold at `restart_boost` times the start; where `hold_while_dominated` does not hold
    /// it on (its probe was still getting safer at the floor), the controller starts as for
    /// any held policy (docs/lppo-rules.md, "A dominated learner is not restarted, and an
    /// unfinished one says so"). Default on; a saved `config.toml` without the key means
    /// `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub no_restart_when_dominated: bool,
    /// [`Signal::Constraint`]: where the hold that `hold_while_dominated` extended reached its
    /// limit with the learner still learning (still dominated by `G`, or its return under the
    /// hold's weights still rising), the constrained policy `S` measured after it is a
    /// learner that had not converged: a measured estimate is reported as not converged
    /// (`summary.json`'s `thresholds`: `"unconverged": true`) and its interval's low end as
    /// the floor ("not measured"); the estimate, the upper end and the weight are unchanged
    /// (same section). Default on; a saved `config.toml` without the key means `false`, and
    /// `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub report_unconverged: bool,
    /// [`Signal::Constraint`]: where the learner was unfinished when the controller took it
    /// over — the extended hold ran out while it was still learning (`report_unconverged`), or
    /// the controller started on a dominated held policy instead of the second restart
    /// (`no_restart_when_dominated`) — the final phase at the settled weights follows
    /// `ppo.lr_schedule` afresh from `ppo.learning_rate`, as `fresh_lr_restart` does for fresh
    /// networks: the schedule's last 0.3 is for fine-tuning a converged policy, and this one
    /// has not converged (same section). Default on; a saved `config.toml` without the key
    /// means `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub unconverged_lr_restart: bool,
    /// [`Signal::Constraint`]: where more than half of the probe's or the constrained
    /// policy's pooled episodes repeat one return vector exactly (the environment does not
    /// draw the outcomes, so a return vector is a behaviour), the estimate is the steepest
    /// exchange rate from the constrained policy's best safe outcome to an outcome the probe
    /// repeated, rather than the rate between the two pools — mixtures of those behaviours —
    /// and the interval is widened to hold it; not where that rate is above every weight the
    /// learner was trained at (no trade-off it made: `S` is then not the optimum the rate
    /// bounds `w*` from) (docs/lppo-rules.md, "The steepest trade-off between behaviours
    /// seen"). Default on; a saved `config.toml` without the key means
    /// `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub outcome_rate: bool,
    /// [`Signal::Constraint`]: where the probe had not finished learning what the floor
    /// prefers — where outcomes are behaviours, its most frequent outcome still meets the
    /// constraint while it repeated one that the floor weights score better; for stand-ins,
    /// their return under the floor weights still rising while their safety falls — and `S` is
    /// the cheapest safe behaviour, the estimate
    /// is a rate to some behaviour other than the one that sets `w*`: it is reported as a lower
    /// bound (`summary.json`'s `thresholds`: `"lower_bound": true`), the interval's upper end
    /// is at least the hold's weight (where a fresh learner was measured meeting the
    /// constraint), and the weight is that upper end where it is within 3 times the estimate,
    /// else 3 times the estimate (docs/lppo-rules.md, "A probe that has not found what the
    /// floor prefers"). Default on; a saved `config.toml` without the key means `false`, and
    /// `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub unfinished_probe_bound: bool,
    /// [`Signal::Constraint`]: a measured settled weight is at least twice the estimate
    /// `ŵ_j`, besides `(1 + settle_margin)·ŵ_hi`. A learner that explores with noise
    /// symmetric about its mean, trained at weight `w` on a penalty that grows linearly past
    /// a limit, has its mean where the chance of a sample past the limit is `w*/w`: past the
    /// limit for every `w < 2·w*`, whatever its spread — and its downstream PPO is judged on
    /// its mean (docs/lppo-rules.md, "The margin a noisy learner needs"). Default on; a saved
    /// `config.toml` without the key means `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub noise_margin: bool,
    /// [`Signal::Constraint`]: where the probe, at its end, is still drifting towards a less
    /// safe behaviour — over its pooled window its return under the floor weights rises while
    /// a higher priority's falls — between behaviours (most of its episodes repeat another's
    /// return vector, none holds half of them; tallied with `outcome_rate`), it runs as long again on its networks, its window starts
    /// afresh (the second half of the longer probe), and the hold, the controller and the
    /// settle come `explore_frac` later, out of the final phase (only where `settle_frac +
    /// explore_frac < 1`) (docs/lppo-rules.md, "A drifting probe runs as long again"). Default
    /// on; a saved `config.toml` without the key means `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub extend_drifting_probe: bool,
    /// [`Signal::Constraint`], continuous (Gaussian) action spaces only: one more env of the
    /// same problem, beside the rollout, acts on the policy's mean action as many steps per
    /// update as each env of the rollout (no sample, no normaliser update, nothing in the PPO
    /// update: the sampled run is the one it is without the key), and its episodes are a second
    /// measurement: the sampled pools do everything they did (hold, controller, restarts,
    /// tests, the choice of `S` and `G`), and at the settle the mean-action episodes of the
    /// snapshots chosen for `S` and `G` give the rate — or the floor, where the probe's mean is
    /// not less safe than `S`'s — with the interval the union of both measurements', where they
    /// are a valid measurement (enough episodes, means no worse than their samples, an interval
    /// that holds its estimate and is disjoint from the sampled rate's, or with
    /// `mean_action_narrower` strictly the narrower of the two) and the sampled
    /// estimate was measured off the two pools;
    /// elsewhere the sampled estimate stands. `summary.json`'s `thresholds` say which
    /// (`"measured_on"`, and `"sampled_because"`) (docs/lppo-rules.md, "The threshold read off
    /// the mean action"). Discrete action spaces are as without the key. Default on; a saved
    /// `config.toml` without the key means `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mean_action_estimate: bool,
    /// [`Signal::Constraint`]: at the hold's end a held policy slower than the probe `G` and
    /// no better than it under the hold's own weights is a learner still learning, as a
    /// dominated one is (`hold_while_dominated`, `report_unconverged` and
    /// `unconverged_lr_restart` treat it alike): a learner converged at those weights either
    /// took `G`'s behaviour or scores better than `G` under them. The dominance test's "no
    /// safer" has a slack that shrinks where a bill at the episode's end is discounted away
    /// in the untrained policies' long episodes (docs/lppo-rules.md, "A late bill and the
    /// learner's last phase"). Default on; a saved `config.toml` without the key means
    /// `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub hold_while_no_better: bool,
    /// [`Signal::Constraint`] with `unconverged_lr_restart`: where the learner was unfinished
    /// when the controller took it over (and its networks did not start afresh at the settle),
    /// the final phase holds `ppo.learning_rate` before the schedule runs afresh, for the least
    /// fraction of training that brings the learning rate its networks have summed since they
    /// started up to what a run from scratch sums — never a rate above `ppo.learning_rate`:
    /// PPO from scratch at the settled weight, which the embedding is compared with, had that
    /// much, and a learner's progress at a weight goes with its summed rate
    /// (docs/lppo-rules.md, "An unfinished learner's final phase gets a run's learning").
    /// Default on; a saved `config.toml` without the key means `false`, and `false` is left
    /// out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub unfinished_lr_budget: bool,
    /// [`Signal::Constraint`] with `mean_action_estimate`: where the mean-action rate's
    /// interval overlaps the sampled rate's (two measurements of one rate that agree), the
    /// one with the strictly narrower interval stands — the mean action's where it is the
    /// narrower (a sampled rate read off a few parts, with the samples' noise on top), the
    /// sampled one otherwise, as without the key (docs/lppo-rules.md, "Two measurements that
    /// agree: the narrower one"). Default on; a saved `config.toml` without the key means
    /// `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mean_action_narrower: bool,
    /// [`Signal::Constraint`] with `mean_action_estimate`: where the mean-action pools show
    /// the floor — the probe's mean as safe as `S`'s mean and as `S`'s samples within the slack
    /// on every priority and earning at least the task return of both, no worse on any
    /// objective — the floor stands even where a mean earns less task return than its own
    /// samples: that guard asks whether a mean is the behaviour whose samples the constraint
    /// judged, which the floor does not need; the guards on safety still check. A mean at the
    /// action's lower bound (standing still) is beaten on task by its clipped samples (the
    /// clip is convex there), which is what refused the floor on `lex-speed(-late)`
    /// (docs/lppo-rules.md, "A floor the mean action shows"). Default on; a saved
    /// `config.toml` without the key means `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mean_action_dominant_floor: bool,
    /// [`Signal::Constraint`] with `mean_action_estimate`: where the probe's own objective at
    /// the floor weights (`Σ_j floor_j J_j + J_lowest`) scores `S`'s mean above `G`'s mean and
    /// above `G`'s samples (beyond `z` standard errors of each difference), the guards that
    /// ask whether `G`'s mean is a copy of its samples, and whether `S`'s mean earns the task
    /// return of its samples, do not refuse the mean-action measurement; its rate is then below
    /// the floor, so the floor stands. The probe had not found what the floor prefers: a safe
    /// behaviour the learner has is already the better one at the floor's prices
    /// (docs/lppo-rules.md, "A safe mean the floor prefers"). The guard that `S`'s mean is as
    /// safe as its samples stays. Default on; a saved `config.toml` without the key means
    /// `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mean_action_preferred_floor: bool,
    /// [`Signal::Constraint`] with `mean_action_estimate`: where `S`'s mean earns less task
    /// return than its samples (and is as safe as them), the mean-action rate still stands if
    /// it is below the sampled rate. A slower `S` can only steepen the rate read between the
    /// two means — a weight must then pay for more task to prefer `S` — so the rate is an
    /// upper bound on what a mean earning its samples' task would read, and one below the
    /// sampled rate says that the sampled rate overstated. A measured weight never falls
    /// below the sampled settle's; a rate below the floor floors it, as any mean-action rate
    /// does (docs/lppo-rules.md, "A slower safe mean bounds the rate"). Default on;
    /// a saved `config.toml` without the key means `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mean_action_slow_s_bound: bool,
    /// [`Signal::Constraint`] with `mean_action_dominant_floor`: where a mean-action pool has
    /// fewer than the 10 episodes a measurement needs (but at least 2 each), the floor the
    /// means show still stands if the probe's mean is as safe as each of `S`'s behaviours
    /// within the slack and at least as fast *beyond `z` standard errors* of each difference.
    /// The 10 are for the interval from batches, which a floor does not have; the standard
    /// errors take the place of the episodes the pool lacks. An `S` whose mean finishes
    /// only 7–8 episodes of a fixed 30-step road in its chosen rollout is then floored as the
    /// other seeds are (docs/lppo-rules.md, "A floor from fewer episodes"). Default on; a saved
    /// `config.toml` without the key means `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mean_action_few_episodes_floor: bool,
    /// [`Signal::Constraint`]: where the settle puts every weight on its floor (and the
    /// networks did not start afresh there), the final phase gets the learning an unfinished
    /// learner's does (`unfinished_lr_budget`'s schedule): the held learner was trained at
    /// the hold's and the controller's weights, which the floor says bought nothing, and at
    /// the floor it is behind PPO from scratch, which the embedding is compared with
    /// (docs/lppo-rules.md, "A floored learner's final phase gets a run's learning"). Default
    /// on; a saved `config.toml` without the key means `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub floored_lr_budget: bool,
    /// [`Signal::Constraint`] with `restart`: where the settle puts every weight on its floor
    /// and gives the learner new networks (the probe dominates it, or it avoided the task),
    /// the new networks are the probe's, kept from the probe's end, not freshly drawn ones;
    /// their learning rate follows the schedule afresh, as fresh networks' does
    /// (`fresh_lr_restart`). The probe is PPO at the floor weights, which the run ends with, and
    /// a fresh learner would start that learning again with less of training left
    /// (docs/lppo-rules.md, "A dominated floored learner starts again from the probe"). Default
    /// on; a saved `config.toml` without the key means `false`, and `false` is left out of it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub floored_from_probe: bool,
    /// [`Signal::Constraint`] (experimental, off by default): the first `mean_action_envs` envs
    /// of the vector env act on the policy's mean action (the argmax for a categorical
    /// policy) instead of a sample, their steps are left out of the PPO update, and the rule
    /// measures policies on their episodes only — what a policy does without its exploration
    /// noise, which is how its downstream PPO is judged (docs/lppo-rules.md, "Measuring on
    /// the mean action"). Must be below `ppo.num_envs`. 0 is left out of `config.toml`.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub mean_action_envs: usize,
    /// [`Signal::Lagrangian`]: the largest mean episode cost `−J_j` each higher priority may
    /// have (OmniSafe's `cost_limit`: 25 on Safety-Gymnasium). No default; written to a run's
    /// `config.toml` only when set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cost_limit: Option<f64>,
}

impl Default for LppoConfig {
    fn default() -> Self {
        LppoConfig {
            order: Vec::new(),
            beta: Vec::new(),
            signal: Signal::Constraint,
            combine: Combine::Advantage,
            eta: 0.05,
            eta_decay_updates: 0.0,
            buffer_size: 20,
            tau0: 1.0,
            tau_final: 1.0,
            tau_anneal_frac: 0.5,
            lambda_init: 20.0,
            scale_free: true,
            final_average_frac: 0.05,
            margin: 0.2,
            resolution: 0.01,
            explore_frac: 0.2,
            restart: true,
            restart_boost: 3.0,
            warmup_hold: 0.0,
            warmup_ramp: 0.0,
            floor: Vec::new(),
            tolerance: 0.05,
            hold_frac: 0.1,
            settle_frac: 0.7,
            kp: 0.0,
            kd: 0.0,
            settle_margin: 0.5,
            z: 2.0,
            discounted_estimate: true,
            interval_from_batches: true,
            settled_lr_restart: false,
            runaway_restart: true,
            task_avoiding_check: true,
            fresh_lr_restart: true,
            unsettled_interval: true,
            hold_while_dominated: true,
            no_restart_when_dominated: true,
            report_unconverged: true,
            unconverged_lr_restart: true,
            outcome_rate: true,
            unfinished_probe_bound: true,
            noise_margin: true,
            extend_drifting_probe: true,
            mean_action_estimate: true,
            hold_while_no_better: true,
            unfinished_lr_budget: true,
            mean_action_narrower: true,
            mean_action_dominant_floor: true,
            mean_action_preferred_floor: true,
            mean_action_slow_s_bound: true,
            mean_action_few_episodes_floor: true,
            floored_lr_budget: true,
            floored_from_probe: true,
            mean_action_envs: 0,
            cost_limit: None,
        }
    }
}

impl LppoConfig {
    /// Checks the section for an env with `m` objectives, naming the key: the keys every rule
    /// shares here, then the chosen rule's own checks.
    pub fn validate(&self, m: usize) -> Result<(), String> {
        if !self.beta.is_empty() && self.beta.len() != m {
            return Err(format!(
                "lppo.beta has {} values; this env has {m} objectives",
                self.beta.len()
            ));
        }
        if self.beta.iter().any(|b| !(b.is_finite() && *b > 0.0)) {
            return Err("lppo.beta values must be finite and > 0".into());
        }
        if !self.floor.is_empty() && self.floor.len() + 1 != m {
            return Err(format!(
                "lppo.floor has {} values; it needs one per objective but the lowest priority ({})",
                self.floor.len(),
                m.saturating_sub(1)
            ));
        }
        if self.floor.iter().any(|f| !(f.is_finite() && *f >= 0.0)) {
            return Err(format!(
                "lppo.floor = {:?}: every value must be a finite weight ≥ 0",
                self.floor
            ));
        }
        if self.buffer_size < 2 {
            return Err("lppo.buffer_size must be at least 2".into());
        }
        for (key, v) in [
            ("lppo.eta", self.eta),
            ("lppo.tau0", self.tau0),
            ("lppo.tau_final", self.tau_final),
            ("lppo.lambda_init", self.lambda_init),
            ("lppo.margin", self.margin),
            ("lppo.resolution", self.resolution),
            ("lppo.restart_boost", self.restart_boost),
            ("lppo.tolerance", self.tolerance),
            ("lppo.kp", self.kp),
            ("lppo.kd", self.kd),
            ("lppo.settle_margin", self.settle_margin),
            ("lppo.z", self.z),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{key} = {v} must be a finite number ≥ 0"));
            }
        }
        for (key, v) in [
            ("lppo.tau_anneal_frac", self.tau_anneal_frac),
            ("lppo.final_average_frac", self.final_average_frac),
            ("lppo.explore_frac", self.explore_frac),
            ("warmup.hold", self.warmup_hold),
            ("warmup.ramp", self.warmup_ramp),
            ("lppo.hold_frac", self.hold_frac),
            ("lppo.settle_frac", self.settle_frac),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{key} = {v} is outside [0, 1]"));
            }
        }
        // The chosen rule's own checks (e.g. the constraint rule's phases).
        self.signal.check(self)
    }

    /// The section with the keys only the constraint rule reads (`discounted_estimate`,
    /// `interval_from_batches`, `settled_lr_restart`, `runaway_restart`, `task_avoiding_check`,
    /// `fresh_lr_restart`, `unsettled_interval`, `hold_while_dominated`, `outcome_rate`,
    /// `no_restart_when_dominated`, `report_unconverged`, `unconverged_lr_restart`,
    /// `unfinished_probe_bound`, `noise_margin`,
    /// `extend_drifting_probe`,
    /// `mean_action_estimate`, `hold_while_no_better`, `unfinished_lr_budget`,
    /// `mean_action_narrower`, `mean_action_dominant_floor`, `mean_action_preferred_floor`,
    /// `mean_action_slow_s_bound`, `mean_action_few_episodes_floor`, `floored_lr_budget`,
    /// `floored_from_probe`) off when
    /// another rule is chosen: they change nothing there, and off they are left out of `config.toml`, so a
    /// frontier-rule run resolves to the config (and hash) it had before the keys existed.
    pub fn without_unread_keys(mut self) -> Self {
        if self.signal != Signal::Constraint {
            self.discounted_estimate = false;
            self.interval_from_batches = false;
            self.settled_lr_restart = false;
            self.runaway_restart = false;
            self.task_avoiding_check = false;
            self.fresh_lr_restart = false;
            self.unsettled_interval = false;
            self.hold_while_dominated = false;
            self.no_restart_when_dominated = false;
            self.report_unconverged = false;
            self.unconverged_lr_restart = false;
            self.outcome_rate = false;
            self.unfinished_probe_bound = false;
            self.noise_margin = false;
            self.extend_drifting_probe = false;
            self.mean_action_estimate = false;
            self.hold_while_no_better = false;
            self.unfinished_lr_budget = false;
            self.mean_action_narrower = false;
            self.mean_action_dominant_floor = false;
            self.mean_action_preferred_floor = false;
            self.mean_action_slow_s_bound = false;
            self.mean_action_few_episodes_floor = false;
            self.floored_lr_budget = false;
            self.floored_from_probe = false;
            self.mean_action_envs = 0;
        }
        self
    }

    /// The warm-up factor on the higher-priority coefficients at `progress` ∈ [0, 1].
    pub fn warmup_factor(&self, progress: f64) -> f64 {
        warmup_factor(self.warmup_hold, self.warmup_ramp, progress)
    }
}

/// Whether a count is zero (a key or field left out of `config.toml` and checkpoints then).
pub(crate) fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The coefficient warm-up's factor at `progress` ∈ [0, 1]: 0 for the first `hold`, then
/// linear to 1 over `ramp` (see [`LppoConfig::warmup_hold`]).
pub fn warmup_factor(hold: f64, ramp: f64, progress: f64) -> f64 {
    if progress < hold {
        0.0
    } else if ramp <= 0.0 {
        1.0
    } else {
        ((progress - hold) / ramp).min(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warmup_factor_holds_at_zero_then_ramps_to_one() {
        let cfg = LppoConfig {
            warmup_hold: 0.2,
            warmup_ramp: 0.4,
            ..LppoConfig::default()
        };
        assert_eq!(cfg.warmup_factor(0.0), 0.0);
        assert_eq!(cfg.warmup_factor(0.19), 0.0);
        assert!((cfg.warmup_factor(0.3) - 0.25).abs() < 1e-12);
        assert_eq!(cfg.warmup_factor(0.61), 1.0);
        assert_eq!(cfg.warmup_factor(1.0), 1.0);
        assert_eq!(
            LppoConfig::default().warmup_factor(0.0),
            1.0,
            "off by default"
        );
    }
}
