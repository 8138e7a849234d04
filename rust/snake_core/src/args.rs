//! The arguments of SnakeAvoid-v0: the public name of every [`EnvConfig`] field, once, with its type.
//!
//! The binding parses a config dict and lists the defaults by iterating [`ENV_ARGS`]; what values
//! are allowed is [`EnvConfig::validate`]'s to say (a count's range is also checked as it is set,
//! so that a value that does not fit the field is named as given).

use crate::env::EnvConfig;
use crate::error::{check_count, SimResult};
use crate::params::RobotParams;

/// Where an argument lives in [`EnvConfig`], by its type.
#[derive(Clone, Copy)]
pub enum ArgField {
    /// A real number.
    Real(fn(&mut EnvConfig) -> &mut f64),
    /// A real number, or None.
    OptionalReal(fn(&mut EnvConfig) -> &mut Option<f64>),
    /// A whole number in `range` (validate's): read with `get`, written with `set`, which
    /// [`EnvArg::set_count`] calls only with a value in `range`.
    Count { range: [i64; 2], get: fn(&EnvConfig) -> i64, set: fn(&mut EnvConfig, i64) },
    /// A bool.
    Flag(fn(&mut EnvConfig) -> &mut bool),
}

/// One argument of SnakeAvoid-v0.
#[derive(Clone, Copy)]
pub struct EnvArg {
    /// The argument's name, as Python passes it and as the errors of `validate` name it.
    pub name: &'static str,
    pub field: ArgField,
}

impl EnvArg {
    /// Set this count argument to `value`, refused (naming the argument and its range) unless it
    /// lies in the range. Panics if the argument is not a count.
    pub fn set_count(&self, cfg: &mut EnvConfig, value: i64) -> SimResult<()> {
        let ArgField::Count { range, set, .. } = self.field else { panic!("{} is not a count", self.name) };
        set(cfg, check_count(self.name, value, range)?);
        Ok(())
    }
}

const fn real(name: &'static str, field: fn(&mut EnvConfig) -> &mut f64) -> EnvArg {
    EnvArg { name, field: ArgField::Real(field) }
}

const N_RANGE: [i64; 2] = [RobotParams::N_RANGE[0] as i64, RobotParams::N_RANGE[1] as i64];
const DECISION_STEPS: [i64; 2] = [EnvConfig::DECISION_STEPS[0] as i64, EnvConfig::DECISION_STEPS[1] as i64];
const OBSTACLE_SLOTS: [i64; 2] = [EnvConfig::OBSTACLE_SLOTS[0] as i64, EnvConfig::OBSTACLE_SLOTS[1] as i64];

/// Every argument of SnakeAvoid-v0, once, in the order Python lists them.
pub const ENV_ARGS: [EnvArg; 37] = [
    EnvArg {
        name: "n",
        field: ArgField::Count { range: N_RANGE, get: |c| c.robot.n as i64, set: |c, n| c.robot.n = n as usize },
    },
    EnvArg { name: "torque_limit", field: ArgField::OptionalReal(|c| &mut c.ctrl.torque_limit) },
    EnvArg {
        name: "decision_steps",
        field: ArgField::Count {
            range: DECISION_STEPS,
            get: |c| c.decision_steps.into(),
            set: |c, s| c.decision_steps = s as u32,
        },
    },
    EnvArg { name: "terminate_on_contact", field: ArgField::Flag(|c| &mut c.terminate_on_contact) },
    real("l", |c| &mut c.robot.l),
    real("m", |c| &mut c.robot.m),
    real("c_t", |c| &mut c.robot.c_t),
    real("c_r", |c| &mut c.robot.c_r),
    real("half_width", |c| &mut c.robot.half_width),
    real("alpha", |c| &mut c.ctrl.alpha),
    real("beta", |c| &mut c.ctrl.beta),
    real("vartheta", |c| &mut c.ctrl.vartheta),
    real("xi", |c| &mut c.ctrl.xi),
    real("speed", |c| &mut c.ctrl.speed),
    real("min_singular_value", |c| &mut c.ctrl.min_singular_value),
    real("dt", |c| &mut c.integ.dt),
    real("nominal_w", |c| &mut c.nominal.w),
    real("nominal_L", |c| &mut c.nominal.quarter_length),
    real("w_min", |c| &mut c.w_range[0]),
    real("w_max", |c| &mut c.w_range[1]),
    real("L_min", |c| &mut c.l_range[0]),
    real("L_max", |c| &mut c.l_range[1]),
    real("reward_progress_weight", |c| &mut c.weights.progress),
    real("reward_contact_weight", |c| &mut c.weights.contact),
    real("reward_axis_weight", |c| &mut c.weights.axis),
    real("reward_path_weight", |c| &mut c.weights.path),
    real("reward_energy_weight", |c| &mut c.weights.energy),
    real("reward_success_weight", |c| &mut c.weights.success),
    real("reward_clearance_weight", |c| &mut c.weights.clearance),
    real("clearance_margin", |c| &mut c.weights.clearance_margin),
    real("reward_axis_peak_weight", |c| &mut c.weights.axis_peak),
    real("reward_failure_weight", |c| &mut c.weights.failure),
    EnvArg {
        name: "obstacle_slots",
        field: ArgField::Count {
            range: OBSTACLE_SLOTS,
            get: |c| c.obstacle_slots as i64,
            set: |c, s| c.obstacle_slots = s as usize,
        },
    },
    EnvArg { name: "look_ahead", field: ArgField::OptionalReal(|c| &mut c.look_ahead) },
    real("controller_mass_scale", |c| &mut c.model_error.mass_scale),
    real("controller_friction_scale", |c| &mut c.model_error.friction_scale),
    real("observation_noise", |c| &mut c.observation_noise),
];

/// The argument named `name`, if any.
pub fn env_arg(name: &str) -> Option<&'static EnvArg> {
    ENV_ARGS.iter().find(|a| a.name == name)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::RewardWeights;
    use crate::error::SimError;
    use crate::params::{ControllerParams, Gait, IntegrationParams, ModelError};

    /// Every leaf field of a config, formatted, in a fixed order. The destructuring is exhaustive:
    /// a field added to the config fails to compile here until it is listed (and the table is
    /// then one short: see `the_table_covers_every_field_once`).
    fn leaves(c: &EnvConfig) -> Vec<String> {
        let EnvConfig {
            robot: RobotParams { n, l, m, c_t, c_r, half_width },
            ctrl: ControllerParams { alpha, beta, vartheta, xi, speed, torque_limit, min_singular_value },
            integ: IntegrationParams { dt },
            nominal: Gait { w, quarter_length },
            decision_steps,
            w_range: [w_min, w_max],
            l_range: [l_min, l_max],
            weights:
                RewardWeights {
                    progress,
                    contact,
                    axis,
                    path,
                    energy,
                    success,
                    clearance,
                    clearance_margin,
                    axis_peak,
                    failure,
                },
            terminate_on_contact,
            obstacle_slots,
            look_ahead,
            model_error: ModelError { mass_scale, friction_scale },
            observation_noise,
        } = *c;
        let reals = [
            l,
            m,
            c_t,
            c_r,
            half_width,
            alpha,
            beta,
            vartheta,
            xi,
            speed,
            min_singular_value,
            dt,
            w,
            quarter_length,
            w_min,
            w_max,
            l_min,
            l_max,
            progress,
            contact,
            axis,
            path,
            energy,
            success,
            clearance,
            clearance_margin,
            axis_peak,
            failure,
            mass_scale,
            friction_scale,
            observation_noise,
        ];
        let mut out = vec![format!("{n}"), format!("{torque_limit:?}"), format!("{decision_steps}")];
        out.push(format!("{terminate_on_contact}"));
        out.push(format!("{obstacle_slots}"));
        out.push(format!("{look_ahead:?}"));
        out.extend(reals.iter().map(|x| format!("{:?}", x.to_bits())));
        out
    }

    fn invalid_name(c: &EnvConfig) -> Option<&'static str> {
        match c.validate() {
            Err(SimError::InvalidParam { name, .. }) => Some(name),
            _ => None,
        }
    }

    #[test]
    fn every_name_is_unique() {
        for (i, a) in ENV_ARGS.iter().enumerate() {
            assert!(ENV_ARGS[..i].iter().all(|b| b.name != a.name), "{} twice", a.name);
            assert!(std::ptr::eq(env_arg(a.name).unwrap(), a));
        }
        assert!(env_arg("bogus").is_none());
    }

    /// Each argument writes a field of its own, and together they write every field.
    #[test]
    fn the_table_covers_every_field_once() {
        let default = EnvConfig::default();
        let mut written = vec![None; leaves(&default).len()];
        for a in &ENV_ARGS {
            let mut c = default;
            match a.field {
                ArgField::Real(f) => *f(&mut c) += 0.125,
                ArgField::OptionalReal(f) => *f(&mut c) = f(&mut c).map_or(Some(1.0), |x| Some(x + 0.125)),
                ArgField::Count { range, get, .. } => {
                    let other = if get(&c) == range[0] { range[1] } else { range[0] };
                    a.set_count(&mut c, other).unwrap();
                }
                ArgField::Flag(f) => *f(&mut c) ^= true,
            }
            let changed: Vec<usize> = (0..written.len()).filter(|&k| leaves(&c)[k] != leaves(&default)[k]).collect();
            assert_eq!(changed.len(), 1, "{} writes {changed:?}", a.name);
            assert_eq!(written[changed[0]].replace(a.name), None, "{} writes another's field", a.name);
        }
        assert!(written.iter().all(Option::is_some), "fields no argument writes: {written:?}");
    }

    /// The defaults lie inside every range, and each range is validate's under the argument's own
    /// name: an argument pushed outside it (a NaN real; a count one past either end) is refused
    /// naming that argument, and a count at either end is accepted.
    #[test]
    fn every_default_is_inside_its_range_and_every_range_is_the_one_validate_checks() {
        let default = EnvConfig::default();
        default.validate().unwrap();
        for a in &ENV_ARGS {
            let mut c = default;
            match a.field {
                ArgField::Real(f) => {
                    *f(&mut c) = f64::NAN;
                    assert_eq!(invalid_name(&c), Some(a.name));
                }
                ArgField::OptionalReal(f) => {
                    *f(&mut c) = Some(f64::NAN);
                    assert_eq!(invalid_name(&c), Some(a.name));
                    *f(&mut c) = None;
                    c.validate().unwrap();
                }
                ArgField::Count { range: [lo, hi], get, set } => {
                    assert!((lo..=hi).contains(&get(&default)), "{} = {}", a.name, get(&default));
                    for inside in [lo, hi] {
                        a.set_count(&mut c, inside).unwrap();
                        c.validate().unwrap_or_else(|e| panic!("{} = {inside}: {e}", a.name));
                    }
                    for outside in [lo - 1, hi + 1, i64::MIN, i64::MAX] {
                        let e = a.set_count(&mut c, outside).unwrap_err();
                        assert_eq!(e.to_string(), format!("invalid {} = {outside}: allowed [{lo}, {hi}]", a.name));
                    }
                    // Past either end (and still within the field's type), validate refuses it too.
                    for outside in [lo - 1, hi + 1] {
                        set(&mut c, outside);
                        assert_eq!(invalid_name(&c), Some(a.name), "{} = {outside}", a.name);
                    }
                }
                ArgField::Flag(f) => {
                    *f(&mut c) ^= true;
                    c.validate().unwrap();
                }
            }
        }
    }
}
