fn main() {
    let s = traction_sim::Scenario::from_toml(include_str!("../../../../scenarios/table2.toml")).unwrap();
    let mut acc = 0.0;
    for seed in 0..20 {
        let r = traction_sim::simulate(&s, seed).unwrap();
        acc += r.get("truth.x").unwrap().last().unwrap();
    }
    println!("{acc}");
}
