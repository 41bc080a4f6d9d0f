//! Prints every lexicographic toy's known answer: `cargo run --release -p se-toys --example known_answers`.

fn main() {
    for name in se_toys::names() {
        if let Some(k) = se_toys::known_answer(name) {
            println!("{name}: objectives {:?}", k.objectives);
            println!(
                "  optimum      {:?}  (γ=0.99: {:.4?})",
                k.optimal_returns, k.optimal_returns_discounted
            );
            println!("  task-greedy  {:?}", k.task_greedy_returns);
            println!(
                "  w*           {:.4?}  (γ=0.99: {:.4?})",
                k.w_star, k.w_star_discounted
            );
            println!("  tolerances   {:?}", k.tolerances);
        }
    }
}
