//! `position`, `orientation`, `pose`: the tip's frame task, an equality task of 3 or 6 rows
//! (the operational task the goals drive).

use super::{entry_common, raw_entry, Build, Entry, RawRole};
use crate::config::fields::{built, err, gains, R};
use crate::hierarchy::{Level, Role};
use crate::task::Task;

raw_entry! {
    /// A frame entry's keys.
    RawFrame {

    }
}

impl Entry for RawFrame {
    entry_common!();

    fn build(&self, b: &mut Build<'_>) -> R<()> {
        let task = match self.task.as_str() {
            "position" => Task::position(),
            "orientation" => Task::orientation(),
            _ => Task::pose(),
        };
        let path = b.path;
        if self.role != RawRole::Equality {
            return Err(err(
                format!("{path}.role"),
                format!(
                    "{:?}: a {} task ({} rows) can only be an equality task; set-based and \
                     optimization roles need a 1-row task (joint_position, joint_limits, manipulability)",
                    self.role.name(),
                    self.task,
                    task.dim()
                ),
            ));
        }
        let dim = task.dim();
        let k = gains(&self.gain, dim, 1.0, path, b.rate_hz)?;
        let level = Level::new(&self.name, task, Role::Equality, 1.0)
            .and_then(|level| level.with_gains(&k[..dim]));
        b.levels.push(built(level, path)?);
        Ok(())
    }
}
