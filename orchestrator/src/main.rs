use std::path::PathBuf;
fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let s = uav_contract::scenario::Scenario::load(&PathBuf::from(&args[1]))?;
    let t = std::time::Instant::now();
    uav_orchestrator::sim::simulate(&s, &PathBuf::from(&args[2]))?;
    eprintln!("{:?}", t.elapsed());
    Ok(())
}
