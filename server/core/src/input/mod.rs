//! Input files (docs/interfaces.md §1, docs/model.md §4.5): the parsers of the robot file and the task
//! file, and the TOML reader they share. They sit above every type they build.
//!
//! * [`robot_file`] — a robot file into a [`crate::analysis::RobotSpec`].
//! * [`robot_writer`] — a [`crate::analysis::RobotSpec`] into a robot file.
//! * [`task_file`] — a task file into a [`crate::task::Task`].
//! * `reader` — the key-path-keeping TOML walker and the error kinds both files share.

mod reader;
pub mod robot_file;
pub mod robot_writer;
pub mod task_file;

pub use robot_file::{RobotFileError, parse_robot_file};
pub use robot_writer::{RobotWriteError, write_robot_file};
pub use task_file::{TaskFileError, parse_task_file};
