//! The dynamics terms at one fixed state against an independent implementation: its output,
//! committed at rust/snake_core/tests/data/sample_state.json (docs/model.md §6).

use serde_json::Value;
use snake_core::dynamics::{accelerations, evaluate, generalized_force, Scratch};
use snake_core::RobotParams;

fn floats(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

fn close(name: &str, got: f64, want: f64) {
    let tol = 1e-12 * want.abs().max(1.0);
    assert!((got - want).abs() <= tol, "{name}: got {got:e}, want {want:e}");
}

#[test]
fn dynamics_terms_match_reference_state() {
    let data: Value = serde_json::from_str(include_str!("data/sample_state.json")).unwrap();
    let r = &data["robot"];
    let robot = RobotParams {
        n: r["n"].as_u64().unwrap() as usize,
        l: r["l"].as_f64().unwrap(),
        m: r["m"].as_f64().unwrap(),
        c_t: r["c_t"].as_f64().unwrap(),
        c_r: r["c_r"].as_f64().unwrap(),
        ..RobotParams::default()
    };
    close("J", robot.inertia(), r["J"].as_f64().unwrap());
    let theta = floats(&data["state"]["theta"]);
    let nu = [data["state"]["v"].as_f64().unwrap(), data["state"]["omega"].as_f64().unwrap()];
    let mut s = Scratch::new(robot.n);
    let terms = evaluate(&robot, robot.inertia(), &theta, nu, &mut s);
    let want = &data["expected"];
    for i in 0..2 {
        for j in 0..2 {
            close("M", terms.mass[i][j], want["M"][i][j].as_f64().unwrap());
            close("D", terms.damping[i][j], want["D"][i][j].as_f64().unwrap());
        }
        close("h", terms.bias[i], want["h"][i].as_f64().unwrap());
        let row = floats(&want["B"][i]);
        for (k, b) in row.iter().enumerate() {
            close("B", s.b_column(k)[i], *b);
        }
    }
    for (i, v) in floats(&want["wheel_speeds_v"]).iter().enumerate() {
        close("v_i", s.wheel_speed[i], *v);
    }
    for (i, w) in floats(&want["link_rates_thetadot"]).iter().enumerate() {
        close("thetadot_i", s.link_rate[i], *w);
    }
    s.torque.copy_from_slice(&floats(&data["torques_u"]));
    let nudot = accelerations(&terms, nu, generalized_force(&s));
    let want_nudot = floats(&want["nudot"]);
    close("vdot", nudot[0], want_nudot[0]);
    close("omegadot", nudot[1], want_nudot[1]);
}
