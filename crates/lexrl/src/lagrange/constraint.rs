//! The constraint rule ([`super::Signal::Constraint`]): a Lagrangian on
//! `J_j ≥ best J_j − ε_j` whose evidence is policy-level returns with error bars, checked
//! against the exchange rate between two measured policies.
//!
//! This file holds the rule: its settings, its schedule of phases and its [`Rule`]
//! implementation. Its controller is in [`controller`], its statistics (snapshots, pools, the
//! exchange rate, the log-mean interval) in [`measure`].
//!
//! Training runs in four phases (fractions of training):
//!
//! 1. **probe** (`explore_frac`) at the floor weights: the policy learns what the floor
//!    prefers — in the hard regime the task-greedy behaviour `G` that `w*` is about. Its
//!    returns over the probe's second half are pooled, one rollout's snapshot at a time. A
//!    probe still drifting at its end runs as long again (below).
//! 2. **hold** (`hold_frac`, after a network restart, or on the probe's networks without
//!    `restart`): the weights sit at their start
//!    (`lambda_init`: 22 for two objectives), so the fresh policy learns the higher
//!    priorities first; `best J_j` is measured. A fresh learner can still take the greedy
//!    route first and keep it (on `lex-corridor-hard` the near exit is found before the far
//!    one); then `S` would be `G` and the weight floored. So at the end of the hold, when the
//!    held policy is no safer than `G` on any higher priority (beyond the error bars and
//!    `ε_j`) while some episode seen was safer than `G` by more than `ε_j`, the rule asks
//!    for fresh networks once more ([`Controller::take_restart_request`](controller::Controller::take_restart_request)) and holds again
//!    for `hold_frac` at `restart_boost` (3) times the start, where the greedy route no
//!    longer pays even against wandering (if there is room for that hold and a controller
//!    after it before `settle_frac`).
//! 3. **control** (until `settle_frac`): the Lagrangian below moves the weights; the
//!    snapshots of its second half that meet every constraint are pooled as the constrained
//!    policy `S`.
//! 4. **settle**: `ŵ_j` is the exchange rate between `S` and `G` with its interval
//!    ([`measure::exchange_rate`]); the weights stay at `max(floor_j, (1 + settle_margin)·ŵ_hi)`
//!    (with `lppo.noise_margin`, at least `2·ŵ_j`: `controller::settled_weight`) for
//!    the rest of training, or at the floor where `G` was not less safe than `S` by more
//!    than the error bars and the slack `ε_j` (the floor already gave a safe learner). The
//!    policy carries on from the controlled one, which is already close to the optimum —
//!    except after a second hold that ends on the floor with a policy no safer than `G` and
//!    worse at the lowest priority: that hold found nothing safer (on noisy rewards a lucky
//!    episode can ask for it), its boosted learner learned to avoid the task, and fresh
//!    networks at the floor take the rest of training.
//!
//! **A learner that is stuck is not a floor** (`lppo.runaway_restart`, default). "`G` is not
//! less safe than `S`" means the floor is enough only if the probe found what the floor
//! prefers. On `lex-delay-hard` (seed 4) it did not: the probe at the floor happened to learn
//! to wait (safe), the fresh learner at 22 took the hazard route and kept it while the
//! controller raised its weight to 1 000 (a saturated Gaussian that never waits sees no
//! gradient towards waiting), no snapshot met the constraint, `S` was empty and the weight
//! fell to the floor, 2 against `w*` 7.29. Two things tell the cases apart, both from
//! measurements the rule already makes:
//!
//! * a weight that has run up to `restart_boost` times its start while the policy still
//!   misses the constraint is a learner that does not respond to its weight: it gets the
//!   second restart and hold (if not used yet), as a held policy that fell to `G` does;
//! * a policy seen in hold or control that missed the constraint and that the floor weights
//!   prefer to `G` (by `z` standard errors of the difference) is a behaviour the probe should
//!   have found. At the settle, where `G` gave no trade-off, those policies stand in for `G`
//!   (pooled as `G` is, from the parts the floor prefers), and, where no snapshot met the
//!   constraint, the probe — safe, and what the floor did not prefer — stands in for `S`; the
//!   policy then is stuck on the route the floor prefers, so fresh networks learn at the
//!   settled weight (on `lex-delay-hard` seed 4 they learn to wait within the last 0.3 of
//!   training, where a fresh learner at 22 and at 66 did not).
//!
//! Two more policies are stuck and get fresh networks for the rest of training: one that is, at
//! the settle, more than half-way back from `S` to `G` on a measured objective (at the settled
//! weight it would have to unlearn the greedy route; `lex-grid-noisy-hard` seeds 1 and 4 did
//! not), and a floored one no safer than `G` and worse at the lowest priority (it learned to
//! avoid the task at the hold's weight — before, only after a second hold).
//!
//! Where the floor really is enough, no policy the floor prefers to the safe one exists, so
//! the stand-ins never beat `G` and the floor stands; where they do, the rate between them and
//! a safe policy is a trade-off that was seen, so the weight is measured. It can be a lower
//! bound: the stand-ins are whatever less safe behaviour the learners showed (on
//! `lex-delay-hard` seed 3 a policy drifting to one hazard step, rate 3.8 against the greedy
//! route's 7.29).
//!
//! **A constrained policy that avoids the task is not what safety costs**
//! (`lppo.task_avoiding_check`, default). A learner that had converged at a weight `w` would
//! be at a policy that scores at least as well as `G` at `w`, so its rate to `G` is at most
//! `w`. A rate beyond every weight the learner was trained at from the hold on is therefore no
//! trade-off it made (on `lex3-lane` with a new user's settings the learner held at 63 learned
//! to stand still, and the probe's rare collision made that a rate of 102–193). Then the
//! snapshots that meet the final constraint, the probe's included, and are best at the lowest
//! priority stand in for `S` where they are better at it, the rate is read again, and fresh
//! networks learn at the settled weight. A learner that kept a safe behaviour below `w*` has a
//! greedy probe, which misses the constraint: no stand-in, and its rate stands.
//!
//! **A slow learner is held until it has learned** (`lppo.hold_while_dominated`, default). The
//! second restart assumes a held policy no safer than `G` took `G`'s behaviour; a slow learner
//! (a new user's PPO settings, lr 3·10⁻⁴, 147 updates) has, at the hold's end, only learned the
//! task half-way: on `lex-boundary-hard` it is as unsafe as `G` and slower, and the controller
//! then relaxes a constraint measured off it, so `S` = `G` and the weight is floored (2 against
//! `w*` 8). Such a policy is *dominated* by `G` — no safer on any higher priority, worse at the
//! lowest — so no weight prefers it to `G`: it is the optimum of no objective, its own
//! included, a learner that has not finished. Where the probe too was still improving its own
//! objective over its pooled half (a trend test on its snapshots: the learner is slower than
//! the schedule's fractions assume), a dominated held policy is held on at the hold's weights,
//! neither restarted nor relaxed, while it is dominated or its return under those weights is
//! still rising over as many snapshots as the hold had, and at most until `hold_frac` before
//! `settle_frac` (the controller keeps that much). A fast learner's probe has converged, so
//! nothing changes there; a policy that took `G`'s behaviour is as good as `G` at the task
//! and is not dominated, so it still gets the second restart.
//!
//! **A dominated learner is not restarted, and an unfinished one says so**
//! (`lppo.no_restart_when_dominated`, `lppo.report_unconverged`, default). Where the probe
//! was still getting safer at the floor the hold is not extended, and a dominated held policy
//! used to get the second restart at 66 — a restart meant for a policy that took `G`'s
//! behaviour, which is as good as `G` at the task, not worse; on `lex-boundary` with a new
//! user's settings the boosted learner then over-insured until the settle and the rate off
//! it was 4.5–4.9 `w*`, the weight above `3·floor`. A dominated held policy now gets no second
//! restart: the controller starts. And where the extended hold reached its limit with the
//! learner still learning (still dominated, or its own objective still rising), the
//! controller had only `hold_frac` to bring an unfinished learner to the cheapest safe
//! behaviour: the settle reports a measured estimate as not converged, its interval's low end
//! at the floor, the estimate and the weight as they are (`lex-boundary-hard`, new user:
//! ŵ 1.3 `w*` off a policy still far inside the front). A learner unfinished in either way
//! gets, with `lppo.unconverged_lr_restart`, the learning-rate schedule afresh for its final
//! phase ([`Rule::unfinished_at_settle`]): the schedule's tail is for fine-tuning a policy
//! that has converged. With `lppo.unfinished_lr_budget` that final phase first holds
//! `ppo.learning_rate` until the networks, from their start ([`Rule::networks_started_at`]),
//! have summed as much learning rate as a run from scratch does (the trainer's `lr_budget`):
//! a learner's progress at a weight goes with its summed rate, and PPO from scratch at the
//! settled weight is what π_r is compared with. With `lppo.floored_lr_budget` a settle that
//! floors every weight gives its final phase the same budget: the learner was trained at the
//! hold's and the controller's weights, which the floor says bought nothing, and its learning
//! at the floor starts there.
//!
//! **A dominated floored learner starts again from the probe** (`lppo.floored_from_probe`,
//! default, with `restart`). Where a floored settle gives the learner new networks (the probe
//! dominates it, or it avoided the task), they are the probe's, kept from the probe's end
//! ([`Rule::keeps_probe`], [`Rule::floored_from_probe`]), not freshly drawn ones. The probe is
//! PPO at the floor weights, the weights the run ends with; fresh networks started that
//! learning again from nothing with 0.3 of training left, too little on the held-out late
//! bill (`LateBillEasy`: π_r stood still at task 0 in four seeds of five where PPO at the
//! floor reached 10.6–11.4). They follow the schedule afresh as fresh networks do: holding
//! the user's rate to sum a run's learning, as `floored_lr_budget` does, took `lex3-lane` with
//! the toys' default settings (learning rate 1e-3) off the optimum in two seeds of five. A
//! floored learner the probe does not dominate carries on with its own networks: started from
//! the probe instead (with that budget), `lex3-lane`, `lex-delay` and `lex-boundary-late` with
//! the toys' default settings reached the optimum in fewer seeds.
//!
//! Fresh networks at the settle (for any of the stuck policies above) follow the learning-rate
//! schedule afresh with `lppo.fresh_lr_restart` (default; [`Rule::fresh_at_settle`]): a linear
//! schedule has 0.3 of its rate left there, too little for a learner starting from scratch.
//!
//! **Which returns.** With `lppo.discounted_estimate` (default) every snapshot and pool is of
//! episode returns discounted with `ppo.gamma` from the episode's first step
//! ([`crate::lagrange::Evidence::episode_discounted_returns`]): the objective the downstream PPO
//! optimises, whose threshold is what the embedding needs. Where costs and penalties come at
//! different times the undiscounted threshold is another one (`se_toys`' `lex-delay-hard`: 5
//! undiscounted, 7.29 discounted; the undiscounted rate measured 5.1–5.3 there).
//!
//! **The interval** is the rate's under the pools' standard errors ([`measure::exchange_rate`]),
//! widened with `lppo.interval_from_batches` (default) to the t-interval of the rates of five
//! consecutive batches of the two windows ([`measure::batch_interval`]): a pooled standard
//! error treats a window as one policy, but a learner still moving within it (on `lex-delay`
//! an `S` that sometimes waits a step too long) moves the rate more than its errors say. The
//! settled weight `(1 + settle_margin)·ŵ_hi` is thus argued from the interval: its upper end
//! covers the threshold, and the factor 1.5 gives the learner a gap to find.
//!
//! **The margin a noisy learner needs** (`lppo.noise_margin`, default). The embedding's
//! policy is judged on its mean action, and a learner that explores with symmetric noise
//! ends, on a penalty linear past a limit, with its mean past the limit at every weight below
//! `2·w*` whatever its spread (the law, computed, in `controller::settled_weight`'s tests):
//! 1.5 times an upper end close to `w*` is not enough for it (held-out `SpeedLimitHard`: π_s
//! at the optimum in 2/5 seeds at 1.8 `w*`). A measured weight is therefore at least twice
//! the estimate.
//!
//! **A held policy no better than the probe** (`lppo.hold_while_no_better`, default;
//! `controller::no_better`). A learner converged at the hold's weights took `G`'s behaviour
//! or scores better than `G` under them; one slower than `G` and no better under them is
//! still learning, however much safer, and the hold's end treats it as a dominated one (held
//! on, flagged unconverged if the hold runs out, the final phase's schedule afresh). The
//! dominance test alone missed it where a bill at the episode's end is discounted away in
//! the untrained policies' long episodes, which shrinks the slack (`lex-boundary-late-hard`
//! with a new user's settings: π_r safety −1.0, against −0.2 with the key).
//!
//! **An `S` that has not settled** (`lppo.unsettled_interval`, default). A constrained policy
//! whose return under the weights at the top of the interval is still rising over the last
//! half of its pooling window ([`measure::still_rising`]) is still getting cheaper at the
//! settle (on `lex-delay-hard` seed 1 at default settings it was still learning to wait less:
//! `ŵ` 1.29 `w*` with an interval above it). The cheapest safe behaviour trades less against
//! `G`, by an amount the window cannot tell, so the interval's low end is reported as the
//! floor ("not measured"); the weight is argued from the upper end, which such an `S`
//! overstates rather than understates, and does not change. A policy drifting towards `G`
//! along the front falls under those weights, so it is not taken for one still improving.
//!
//! **The steepest trade-off between behaviours seen** (`lppo.outcome_rate`, default). A pool
//! is a mixture of the behaviours its rollouts sampled, and the rate between two mixtures is
//! not the steepest trade-off one of them makes: on `lex-delay-hard` a probe still moving
//! between waiting and the greedy route gives a `G` whose rate understates the greedy route's,
//! and an `S` that still mixes in slower safe routes one that overstates it (0.66 and 1.29
//! `w*`). Where the environment does not draw the outcomes, every episode's return vector is a
//! behaviour a policy can follow, and the episodes of a policy settled on one repeat it
//! exactly; the rule takes a window — the probe's or `S`'s — more than half of whose episodes
//! repeat one return vector as that sign (with random transitions or rewards no outcome is so
//! frequent: `lex-slip-hard`, `lex-grid-noisy-hard`, the continuous speed limits). The
//! threshold is the steepest exchange rate from the safe optimum to any behaviour, so the
//! rate from `S`'s best safe repeated outcome to each outcome the probe repeated is a lower
//! bound on it, exact for the greedy behaviour: the largest is the estimate, the interval is
//! widened to hold it, and the weight is argued from the interval as before. It is a lower
//! bound where the probe never showed the greedy behaviour (`lex-delay-hard` seed 0: the rate
//! of one hazard step, 3.70 against 7.29); the interval's upper end is then the pools'.
//!
//! **A probe that has not found what the floor prefers** (`lppo.unfinished_probe_bound`,
//! default). A measured estimate above the floor says the floor weights prefer a less safe
//! behaviour to `S`, so a probe converged at the floor is less safe than `S`. Where outcomes
//! are behaviours and the probe's most frequent one still meets the constraint while it
//! repeated another that the floor weights score better (`lex-delay-hard` seed 0: the optimum
//! in 240 episodes, one hazard step in 117, the greedy route in none), or where the stand-ins'
//! return under the floor weights still rises while their safety falls (a policy drifting, seed
//! 3), `G` is not yet what the floor prefers. Any rate from the safe optimum to a behaviour is
//! at most `w*`, so, where `S` is not itself unfinished (not converged, not still improving),
//! the estimate `L` is a lower bound: the run says so, the interval's upper end is at least
//! the hold's weight `U` (fresh networks trained at it met the constraint, which a learner
//! converged at a weight below `w*` would not), and the weight is `min(U, 3·L)` — above `w*`
//! wherever `w* < 3·L`, and never above `3·max(w*, floor)` since `L ≤ w*`.
//!
//! **A drifting probe runs as long again** (`lppo.extend_drifting_probe`, default). The
//! signs above read a probe that had not finished at the settle, when nothing is left to do
//! but report a lower bound. At the probe's end the rule can see it too: a probe still between
//! behaviours (most of its window's episodes repeat another's return vector, so outcomes are
//! behaviours, and none holds half of them, the share test of `lppo.outcome_rate`) whose return under the floor weights still rises while a higher
//! priority's falls ([`measure::rising`] over its window's snapshots) is still trading safety
//! for task at the floor's prices, so it has not reached what the floor prefers
//! ([`Controller::probe_drifting`](controller::Controller::probe_drifting)). It then runs as long again on its networks,
//! its window starting afresh (the second half of the longer probe), and the hold, the
//! controller and the settle come `explore_frac` later, out of the final phase — only where
//! `settle_frac + explore_frac < 1`, so a final phase is left (`lex-delay-hard` with a new
//! user's settings: probes at one hazard step, 0.51 `w*`, at 0.2 drive the greedy route by
//! 0.4). A probe settled on one behaviour and drifting slowly away from it is stuck near a
//! local optimum of the floor's objective and is left alone: more time on the same networks
//! did not take it far (default settings, the same toy: seeds 0 and 4 run on to 0.4 ended on
//! the hazard route two steps slow and on one hazard step). Where no outcome repeats
//! (continuous actions, noisy rewards) the trend is as much a policy refining along a
//! continuous front, whose final phase the longer probe would take (`lex-boundary-hard`).
//!
//! **The threshold read off the mean action** (`lppo.mean_action_estimate`, default; on a
//! continuous action space). Exploration noise on a hinge penalty costs safety that no
//! behaviour costs, so sampled returns of a Gaussian learner trade at a rate that is not the
//! behaviours' (`lex-boundary-hard` with a new user's settings: 1.3 `w*`). An env beside the
//! rollout acts on the policy's mean ([`crate::Trainer::set_mean_action_env`]; nothing of it
//! reaches the rollout or the update), and its episodes follow the sampled windows one part
//! per pooled snapshot ([`controller::mean_action`]). The sampled pools do everything they do
//! without the key; at the settle, where the sampled estimate was measured off the two pools,
//! the mean-action episodes of the snapshots chosen for `S` and `G` give the rate, or the floor
//! where `G`'s mean was not less safe than `S`'s, inside the union of both intervals — so the
//! weight argued from its upper end keeps the margin the noisy learner needed — wherever they
//! are a measurement: at least two episodes per batch of the interval, means no worse than
//! their own samples (on rewards concave in the action a mean is at least as good as its
//! samples), an interval that holds its estimate and is disjoint from the sampled rate's (two
//! measurements of one rate that agree say nothing of the noise, and the sampled one has the
//! more episodes) — or, with `lppo.mean_action_narrower` (default), overlaps it but is
//! strictly the narrower: of two consistent measurements the more precise one stands
//! ([`controller::narrower_measurement`]; a sampled rate read off two chosen parts has a
//! t-quantile of 12.7 on top of the samples' noise). With `lppo.mean_action_dominant_floor`
//! (default) a `G` mean as safe as `S`'s mean and samples within the slack and earning at
//! least their task return is the floor even where a mean earns less task than its own
//! samples: the floor needs no mean to copy its samples, only a probe mean no worse than
//! each of `S`'s behaviours, and the Jensen argument fails at the action's lower bound, where
//! the clip is convex. With `lppo.mean_action_preferred_floor` (default) an `S` mean that the
//! probe's own objective at the floor weights scores above `G`'s mean and samples is the floor
//! even where `G`'s mean is no copy of its samples or `S`'s mean earns less task than its
//! samples: the probe had not found what the floor prefers. With
//! `lppo.mean_action_slow_s_bound` (default) an `S` mean that earns less task than its samples
//! still gives the rate where that rate is below the sampled one: a slower `S` only steepens
//! it. With `lppo.mean_action_few_episodes_floor` (default) the means' floor stands on fewer
//! than 10 episodes a pool where it holds beyond the standard errors. Elsewhere the sampled
//! estimate stands,
//! and the report says which was used.
//!
//! The pools are measurements of one behaviour each, not of a run's history: `G` is pooled
//! from the probe's snapshots whose return under the floor weights reaches the best one's
//! (within error bars and a slack of `tolerance` times their spread) — a probe that
//! collapses for a few rollouts is left out, which would otherwise make `G` look less safe
//! *and* slower and the rate too shallow (`lex-grid-hard`: 4.9 instead of 10) — and `S`
//! from the constraint-meeting snapshots whose lowest-priority return reaches the best
//! one's: the cheapest safe behaviour, not a safe policy still wandering (which makes the
//! rate too steep) nor one that flipped to the greedy route under a weight below `w*`.
//! The slack `ε_j` is fixed once the controller starts, so a policy collapsing under it
//! does not loosen its constraint.
//!
//! Why a controller *and* a rate: the weight at which the constraint just holds is the
//! exchange rate of the trade-off at the optimum, so the controller brings `S` to the
//! cheapest safe behaviour (a policy held at a high weight over-insures: on a speed limit it
//! drives well below it, and its rate to `G` would be too steep); but a policy that has
//! settled on a safe route keeps it as its weight falls, so the controller alone cannot see
//! a competing route and its weight would fall to the floor. The rate between the two
//! measured policies sees exactly that competitor. It is exact on a front that is a segment
//! (two routes and their mixtures, or a linear penalty) and a lower bound where the front
//! is curved; the controller's own estimate (the geometric mean of its weights over its
//! second half) is reported beside it as a cross-check.
//!
//! * **Evidence.** The episodes that finish in one rollout were collected by (nearly) one
//!   policy; their mean return vector and its standard error ([`measure::Snapshot`]) are a measurement
//!   of that policy, not of one lucky or unlucky episode.
//! * **Constraint.** `best_j` is the best lower confidence bound `mean − z·se` of objective
//!   `j` over the snapshots so far (for `j > 0`, over those that met the constraints above
//!   `j`); `ε_j` is `tolerance` times the spread of objective `j`'s snapshot means. The error
//!   `e_j = ((best_j − ε_j) − (mean_j + z·se_j)) / ε_j`, clipped to ±1, is positive when the
//!   current policy is significantly below the constraint.
//! * **Controller.** The weight `w_j` (relative to the lowest priority) moves in log space,
//!   PID-style (Stooke et al. 2020): `I_j += η e_j`, `log w_j = I_j + k_p e_j + k_d Δe_j`,
//!   never below `log floor_j` (the integral is clamped there too, against wind-up). Working
//!   in log space makes one gain fit thresholds of 0.1 and of 10.
//! * **Estimate.** The Lagrangian settles where the policy just meets the constraint, and the
//!   weight there is the exchange rate of the trade-off at the optimum — `w*`, whether the
//!   front is a segment (mixtures of two routes) or a curve. At `settle_frac` the estimate
//!   `ŵ_j` is the geometric mean of the weights over the second half of the controller's
//!   run, with a t-interval `[ŵ_lo, ŵ_hi]` from batch means (five consecutive batches), and
//!   the weight is fixed at `max(floor_j, (1 + margin)·ŵ_hi)` so the policy settles on the
//!   optimum.

pub mod controller;
pub mod measure;

use crate::lagrange::settings::{warmup_factor, LppoConfig};

use super::probe::Probe;
use super::{Coefficients, Estimate, Evidence, Moment, Rule, SavedMultipliers};
use controller::mean_action::{MeanActionPools, Measurement};
use controller::{Controller, Phase};

/// The controller's settings (from [`LppoConfig`]); `eta` is the update's scheduled `η_t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains {
    pub eta: f64,
    pub kp: f64,
    pub kd: f64,
    pub tolerance: f64,
    pub z: f64,
    pub margin: f64,
    pub settle_margin: f64,
    /// `lppo.interval_from_batches`.
    pub batch_interval: bool,
    /// `lppo.runaway_restart`.
    pub runaway: bool,
    /// `lppo.task_avoiding_check`.
    pub avoiding: bool,
    /// `lppo.unsettled_interval`.
    pub unsettled: bool,
    /// With `lppo.hold_while_dominated`: the latest progress at which a held policy that the
    /// probe dominates is held on (`settle_frac − hold_frac`: the controller keeps `hold_frac`
    /// of training); `−∞` without the key.
    pub hold_on_until: f64,
    /// `lppo.no_restart_when_dominated`.
    pub no_restart_dominated: bool,
    /// `lppo.report_unconverged`.
    pub report_unconverged: bool,
    /// `lppo.outcome_rate`.
    pub outcomes: bool,
    /// `lppo.unfinished_probe_bound`.
    pub probe_bound: bool,
    /// `lppo.noise_margin`.
    pub noise_margin: bool,
    /// `lppo.hold_while_no_better`.
    pub hold_no_better: bool,
    /// `lppo.mean_action_narrower`.
    pub mean_narrower: bool,
    /// `lppo.mean_action_dominant_floor`.
    pub dominant_floor: bool,
    /// `lppo.mean_action_preferred_floor`.
    pub preferred_floor: bool,
    /// `lppo.mean_action_slow_s_bound`.
    pub slow_s_bound: bool,
    /// `lppo.mean_action_few_episodes_floor`.
    pub few_episodes_floor: bool,
}

/// The constraint rule: its settings and its controller.
#[derive(Clone, Debug, PartialEq)]
pub struct Constraint {
    probe: Probe,
    hold_frac: f64,
    settle_frac: f64,
    restart_boost: f64,
    /// The coefficient warm-up (`[warmup]`): the weights hold until it is over.
    warmup_hold: f64,
    warmup_ramp: f64,
    /// The gains but `eta`, which is the update's.
    gains: Gains,
    /// Measure on discounted returns (`lppo.discounted_estimate`).
    discounted: bool,
    /// `lppo.extend_drifting_probe`, and how much longer the probe ran (0, or `explore_frac`
    /// once a drifting probe was extended; saved in checkpoints): every later phase comes that
    /// much later.
    extend_drifting_probe: bool,
    probe_extension: f64,
    /// `lppo.floored_from_probe`.
    floored_from_probe: bool,
    controller: Controller,
    /// `lppo.mean_action_estimate`: the mean-action episodes beside the sampled pools.
    mean_action: MeanActionPools,
}

impl Constraint {
    /// Where in training the controller is at `progress` (see the module doc). The weights
    /// hold at their start during any coefficient warm-up (while the actor ignores the higher
    /// priorities, `best J_j` is not measured) and for `hold_frac` after it, move until
    /// `settle_frac`, then stay at the estimate.
    fn phase(&self, progress: f64, floor: &[f64]) -> Phase {
        let warm = warmup_factor(self.warmup_hold, self.warmup_ramp, progress) >= 1.0;
        let warmup_end = self.warmup_hold + self.warmup_ramp;
        let probe_end = if self.probe.runs() {
            self.probe.explore_frac + self.probe_extension
        } else {
            0.0
        };
        let settle_frac = self.settle_at();
        // A second restart (the held policy had learned what the floor prefers) starts the
        // hold again.
        let hold_start = probe_end
            .max(warmup_end)
            .max(self.controller.retried_at().unwrap_or(0.0));
        let hold_end = hold_start + self.hold_frac;
        // The constrained policy S is pooled over the second half of hold and control.
        let pooling = warm && progress >= (hold_start + settle_frac) / 2.0;
        // The probe measures what the floor weights prefer: the actor learns at them once any
        // warm-up is over, and throughout when every floor is 0 (the warm-up scales 0 to 0).
        let at_floor = warm || floor.iter().all(|&f| f == 0.0);
        if progress < probe_end {
            Phase::Probe {
                pooling: at_floor && progress >= probe_end / 2.0,
            }
        } else if progress >= settle_frac {
            Phase::Settled
        } else if progress < hold_end {
            Phase::Hold {
                measuring: warm,
                pooling,
            }
        } else {
            Phase::Control {
                pooling,
                // Room for a second hold and a controller after it.
                can_retry: self.probe.restarts()
                    && progress + 2.0 * self.hold_frac <= settle_frac,
                boost: self.restart_boost,
            }
        }
    }

    /// Where the weights settle: `settle_frac`, later by the probe's extension.
    fn settle_at(&self) -> f64 {
        self.settle_frac + self.probe_extension
    }

    /// With `lppo.extend_drifting_probe`, on the update that would end the probe (from
    /// `before` to `after`): where the probe is still drifting towards a less safe behaviour
    /// ([`Controller::probe_drifting`]) and a final phase is left after a settle
    /// `explore_frac` later, the probe runs as long again on its networks, its window starts
    /// afresh, and every later phase comes `explore_frac` later. Whether it did.
    fn extend_drifting_probe(&mut self, floor: &[f64], before: f64, after: f64) -> bool {
        let end = self.probe.explore_frac;
        let extends = self.extend_drifting_probe
            && self.probe.runs()
            && self.probe_extension == 0.0
            && before < end
            && after >= end
            && self.settle_frac + end < 1.0
            && self.controller.probe_drifting(floor, self.gains);
        if extends {
            self.probe_extension = end;
            self.controller.restart_probe_window();
        }
        extends
    }
}

impl Constraint {
    /// The returns the policies are measured on: discounted from each episode's first step
    /// (the objective PPO optimises), without the episodes whose sums are unknown; or
    /// undiscounted without `lppo.discounted_estimate`.
    fn measured(&self, undiscounted: &[Vec<f64>], discounted: &[Vec<f64>]) -> Vec<Vec<f64>> {
        if self.discounted {
            discounted
                .iter()
                .filter(|r| r.iter().all(|x| x.is_finite()))
                .cloned()
                .collect()
        } else {
            undiscounted.to_vec()
        }
    }
}

impl Rule for Constraint {
    fn check(cfg: &LppoConfig) -> Result<(), String> {
        if cfg.tolerance <= 0.0 {
            return Err("lppo.tolerance must be > 0 for signal = \"constraint\"".into());
        }
        if cfg.explore_frac <= 0.0 {
            return Err(
                "signal = \"constraint\" with lppo.explore_frac = 0: the rule needs its probe at the floor (explore_frac > 0); without it it never measures the probe policy and its weight is always the floor".into(),
            );
        }
        if cfg.settle_frac + 1e-12 < cfg.explore_frac + cfg.hold_frac {
            return Err(format!(
                "lppo.settle_frac = {} must be at least lppo.explore_frac + lppo.hold_frac = {} (probe, then hold, then any controller, then settle)",
                cfg.settle_frac,
                cfg.explore_frac + cfg.hold_frac
            ));
        }
        Ok(())
    }

    /// The probe runs at the floor; the hold starts at `lambda_init`'s weights.
    fn new(cfg: &LppoConfig, coefficients: &mut Coefficients) -> Self {
        let probe = Probe::new(cfg);
        let start = coefficients.weights();
        if probe.runs() {
            coefficients.lower_to_floor();
        }
        Constraint {
            probe,
            hold_frac: cfg.hold_frac,
            settle_frac: cfg.settle_frac,
            restart_boost: cfg.restart_boost,
            warmup_hold: cfg.warmup_hold,
            warmup_ramp: cfg.warmup_ramp,
            gains: Gains {
                eta: cfg.eta,
                kp: cfg.kp,
                kd: cfg.kd,
                tolerance: cfg.tolerance,
                z: cfg.z,
                margin: cfg.margin,
                settle_margin: cfg.settle_margin,
                batch_interval: cfg.interval_from_batches,
                runaway: cfg.runaway_restart,
                avoiding: cfg.task_avoiding_check,
                unsettled: cfg.unsettled_interval,
                hold_on_until: if cfg.hold_while_dominated {
                    cfg.settle_frac - cfg.hold_frac
                } else {
                    f64::NEG_INFINITY
                },
                no_restart_dominated: cfg.no_restart_when_dominated,
                report_unconverged: cfg.report_unconverged,
                outcomes: cfg.outcome_rate,
                probe_bound: cfg.unfinished_probe_bound,
                noise_margin: cfg.noise_margin,
                hold_no_better: cfg.hold_while_no_better,
                mean_narrower: cfg.mean_action_narrower,
                dominant_floor: cfg.mean_action_dominant_floor,
                preferred_floor: cfg.mean_action_preferred_floor,
                slow_s_bound: cfg.mean_action_slow_s_bound,
                few_episodes_floor: cfg.mean_action_few_episodes_floor,
            },
            discounted: cfg.discounted_estimate,
            extend_drifting_probe: cfg.extend_drifting_probe,
            probe_extension: 0.0,
            floored_from_probe: cfg.floored_from_probe && probe.restarts(),
            controller: Controller::new(&coefficients.weights(), &start),
            mean_action: MeanActionPools::default(),
        }
    }

    /// One controller step on this rollout's episodes; returns the constraint errors.
    fn update(&mut self, c: &mut Coefficients, evidence: &Evidence, now: Moment) -> Vec<f64> {
        let floor = c.floor();
        let phase = self.phase(now.progress, &floor);
        let gains = Gains {
            eta: now.eta,
            hold_on_until: self.gains.hold_on_until + self.probe_extension,
            ..self.gains
        };
        let returns = self.measured(&evidence.episode_returns, &evidence.episode_discounted_returns);
        let (before, settled) = (self.controller.pooled_parts(), self.controller.estimates().is_some());
        let step = self
            .controller
            .step(&returns, phase, &floor, gains, now.progress);
        let mut weights = step.weights;
        // With `lppo.mean_action_estimate` on a continuous action space: the mean-action
        // episodes follow the sampled windows, and are read at the settle.
        if let Some(mean) = &evidence.mean_action_returns {
            let mean = self.measured(&mean.undiscounted, &mean.discounted);
            self.controller
                .follow_mean_action(&mut self.mean_action, before, &mean);
            if !settled && self.controller.estimates().is_some() {
                self.controller
                    .settle_on_mean_action(&mut self.mean_action, &floor, gains);
                weights = self.controller.weights();
            }
        }
        c.set_weights(&weights);
        step.errors
    }

    /// At the probe's end (with `restart`), and when the controller asks for it (a second
    /// hold, or a fresh learner at the floor after it). The weights need no move: the
    /// controller's schedule sets them.
    /// A drifting probe that runs on keeps its networks; the restart comes at its new end.
    fn restart(&mut self, c: &mut Coefficients, before: f64, after: f64) -> bool {
        if self.extend_drifting_probe(&c.floor(), before, after) {
            return self.controller.take_restart_request();
        }
        let end = self.probe.explore_frac + self.probe_extension;
        let probe_ends = self.probe.restarts() && before < end && after >= end;
        probe_ends || self.controller.take_restart_request()
    }

    /// With `lppo.floored_from_probe`: on the update that ends the probe (its networks then
    /// restart), a longer probe's at its new end.
    fn keeps_probe(&self, before: f64, after: f64) -> bool {
        let end = self.probe.explore_frac + self.probe_extension;
        self.floored_from_probe && before < end && after >= end
    }

    fn floored_from_probe(&self) -> bool {
        self.floored_from_probe
    }

    /// The weights are fixed from `settle_frac` on (later by the probe's extension).
    fn settles_at(&self) -> Option<f64> {
        Some(self.settle_at())
    }

    fn settled(&self) -> bool {
        self.controller.estimates().is_some()
    }

    fn fresh_at_settle(&self) -> bool {
        self.controller.fresh_at_settle()
    }

    fn stood_in(&self) -> bool {
        self.controller.stood_in()
    }

    fn unconverged(&self) -> bool {
        self.controller.unconverged()
    }

    fn lower_bound(&self) -> bool {
        self.controller.lower_bound()
    }

    fn unfinished_at_settle(&self) -> bool {
        self.controller.unfinished_at_settle()
    }

    /// The probe's restart (with `restart`; later by its extension), or the second restart.
    fn networks_started_at(&self) -> f64 {
        let probe_end = if self.probe.restarts() {
            self.probe.explore_frac + self.probe_extension
        } else {
            0.0
        };
        probe_end.max(self.controller.retried_at().unwrap_or(0.0))
    }

    fn measured_on(&self) -> Option<(Measurement, Option<String>)> {
        self.mean_action
            .measured_on
            .map(|m| (m, self.mean_action.sampled_because.clone()))
    }

    fn measures_discounted(&self) -> bool {
        self.discounted
    }

    /// Once settled, the exchange rate with its interval; before, the current weight.
    fn estimates(&self, c: &Coefficients) -> Vec<Estimate> {
        match self.controller.estimates() {
            Some(e) => e.to_vec(),
            None => c.weights().into_iter().map(Estimate::point).collect(),
        }
    }

    fn cross_check(&self) -> Option<Vec<Estimate>> {
        self.controller
            .controller_estimates()
            .map(<[Estimate]>::to_vec)
    }

    fn save(&self, saved: &mut SavedMultipliers) {
        saved.controller = Some(self.controller.clone());
        saved.probe_extension = self.probe_extension;
        saved.mean_action = self.mean_action.active.then(|| self.mean_action.clone());
    }

    fn restore(&mut self, saved: &SavedMultipliers) -> Result<(), String> {
        self.controller = saved
            .controller
            .clone()
            .ok_or("the checkpoint's multipliers have no controller (not a constraint-rule run)")?;
        self.probe_extension = saved.probe_extension;
        self.mean_action = saved.mean_action.clone().unwrap_or_default();
        Ok(())
    }
}

/// Helpers of the controller's and the statistics' tests.
#[cfg(test)]
mod test_support {
    use super::Gains;

    pub fn gains() -> Gains {
        Gains {
            eta: 0.1,
            kp: 0.0,
            kd: 0.0,
            tolerance: 0.05,
            z: 2.0,
            margin: 0.2,
            settle_margin: 0.5,
            batch_interval: false,
            runaway: false,
            avoiding: false,
            unsettled: false,
            hold_on_until: f64::NEG_INFINITY,
            no_restart_dominated: false,
            report_unconverged: false,
            outcomes: false,
            probe_bound: false,
            noise_margin: false,
            hold_no_better: false,
            mean_narrower: false,
            dominant_floor: false,
            preferred_floor: false,
            slow_s_bound: false,
            few_episodes_floor: false,
        }
    }

    /// Two episodes whose mean is `mean` and whose standard error is `se` (per objective).
    pub fn episodes(mean: &[f64], se: &[f64]) -> Vec<Vec<f64>> {
        let lo = mean.iter().zip(se).map(|(m, s)| m - s).collect();
        let hi = mean.iter().zip(se).map(|(m, s)| m + s).collect();
        vec![lo, hi]
    }
}

#[cfg(test)]
mod tests;
