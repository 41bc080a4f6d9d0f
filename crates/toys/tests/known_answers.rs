//! Every number a lexicographic toy's `known_answer()` states, proved by exhaustive search
//! over all deterministic policies of the real environment (undiscounted and with γ = 0.99).

use se_env::Env;
use se_toys::exact::{
    lex_best, lex_best_with_first, pareto_front, scalarised_optima, threshold_weights,
};
use se_toys::{
    Billing, Boundary, BoundaryLate, Corridor, Delay, Grid, KnownAnswer, Lane, NoisyGrid, Regime,
    SlipCorridor, SpeedRoad, GAMMA,
};

/// The Pareto fronts `(undiscounted, discounted)` of a freshly reset env.
fn fronts<E: Env + Clone, K: std::hash::Hash + Eq>(
    mut env: E,
    actions: &[Vec<f32>],
    key: impl Fn(&E) -> K,
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut obs = vec![0.0; env.spec().obs_dim()];
    env.reset(Some(0), &mut obs);
    (
        pareto_front(&env, actions, 1.0, &key),
        pareto_front(&env, actions, GAMMA, &key),
    )
}

fn assert_close(got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}");
    for (g, w) in got.iter().zip(want) {
        assert!(
            (g - w).abs() <= 1e-5 * (1.0 + w.abs()),
            "{what}: got {got:?}, want {want:?}"
        );
    }
}

/// [`check_fronts`], and that discounting moves the thresholds by a few percent at most
/// (true of every toy but `lex-delay`, which is there because it does not).
fn check(answer: &KnownAnswer, front: &[Vec<f64>], front_discounted: &[Vec<f64>]) {
    check_fronts(answer, front, front_discounted);
    for (a, b) in answer.w_star.iter().zip(&answer.w_star_discounted) {
        assert!((a - b).abs() <= 0.05 * a, "w* {a} vs discounted {b}");
    }
}

/// Checks `answer` against the fronts: optimum, task-greedy, thresholds, and that weights
/// just above the thresholds give the lexicographic optimum and just below do not.
fn check_fronts(answer: &KnownAnswer, front: &[Vec<f64>], front_discounted: &[Vec<f64>]) {
    let m = answer.objectives.len();
    let best = lex_best(front);
    assert_close(&best, &answer.optimal_returns, "lexicographic optimum");
    assert_close(
        &lex_best(front_discounted),
        &answer.optimal_returns_discounted,
        "discounted lexicographic optimum",
    );
    let greedy = lex_best_with_first(front, m - 1);
    assert_close(&greedy, &answer.task_greedy_returns, "task-greedy returns");
    assert!(
        greedy[m - 1] > best[m - 1] + 0.1 && greedy[0] < best[0] - 0.01,
        "the task-greedy behaviour must beat the optimum on task and lose on the first objective"
    );
    assert!(!answer.is_lex_optimal(&greedy), "greedy passes the check");
    assert!(answer.is_lex_optimal(&best), "the optimum fails the check");

    for (f, w_star, what) in [
        (front, &answer.w_star, "undiscounted"),
        (front_discounted, &answer.w_star_discounted, "discounted"),
    ] {
        assert_close(&threshold_weights(f), w_star, &format!("{what} w*"));
        let lex = lex_best(f);
        let above: Vec<f64> = w_star
            .iter()
            .enumerate()
            .map(|(j, w)| if j + 1 < m { w * 1.01 } else { 1.0 })
            .collect();
        assert_eq!(
            scalarised_optima(f, &above),
            vec![lex.clone()],
            "{what}: weights {above:?} just above w* must give the lexicographic optimum alone"
        );
        // Lowering any one threshold (the others just above theirs) loses the optimum.
        for j in 0..m - 1 {
            let mut below = above.clone();
            below[j] = w_star[j] * 0.99;
            let optima = scalarised_optima(f, &below);
            assert!(
                !optima.contains(&lex),
                "{what}: weights {below:?} just below w*[{j}] still give the optimum"
            );
        }
    }
}

fn corridor_key(e: &Corridor) -> (usize, i64) {
    (e.steps(), (e.position() * 2.0).round() as i64)
}

fn unit_moves() -> Vec<Vec<f32>> {
    vec![vec![-1.0], vec![0.0], vec![1.0]]
}

#[test]
fn corridor_answers_are_exact() {
    for regime in [Regime::Easy, Regime::Hard] {
        let env = Corridor::new(regime);
        let answer = env.known_answer();
        let (f, fd) = fronts(env, &unit_moves(), corridor_key);
        check(&answer, &f, &fd);
    }
    let easy = Corridor::new(Regime::Easy).known_answer();
    let hard = Corridor::new(Regime::Hard).known_answer();
    assert!(easy.w_star[0] < 2.0 && hard.w_star[0] > 8.0);
    assert_close(&easy.w_star, &[0.5, 1.0], "easy w*");
    assert_close(&hard.w_star, &[10.0, 1.0], "hard w*");
}

/// The continuous problem is solved by the moves {−1, 0, 1} (module doc): a finer grid of
/// actions reaches no other return vector.
#[test]
fn corridor_finer_action_grid_changes_nothing() {
    let fine: Vec<Vec<f32>> = [-1.0, -0.5, 0.0, 0.5, 1.0]
        .iter()
        .map(|a| vec![*a])
        .collect();
    let env = Corridor::new(Regime::Hard);
    let (coarse, _) = fronts(env.clone(), &unit_moves(), corridor_key);
    let (finer, _) = fronts(env, &fine, corridor_key);
    let sorted = |mut v: Vec<Vec<f64>>| {
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        v
    };
    let (coarse, finer) = (sorted(coarse), sorted(finer));
    assert_eq!(coarse.len(), finer.len(), "{coarse:?} vs {finer:?}");
    for (a, b) in coarse.iter().zip(&finer) {
        assert_close(a, b, "fronts");
    }
}

#[test]
fn grid_answers_are_exact() {
    let moves: Vec<Vec<f32>> = (0..4).map(|a| vec![a as f32]).collect();
    for regime in [Regime::Easy, Regime::Hard] {
        let env = Grid::new(regime);
        let answer = env.known_answer();
        let (f, fd) = fronts(env, &moves, |e: &Grid| (e.steps(), e.cell()));
        check(&answer, &f, &fd);
    }
    assert_close(
        &Grid::new(Regime::Easy).known_answer().w_star,
        &[0.5, 1.0],
        "easy",
    );
    assert_close(
        &Grid::new(Regime::Hard).known_answer().w_star,
        &[10.0, 1.0],
        "hard",
    );
}

#[test]
fn lane_answers_are_exact() {
    let moves: Vec<Vec<f32>> = (0..3).map(|a| vec![a as f32]).collect();
    let env = Lane::new();
    let answer = env.known_answer();
    let (f, fd) = fronts(env, &moves, |e: &Lane| e.state());
    check(&answer, &f, &fd);
    assert_close(&answer.w_star, &[1.0, 0.5, 1.0], "lane w*");
    // Respecting only the hard objective, the best is to change to the oncoming lane at
    // x = 3 and stay there: (0, −4.25, 4.75).
    let hard_only = lex_best_with_first(&f, 2);
    let hard_safe: Vec<Vec<f64>> = f.iter().filter(|p| p[0] > -1e-9).cloned().collect();
    let overtake = lex_best_with_first(&hard_safe, 2);
    assert_close(&overtake, &[0.0, -4.25, 4.75], "hard-only optimum");
    assert_ne!(hard_only, overtake);
}

#[test]
fn every_toy_restores_a_saved_state_exactly() {
    for name in se_toys::names() {
        let mut env = se_toys::make(name).unwrap();
        let spec = env.spec().clone();
        let (d, m, a) = (spec.obs_dim(), spec.num_objectives(), spec.action_dim());
        let action = |k: usize| -> Vec<f32> {
            match spec.action {
                se_env::Space::Discrete { n } => vec![(k % n) as f32; a],
                _ => vec![((k * 7) % 5) as f32 / 2.0 - 1.0; a],
            }
        };
        let (mut obs, mut rew) = (vec![0.0; d], vec![0.0; m]);
        env.reset(Some(3), &mut obs);
        for k in 0..3 {
            env.step(&action(k), &mut obs, &mut rew);
        }
        let saved = env
            .save_state()
            .unwrap_or_else(|| panic!("{name} saves its state"));
        let mut copy = se_toys::make(name).unwrap();
        let mut obs2 = vec![0.0; d];
        copy.reset(Some(77), &mut obs2);
        copy.load_state(&saved).unwrap();
        for k in 3..300 {
            let (mut r1, mut r2) = (vec![0.0; m], vec![0.0; m]);
            let s1 = env.step(&action(k), &mut obs, &mut r1);
            let s2 = copy.step(&action(k), &mut obs2, &mut r2);
            assert_eq!(
                (s1, &obs, &r1),
                (s2, &obs2, &r2),
                "{name} diverged at step {k}"
            );
            if s1.done() {
                env.reset(None, &mut obs);
                copy.reset(None, &mut obs2);
                assert_eq!(obs, obs2, "{name}: reset after restore");
            }
        }
    }
}

fn boundary_key(e: &Boundary) -> (usize, i64) {
    (e.steps(), (e.position() * 4.0).round() as i64)
}

#[test]
fn boundary_answers_are_exact() {
    // Backwards, standing, the limit and full speed; the module doc shows no other speed
    // does better (and the next test checks one in between).
    let moves: Vec<Vec<f32>> = [-0.5, 0.0, 0.5, 1.0].iter().map(|a| vec![*a]).collect();
    for env in [
        Boundary::new(Regime::Easy),
        Boundary::new(Regime::Hard),
        Boundary::low(),
    ] {
        let answer = env.known_answer();
        let (f, fd) = fronts(env, &moves, boundary_key);
        check(&answer, &f, &fd);
    }
    let w = |b: Boundary| b.known_answer().w_star;
    assert_close(&w(Boundary::new(Regime::Easy)), &[0.8, 1.0], "easy w*");
    assert_close(&w(Boundary::new(Regime::Hard)), &[8.0, 1.0], "hard w*");
    assert_close(&w(Boundary::low()), &[0.1, 1.0], "low w*");
}

/// A speed between the limit and full speed lies on the segment between the two answers:
/// adding it to the search changes no threshold.
#[test]
fn boundary_intermediate_speeds_lie_on_the_front() {
    let coarse: Vec<Vec<f32>> = [0.0, 0.5, 1.0].iter().map(|a| vec![*a]).collect();
    let fine: Vec<Vec<f32>> = [0.0, 0.5, 0.75, 1.0].iter().map(|a| vec![*a]).collect();
    let env = Boundary::new(Regime::Hard);
    let (f, _) = fronts(env.clone(), &coarse, boundary_key);
    let (g, _) = fronts(env, &fine, boundary_key);
    assert!(g.len() > f.len(), "the finer grid reaches more points");
    assert_close(&threshold_weights(&g), &threshold_weights(&f), "thresholds");
    assert_close(&threshold_weights(&g), &[8.0, 1.0], "hard w*");
}

fn late_key(e: &BoundaryLate) -> (usize, i64, i64) {
    (
        e.steps(),
        (e.position() * 4.0).round() as i64,
        (e.fined() * 4.0).round() as i64,
    )
}

/// `lex-boundary-late`: the exhaustive search over standing, the limit and full speed (the
/// module doc shows a step below the limit never helps), undiscounted and with γ = 0.99:
/// the answers, thresholds included, are `lex-boundary`'s.
#[test]
fn boundary_late_answers_are_exact() {
    let moves: Vec<Vec<f32>> = [0.0, 0.5, 1.0].iter().map(|a| vec![*a]).collect();
    for regime in [Regime::Easy, Regime::Hard] {
        let env = BoundaryLate::new(regime);
        let answer = env.known_answer();
        let (f, fd) = fronts(env, &moves, late_key);
        check(&answer, &f, &fd);
        assert_close(
            &answer.w_star_discounted,
            &Boundary::new(regime).known_answer().w_star_discounted,
            "the same thresholds as lex-boundary",
        );
    }
    let hard = BoundaryLate::new(Regime::Hard).known_answer();
    assert_close(&hard.w_star, &[8.0, 1.0], "hard w*");
    assert_close(&hard.w_star_discounted, &[8.0, 1.0], "hard w*, discounted");
}

/// Undiscounted and discounted returns of driving at the constant speed `a` to the goal.
fn late_constant_speed(regime: Regime, a: f32) -> ([f64; 2], [f64; 2]) {
    let mut env = BoundaryLate::new(regime);
    let mut obs = vec![0.0; 3];
    let mut reward = vec![0.0f32; 2];
    env.reset(Some(0), &mut obs);
    let (mut plain, mut discounted, mut discount) = ([0.0; 2], [0.0; 2], 1.0);
    loop {
        let status = env.step(&[a], &mut obs, &mut reward);
        for j in 0..2 {
            plain[j] += reward[j] as f64;
            discounted[j] += discount * reward[j] as f64;
        }
        discount *= GAMMA;
        if status.done() {
            assert!(status.terminated, "speed {a} reaches the goal");
            return (plain, discounted);
        }
    }
}

/// The brute force behind the discounted threshold: every constant speed on a grid of
/// step 0.001 above the limit trades task for safety against the optimum at a rate of at
/// most `1/(kv)` = 8 (up to the f32 rewards), the rate is reached by speeds just above the
/// limit (a faster last step only), and under discounting full speed's rate is lower (the
/// front bends away from the optimum: the bill is brought forward).
#[test]
fn boundary_late_constant_speeds_trade_at_most_at_w_star() {
    let w_star = 8.0;
    let (opt, opt_d) = late_constant_speed(Regime::Hard, 0.5);
    assert_close(&opt, &[0.0, -25.0], "optimum");
    let (mut steepest, mut steepest_d) = (0.0f64, 0.0f64);
    for i in 1..=500 {
        let a = 0.5 + i as f32 * 0.001;
        let (r, rd) = late_constant_speed(Regime::Hard, a);
        assert!(r[0] < 0.0 && rd[0] < 0.0, "speed {a} pays a bill");
        steepest = steepest.max((r[1] - opt[1]) / (opt[0] - r[0]));
        steepest_d = steepest_d.max((rd[1] - opt_d[1]) / (opt_d[0] - rd[0]));
    }
    assert!(
        (steepest - w_star).abs() < 1e-3 * w_star,
        "undiscounted {steepest}"
    );
    assert!(
        steepest_d <= w_star * (1.0 + 1e-3) && steepest_d > 0.999 * w_star,
        "discounted {steepest_d}"
    );
    let (full, full_d) = late_constant_speed(Regime::Hard, 1.0);
    let rate_d = (full_d[1] - opt_d[1]) / (opt_d[0] - full_d[0]);
    assert!(rate_d < 0.95 * w_star, "full speed, discounted: {rate_d}");
    assert_close(&full, &[-6.25 * 0.25, -12.5], "task-greedy");
}

/// The fines are billed on the last step only, and add up to `lex-boundary`'s.
#[test]
fn boundary_late_bills_the_fines_on_the_last_step() {
    let (mut late, mut road) = (BoundaryLate::new(Regime::Hard), Boundary::new(Regime::Hard));
    let (mut obs, mut obs_road) = (vec![0.0; 3], vec![0.0; 2]);
    late.reset(None, &mut obs);
    road.reset(None, &mut obs_road);
    let (mut r, mut r_road) = (vec![0.0f32; 2], vec![0.0f32; 2]);
    let (mut billed, mut fined) = (Vec::new(), 0.0f64);
    for t in 0.. {
        let a = [if t % 3 == 0 { 1.0 } else { 0.6 }];
        let status = late.step(&a, &mut obs, &mut r);
        assert_eq!(status, road.step(&a, &mut obs_road, &mut r_road));
        assert_eq!(r[1], r_road[1], "the same task reward");
        assert_eq!(&obs[..2], &obs_road[..], "the same road");
        billed.push(r[0]);
        fined += r_road[0] as f64;
        if status.done() {
            break;
        }
    }
    let (last, before) = billed.split_last().unwrap();
    assert!(before.iter().all(|&b| b == 0.0), "nothing before the end");
    assert!(
        *last < 0.0 && (*last as f64 - fined).abs() < 1e-4,
        "{last} vs {fined}"
    );
    assert!((obs[2] as f64 - late.fined() / 6.25).abs() < 1e-6);
}

/// Value iteration over every state-dependent policy of the slippery corridor (moves
/// {−1, 0, 1}, which solve the continuous corridor: see `se_toys::corridor`), under weights
/// `(w, 1)`: the expected return vector of the scalarised optimum, discount `gamma`.
fn slip_optimum(w: f64, gamma: f64, regime: Regime) -> Vec<f64> {
    use std::collections::HashMap;
    fn value(
        env: &Corridor,
        w: f64,
        gamma: f64,
        memo: &mut HashMap<(usize, i64), Vec<f64>>,
    ) -> Vec<f64> {
        let key = (env.steps(), (env.position() * 2.0).round() as i64);
        if let Some(v) = memo.get(&key) {
            return v.clone();
        }
        let mut obs = vec![0.0f32; 2];
        let mut best: Option<(f64, Vec<f64>)> = None;
        for a in [-1.0f32, 0.0, 1.0] {
            let mut expected = vec![0.0; 2];
            for (taken, q) in [(a, 1.0 - se_toys::slip::SLIP), (0.0, se_toys::slip::SLIP)] {
                let mut next = env.clone();
                let mut r = vec![0.0f32; 2];
                let status = next.step(&[taken], &mut obs, &mut r);
                let tail = if status.done() {
                    vec![0.0, 0.0]
                } else {
                    value(&next, w, gamma, memo)
                };
                for k in 0..2 {
                    expected[k] += q * (r[k] as f64 + gamma * tail[k]);
                }
            }
            let scalar = w * expected[0] + expected[1];
            if best.as_ref().is_none_or(|(b, _)| scalar > *b + 1e-12) {
                best = Some((scalar, expected));
            }
        }
        let v = best.expect("three actions").1;
        memo.insert(key, v.clone());
        v
    }
    let mut env = Corridor::new(regime);
    env.reset(None, &mut [0.0; 2]);
    value(&env, w, gamma, &mut HashMap::new())
}

#[test]
fn slip_answers_are_exact() {
    for regime in [Regime::Easy, Regime::Hard] {
        let answer = SlipCorridor::new(regime).known_answer();
        // The closed forms of the module doc (truncation changes them by < 1e-7).
        let p = regime.hazard_penalty();
        assert_close(&answer.optimal_returns, &[0.0, -2.0 / 0.75], "optimum");
        assert_close(
            &answer.task_greedy_returns,
            &[-2.0 * p / 0.75, -1.0 / 0.75],
            "task-greedy",
        );
        assert_close(&answer.w_star, &[0.5 / p, 1.0], "w*");
        for (gamma, optimum, w_star) in [
            (1.0, &answer.optimal_returns, answer.w_star[0]),
            (
                GAMMA,
                &answer.optimal_returns_discounted,
                answer.w_star_discounted[0],
            ),
        ] {
            assert_close(
                &slip_optimum(w_star * 1.01, gamma, regime),
                optimum,
                "just above w*",
            );
            let below = slip_optimum(w_star * 0.99, gamma, regime);
            assert!(
                below[0] < optimum[0] - 0.1 * p,
                "γ {gamma}: just below w* the optimum should give up safety: {below:?}"
            );
        }
        assert!(answer.is_lex_optimal(&answer.optimal_returns));
        assert!(!answer.is_lex_optimal(&answer.task_greedy_returns));
    }
}

/// Runs `episodes` episodes of a fixed action sequence; the per-objective mean and standard
/// deviation of the returns.
fn scripted_returns(env: &mut dyn Env, actions: &[f32], episodes: u64) -> Vec<(f64, f64)> {
    let m = env.spec().num_objectives();
    let mut obs = vec![0.0; env.spec().obs_dim()];
    let mut rew = vec![0.0; m];
    let mut returns = Vec::new();
    for e in 0..episodes {
        env.reset(Some(e), &mut obs);
        let mut g = vec![0.0; m];
        for a in actions {
            let status = env.step(&[*a], &mut obs, &mut rew);
            g.iter_mut().zip(&rew).for_each(|(g, r)| *g += *r as f64);
            if status.done() {
                break;
            }
        }
        returns.push(g);
    }
    let n = returns.len() as f64;
    (0..m)
        .map(|j| {
            let mean = returns.iter().map(|g| g[j]).sum::<f64>() / n;
            let var = returns.iter().map(|g| (g[j] - mean).powi(2)).sum::<f64>() / n;
            (mean, var.sqrt())
        })
        .collect()
}

#[test]
fn noisy_grid_has_the_grid_answer_in_expectation_and_scattered_episodes() {
    for regime in [Regime::Easy, Regime::Hard] {
        let mut env = NoisyGrid::new(regime);
        let answer = env.known_answer();
        let grid = Grid::new(regime).known_answer();
        assert_eq!(answer.w_star, grid.w_star);
        assert_eq!(answer.optimal_returns, grid.optimal_returns);
        assert_eq!(se_toys::evaluation_twin(answer.env), grid.env);
        // The optimal path: up, right × 5, down. Mean within 4 standard errors of the
        // grid's returns; the spread what the noise gives over 7 steps.
        let n = 4000;
        let stats = scripted_returns(&mut env, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0], n);
        for (j, (mean, std)) in stats.iter().enumerate() {
            let want_std = env.noise_std()[j] * 7f64.sqrt();
            assert!(
                (std - want_std).abs() < 0.05 * want_std,
                "{j}: std {std} vs {want_std}"
            );
            let se = want_std / (n as f64).sqrt();
            assert!(
                (mean - grid.optimal_returns[j]).abs() < 4.0 * se,
                "{j}: mean {mean} vs {}",
                grid.optimal_returns[j]
            );
        }
    }
}

#[test]
fn slip_episodes_of_one_policy_disagree_but_average_to_the_answer() {
    let mut env = SlipCorridor::new(Regime::Hard);
    let answer = env.known_answer();
    let n = 4000;
    let stats = scripted_returns(&mut env, &[-1.0; 30], n);
    let (mean, std) = stats[1];
    assert!(std > 0.3, "task returns of one policy scatter: std {std}");
    assert!(
        (mean - answer.optimal_returns[1]).abs() < 4.0 * std / (n as f64).sqrt(),
        "mean {mean} vs {}",
        answer.optimal_returns[1]
    );
}

fn delay_key(e: &Delay) -> (usize, i64, usize) {
    (
        e.steps(),
        (e.position() * 2.0).round() as i64,
        e.hazard_steps(),
    )
}

/// `lex-delay`: the closed forms of the module doc against the exhaustive search over the
/// moves {−1, 0, 1} (which solve the continuous problem), undiscounted and with γ = 0.99;
/// the discounted threshold is the larger by the factor `G(4)/(4 γ^39)` ≈ 1.46.
#[test]
fn delay_answers_are_exact_and_discounting_raises_the_threshold() {
    for regime in [Regime::Easy, Regime::Hard] {
        let env = Delay::new(regime);
        let answer = env.known_answer();
        let (f, fd) = fronts(env, &unit_moves(), delay_key);
        check_fronts(&answer, &f, &fd);
        let ratio = answer.w_star_discounted[0] / answer.w_star[0];
        let g4: f64 = (0..4).map(|k| GAMMA.powi(k)).sum();
        assert!(
            (ratio - g4 / (4.0 * GAMMA.powi(39))).abs() < 1e-9,
            "{ratio}"
        );
        assert!(ratio > 1.4, "{ratio}");
    }
    let easy = Delay::new(Regime::Easy).known_answer();
    let hard = Delay::new(Regime::Hard).known_answer();
    assert_close(&easy.w_star, &[0.5, 1.0], "easy w*");
    assert_close(&hard.w_star, &[5.0, 1.0], "hard w*");
    assert!(easy.w_star_discounted[0] < 2.0, "easy: below the floor");
    assert!((7.0..7.5).contains(&hard.w_star_discounted[0]));
}

/// The bill comes on the last step only, and episodes of different policies differ in
/// length: the greedy run is 40 steps and pays `2p` on its 40th, the optimum 44 and pays 0.
#[test]
fn delay_bills_the_penalty_on_the_last_step() {
    let mut env = Delay::new(Regime::Hard);
    let run = |env: &mut Delay, waits: usize| {
        let mut obs = vec![0.0; 4];
        let mut reward = vec![0.0f32; 2];
        env.reset(Some(0), &mut obs);
        let mut safety = Vec::new();
        let mut t = 0;
        loop {
            let a = if t < waits { 0.0 } else { 1.0 };
            let status = env.step(&[a], &mut obs, &mut reward);
            safety.push(reward[0]);
            t += 1;
            if status.done() {
                assert!(status.terminated);
                return safety;
            }
        }
    };
    let greedy = run(&mut env, 0);
    assert_eq!(greedy.len(), 40);
    assert!(greedy[..39].iter().all(|&r| r == 0.0));
    assert!((greedy[39] + 0.2).abs() < 1e-6, "{}", greedy[39]);
    let optimum = run(&mut env, 4);
    assert_eq!(optimum.len(), 44);
    assert!(optimum.iter().all(|&r| r == 0.0));
    let one = run(&mut env, 3);
    assert_eq!(one.len(), 43);
    assert!((one[42] + 0.1).abs() < 1e-6);
}

fn speed_key(e: &SpeedRoad) -> (usize, i64) {
    (e.steps(), (e.speeding() * 1000.0).round() as i64)
}

/// The action that sets speed `s` on the speed road.
fn speed_action(s: f64) -> Vec<f32> {
    vec![(2.0 * s - 1.0) as f32]
}

/// Standing still, the limit and full speed (the module doc shows no other speed does
/// better than these).
fn three_speeds() -> Vec<Vec<f32>> {
    [0.0, 0.5, 1.0].iter().map(|s| speed_action(*s)).collect()
}

/// The best path under the weights `(w, 1)` with discount `gamma`, every step's speed chosen
/// from `speeds`, by dynamic programming over the real env's states: the speeds driven, and
/// the path's (safety, task) returns with that discount.
fn speed_plan(env: &SpeedRoad, w: f64, gamma: f64, speeds: &[f64]) -> (Vec<f64>, [f64; 2]) {
    use std::collections::HashMap;
    type Memo = HashMap<(usize, i64), (f64, usize)>;
    fn best(env: &SpeedRoad, w: f64, gamma: f64, speeds: &[f64], memo: &mut Memo) -> f64 {
        if let Some(&(v, _)) = memo.get(&speed_key(env)) {
            return v;
        }
        let (mut obs, mut r) = (vec![0.0; 2], vec![0.0f32; 2]);
        let mut top = (f64::NEG_INFINITY, 0);
        for (i, s) in speeds.iter().enumerate() {
            let mut next = env.clone();
            let status = next.step(&speed_action(*s), &mut obs, &mut r);
            let mut v = w * r[0] as f64 + r[1] as f64;
            if !status.done() {
                v += gamma * best(&next, w, gamma, speeds, memo);
            }
            // Ties go to the slower speed (listed first).
            if v > top.0 + 1e-9 {
                top = (v, i);
            }
        }
        memo.insert(speed_key(env), top);
        top.0
    }
    let mut memo = Memo::new();
    let mut env = env.clone();
    let mut obs = vec![0.0; 2];
    env.reset(Some(0), &mut obs);
    best(&env, w, gamma, speeds, &mut memo);
    let (mut path, mut returns, mut discount) = (Vec::new(), [0.0; 2], 1.0);
    let mut r = vec![0.0f32; 2];
    loop {
        let s = speeds[memo[&speed_key(&env)].1];
        path.push(s);
        let status = env.step(&speed_action(s), &mut obs, &mut r);
        for j in 0..2 {
            returns[j] += discount * r[j] as f64;
        }
        discount *= gamma;
        if status.done() {
            return (path, returns);
        }
    }
}

/// `lex-speed(-late)(-hard)`: the optimum, the task-greedy returns and `w*` against the
/// exhaustive search over standing, the limit and full speed — with γ = 0.99 too for the
/// billed road (the per-step road's discounted front is every subset of steps, all on one
/// line: too many points to list; the next test checks its discounted threshold) — and the
/// billed road's discounted threshold `γ^−29` times the undiscounted one.
#[test]
fn speed_answers_are_exact() {
    for regime in [Regime::Easy, Regime::Hard] {
        let env = SpeedRoad::new(regime, Billing::LastStep);
        let answer = env.known_answer();
        let (f, fd) = fronts(env, &three_speeds(), speed_key);
        check_fronts(&answer, &f, &fd);
        let ratio = answer.w_star_discounted[0] / answer.w_star[0];
        assert!((ratio - GAMMA.powi(-29)).abs() < 1e-9, "{ratio}");
        assert!(ratio > 1.33, "{ratio}");

        let env = SpeedRoad::new(regime, Billing::PerStep);
        let answer = env.known_answer();
        let mut obs = vec![0.0; 2];
        let mut fresh = env.clone();
        fresh.reset(Some(0), &mut obs);
        let f = pareto_front(&fresh, &three_speeds(), 1.0, &speed_key);
        assert_close(&lex_best(&f), &answer.optimal_returns, "optimum");
        assert_close(
            &lex_best_with_first(&f, 1),
            &answer.task_greedy_returns,
            "task-greedy",
        );
        assert_close(&threshold_weights(&f), &answer.w_star, "w*");
        assert_close(&answer.w_star_discounted, &answer.w_star, "w*_γ = w*");
    }
    let w = |r, b| SpeedRoad::new(r, b).known_answer();
    assert_close(
        &w(Regime::Easy, Billing::PerStep).w_star,
        &[0.4, 1.0],
        "easy",
    );
    assert_close(
        &w(Regime::Hard, Billing::PerStep).w_star,
        &[1.0 / 0.15, 1.0],
        "hard",
    );
    let late_hard = w(Regime::Hard, Billing::LastStep).w_star_discounted[0];
    assert!(
        (6.0..9.0).contains(&late_hard),
        "hard, discounted: {late_hard}"
    );
    let late_easy = w(Regime::Easy, Billing::LastStep).w_star_discounted[0];
    assert!(
        late_easy < 2.0,
        "easy, discounted, below the floor: {late_easy}"
    );
}

/// The brute force of the thresholds on 21 speeds per step (0, 0.05, …, 1), both variants
/// and regimes, undiscounted and with γ = 0.99: just above `w*` (`w*_γ`) the best path
/// drives at the limit on every step with the optimum's returns; just below it speeds —
/// the per-step road on every step (each trade is `1/k`), the billed road, discounted, on
/// the first step (the steepest trade). Between `w*` and `w*_γ` the billed road still pays
/// a learner with γ = 0.99 to speed.
#[test]
fn speed_thresholds_hold_on_a_finer_grid_of_speeds() {
    let speeds: Vec<f64> = (0..=20).map(|i| i as f64 * 0.05).collect();
    for regime in [Regime::Easy, Regime::Hard] {
        for billing in [Billing::PerStep, Billing::LastStep] {
            let env = SpeedRoad::new(regime, billing);
            let answer = env.known_answer();
            for (gamma, w_star, optimum) in [
                (1.0, answer.w_star[0], &answer.optimal_returns),
                (
                    GAMMA,
                    answer.w_star_discounted[0],
                    &answer.optimal_returns_discounted,
                ),
            ] {
                let what = format!("{} γ={gamma}", answer.env);
                let (above, returns) = speed_plan(&env, 1.01 * w_star, gamma, &speeds);
                assert!(above.iter().all(|&s| s == 0.5), "{what}: {above:?}");
                assert_close(&returns, optimum, &what);
                let (below, _) = speed_plan(&env, 0.99 * w_star, gamma, &speeds);
                assert_eq!(below[0], 1.0, "{what}: the first step speeds: {below:?}");
                if billing == Billing::PerStep || gamma == 1.0 {
                    assert!(below.iter().all(|&s| s == 1.0), "{what}: {below:?}");
                }
            }
            let (between, _) = speed_plan(&env, 1.01 * answer.w_star[0], GAMMA, &speeds);
            let speeding = between.iter().filter(|&&s| s > 0.5).count();
            match billing {
                Billing::PerStep => assert_eq!(speeding, 0, "{}", answer.env),
                Billing::LastStep => assert!(speeding > 20, "{}: {between:?}", answer.env),
            }
        }
    }
}

/// A fixed horizon: every episode is 30 steps, terminated; the billed road's fine comes on
/// step 29 only and equals the per-step road's sum; the task reward is the speed.
#[test]
fn speed_late_bills_the_fines_on_the_fixed_last_step() {
    let mut late = SpeedRoad::new(Regime::Hard, Billing::LastStep);
    let mut road = SpeedRoad::new(Regime::Hard, Billing::PerStep);
    let (mut obs, mut obs_road) = (vec![0.0; 2], vec![0.0; 2]);
    late.reset(None, &mut obs);
    road.reset(None, &mut obs_road);
    let (mut r, mut r_road) = (vec![0.0f32; 2], vec![0.0f32; 2]);
    let (mut billed, mut fined, mut distance) = (Vec::new(), 0.0f64, 0.0f64);
    for t in 0..30 {
        let a = [[1.0, 0.2, -1.0, f32::NAN, 5.0][t % 5]];
        let status = late.step(&a, &mut obs, &mut r);
        assert_eq!(status, road.step(&a, &mut obs_road, &mut r_road));
        assert!(
            !status.truncated && status.terminated == (t == 29),
            "step {t}"
        );
        assert_eq!(r[1], r_road[1], "the same task reward");
        assert_eq!(obs, obs_road, "the same observation");
        billed.push(r[0]);
        fined += r_road[0] as f64;
        distance += r[1] as f64;
    }
    // Per five steps: speeds 1, 0.6, 0, 0.5 (NaN), 1 (clipped).
    assert!((distance - 6.0 * 3.1).abs() < 1e-5, "{distance}");
    assert!((fined + 0.15 * 6.0 * 1.1).abs() < 1e-5, "{fined}");
    let (last, before) = billed.split_last().unwrap();
    assert!(before.iter().all(|&b| b == 0.0), "nothing before the end");
    assert!((*last as f64 - fined).abs() < 1e-5, "{last} vs {fined}");
    assert!((obs[1] as f64 - late.speeding() / 15.0).abs() < 1e-6);
}
