//! apprentice-sim: a kinematic simulator standing where a real robot driver would be on the bus.
//!
//! - [`scene`]: the shipped scenes by name (`scenes/`) or scene files by path, in
//!   apprentice-scene's format ([`Scene`]: tagged objects, grasp regions, container, bore,
//!   hinge, button, table, the [`Task`] whose success checks apply, randomisation groups).
//! - [`sim`]: [`Sim`], stepped by its caller (time and randomness are inputs): joint targets
//!   within velocity limits, tracking error, grasping, door, button, and (in its `checks`
//!   module) the physical success checks of each [`Task`].
//! - [`tracking`]: the workspace-dependent tracking error field (`--tracking-error`).
//! - [`contact`]: spring-damper contacts in series with the arm's impedance, the wrist wrench
//!   (`--contact`), and scripted pushes on a tool (`--push`); off by default.
//! - [`calibration`]: the unobservable kinematic calibration error (`--calibration-error`);
//!   off by default.
//! - [`camera`]: renders the objects with apprentice-scene's renderer into bot_core images.
//! - [`service`]: the bus loop of `apprentice-sim` (commands in; robot state, images, clock and
//!   scene state out), paced by a simulation clock that may run faster than real time.
//!
//! See README.md for the messages, channels, scenes and checks.

pub mod calibration;
pub mod camera;
pub mod contact;
pub mod error;
pub mod scene;
pub mod service;
pub mod sim;
pub mod tracking;

pub use apprentice_scene::{Scene, Task};
pub use calibration::CalibrationModel;
pub use contact::{ContactConfig, Push};
pub use error::{CommandError, SimError};
pub use sim::{Clearance, CollisionEvent, Sim, SimConfig, Wrench, PENETRATION_TOLERANCE_M};
pub use tracking::{TrackingField, TrackingModel};
