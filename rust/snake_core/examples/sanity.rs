use snake_core::*;
fn main() {
    let mut sim = Simulator::new(RobotParams::default(), ControllerParams::default(), IntegrationParams::default(), Gait::default(), 0.0, [0.0, 0.0]).unwrap();
    let ke0 = sim.diagnostics().unwrap().kinetic_energy;
    let t0 = std::time::Instant::now();
    sim.run_for(40.0).unwrap();
    println!("40s took {:?}", t0.elapsed());
    let d = sim.diagnostics().unwrap();
    let w = sim.work();
    println!("F1 {:e} F2 {:e} slip {:e} sigma {} ", d.control.f1, d.control.f2, d.slip_residual, d.control.sigma_min);
    println!("energy: dKE {:e}, win-wdiss {:e}", d.kinetic_energy - ke0, w[0]-w[2]);
    println!("gaps {:?}", sim.trace_gaps());
    println!("torque {:?}", d.torque);
    sim.request_switch(Gait::new(0.6, 1.5).unwrap(), sim.eta()+0.3, SwitchRule::Continuous, Infeasible::Defer).unwrap();
    sim.run_for(20.0).unwrap();
    let d = sim.diagnostics().unwrap();
    println!("after switch F1 {:e} F2 {:e} segs {}", d.control.f1, d.control.f2, sim.trace().segments().len());
    let n = 200000;
    let t0 = std::time::Instant::now();
    sim.run_steps(n).unwrap();
    println!("per step {:?}", t0.elapsed() / n as u32);
}
