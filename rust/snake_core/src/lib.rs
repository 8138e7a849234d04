//! # snake_core
//!
//! Simulator of an n-link snake robot with a passive, non-slipping wheel at the middle of every
//! link, driven by the analytic "zeroing" controller of Obstacle Avoidance of Snake Robot by
//! Switching Control Constraint, with the obstacle geometry and the environment logic of
//! SnakeAvoid-v0. Pure Rust: no Python here; the binding crate only converts types.
//!
//! - [`params`]: robot, controller and integration parameters.
//! - [`dynamics`]: the O(n) reduced dynamics (paper eq. 2, docs/model.md §2).
//! - [`controller`]: the zeroing controller (paper eqs. 5-11).
//! - [`trace`]: the serpenoid trace and its switches (paper eqs. 3, 4, 12).
//! - [`sim`]: state, RK4 with switch events, initial condition, diagnostics; the RK4 step itself,
//!   its dense output and its buffers are in `integrator`.
//! - [`bounds`]: the divergence bounds the integration checks (docs/model.md §9).
//! - [`geometry`]: capsules, obstacles, walls, clearance.
//! - [`env`], [`batch`]: the environment step and its rayon-parallel batch.
//! - [`args`]: the arguments of SnakeAvoid-v0, the public name of every environment setting.
//! - [`scenarios`]: the scenario families and their draws (bit for bit numpy's).
//! - [`render`]: frames drawn with tiny-skia.

pub mod args;
pub mod batch;
pub mod bounds;
pub mod controller;
pub mod dynamics;
pub mod env;
pub mod error;
pub mod fastmath;
pub mod geometry;
mod integrator;
pub mod lanes;
pub mod params;
pub mod render;
pub mod scenarios;
pub mod sim;
pub mod steady;
pub mod trace;

pub use bounds::Bounds;
pub use error::{SimError, SimResult};
pub use params::{ControllerParams, Gait, IntegrationParams, ModelError, RobotParams};
pub use sim::{Diagnostics, Infeasible, PendingSwitch, Simulator};
pub use steady::{FollowScratch, SteadyGait};
pub use trace::{Serpenoid, SwitchRule, Trace};
