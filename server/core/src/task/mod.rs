//! The task (docs/model.md §4): reference points, trajectory, spaces and limits, the objective and
//! option settings, and the built-in HRC task.
//!
//! * [`Task`] — the immutable task built once from a [`TaskDefinition`].
//! * [`trajectory`] — the jerk-limited trajectory through the key poses (§4.1).
//! * [`WorldToBase`] — world → base transform per particle (§4.1, in [`crate::kinematics::frames`]).
//! * [`spaces`] — shapes, installation/interaction space, obstacles (§4.2).
//! * [`limits`] — limits (§4.3) and constraint names (§5.4).
//! * [`objectives`], [`options`] — objective list (§5.3) and evaluation options (§4.5).
//! * [`hrc`] — the built-in HRC task (§4.4); TOML task files (§4.5) are read in
//!   `input::task_file`.

/// `name()`, `FromStr` and `Display` for a fieldless enum with task-file names.
macro_rules! named_enum {
    ($ty:ty, $expected:literal, $($variant:path => $name:literal),+ $(,)?) => {
        impl $ty {
            /// The task-file name.
            pub fn name(self) -> &'static str {
                match self { $($variant => $name),+ }
            }
        }
        impl ::std::str::FromStr for $ty {
            type Err = $crate::task::options::UnknownOption;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                match s {
                    $($name => Ok($variant),)+
                    _ => Err($crate::task::options::UnknownOption {
                        value: s.to_string(),
                        expected: $expected,
                    }),
                }
            }
        }
        impl ::std::fmt::Display for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

pub mod definition;
pub mod hrc;
pub mod limits;
pub mod objectives;
pub mod options;
pub mod spaces;
pub mod trajectory;

pub use crate::kinematics::{AssemblyFilter, WorldToBase};
pub use definition::{Task, TaskDefinition, TaskError, TrajectoryDefinition, cylinder_points, pose_from_deg};
pub use hrc::HRC_TASK_TOML;
pub use limits::{Constraint, ConstraintInfo, JointRateLimits, JointSpanLimits, Limit, Limits};
pub use objectives::{Direction, F1Mode, F1Segments, Objective, ObjectiveSettings};
pub use options::{ModeSelection, TaskOptions};
pub use spaces::{BodyMask, Capsule, Cuboid, Cylinder, InstallationShape, Shape, Spaces, Sphere};
pub use trajectory::{Trajectory, TrajectoryLimits, TrajectorySample};
