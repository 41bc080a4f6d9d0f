//! Safety Embedding end to end (docs/design.md §5): LPPO over seeds gives the weights, PPO on the
//! scalarised source and generalisation envs checks them, Approximate Embedding's search is
//! the baseline, and a report (Markdown, HTML, JSON, figures) shows it all.
//!
//! * [`experiment`] — the experiment config and the run configs it expands into.
//! * [`stage`] — one training stage with reuse/resume keyed on its resolved config.
//! * [`eval_stage`] — one evaluation stage (a `[transfer]` evaluation) with reuse keyed on the
//!   env, its settings and the policy.
//! * [`schedule`] — a pool of jobs with dependencies that keeps every core busy.
//! * [`executor`] — where a stage job (train this run config into this directory) runs, and
//!   the context jobs run in.
//! * [`embedding`] — the weights the LPPO runs give, averaged over seeds.
//! * [`pipeline`] — `embed`: SE.   * [`approx`] — `approx`: AE, by [`search`], a k-ary search.
//! * [`export`] — `reward.json`.   * [`sweep`] — `sweep`: a [`grid`] of `train` or `embed`
//!   runs and one results table.
//! * [`transfer`] — `[transfer]`: the finished policies evaluated (and fine-tuned) on further
//!   envs, e.g. real MetaDrive.
//! * [`baselines`] — `[baselines]`: PPO on the task alone and PPO-Lagrangian beside SE.
//! * [`evaluation`] — policy tables and the safety-equivalence rule.
//! * [`model`] — what `report.json` holds.   * [`report`] — Markdown, HTML and figures.
//!
//! The stages' bodies ([`stage`], [`eval_stage`]) sit below [`executor`], which runs them, and
//! the planners ([`pipeline`], [`approx`], [`transfer`], [`baselines`], [`sweep`]) above it:
//! no module of the three layers uses one of a layer above its own.

pub mod approx;
pub mod baselines;
pub mod embedding;
pub mod eval_stage;
pub mod evaluation;
pub mod executor;
pub mod experiment;
pub mod export;
pub mod grid;
pub mod model;
pub mod pipeline;
pub mod report;
pub mod schedule;
pub mod search;
pub mod stage;
pub mod sweep;
pub mod transfer;
