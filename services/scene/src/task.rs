//! The tasks whose physical success checks a scene can carry (`task = "..."` in the scene file):
//! the four C-LEARN paper tasks, named as apprentice-kb's demo generator names them, and the
//! CC-LfD pouring task of the 2018 Sawyer recordings.

use crate::error::UnknownTask;
use serde::{Deserialize, Serialize};

/// A scene's task. In a scene file it is its kebab-case name; anything else is refused with the
/// list of allowed names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "&'static str")]
pub enum Task {
    /// (1) pick a cylinder and drop it in a container.
    PickDrop,
    /// (2) dual-arm: hold a box by its handle, extract a cylinder coaxially from its bore.
    Extract,
    /// (3) open a door, push the button behind it.
    DoorButton,
    /// (4) lift a tray with both hands keeping it level.
    Tray,
    /// CC-LfD (Mueller et al. 2018): carry the cup held in the hand upright to the plate and
    /// tip it over the plate.
    Pour,
    /// CC-LfD (Mueller et al. 2018): carry the held item to the placement zone without entering
    /// the (hidden) obstacle between.
    Place,
}

impl Task {
    pub const ALL: [Task; 6] = [
        Task::PickDrop,
        Task::Extract,
        Task::DoorButton,
        Task::Tray,
        Task::Pour,
        Task::Place,
    ];

    /// The name scene files, `sim_scene_state_t.task` and the demo generator use.
    pub fn name(self) -> &'static str {
        match self {
            Task::PickDrop => "pick-drop",
            Task::Extract => "extract",
            Task::DoorButton => "door-button",
            Task::Tray => "tray",
            Task::Pour => "pour",
            Task::Place => "place",
        }
    }

    /// Object types (`[[objects]] type`) the task's checks need in the scene.
    pub fn object_types(self) -> &'static [&'static str] {
        match self {
            Task::PickDrop => &["cylinder", "container"],
            Task::Extract => &["box", "cylinder"],
            Task::DoorButton => &["door", "button"],
            Task::Tray => &["tray"],
            Task::Pour => &["plate"],
            Task::Place => &["obstacle", "zone"],
        }
    }
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Task {
    type Err = UnknownTask;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Task::ALL
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| UnknownTask {
                name: s.to_string(),
                expected: Task::ALL.map(Task::name).join(", "),
            })
    }
}

impl TryFrom<String> for Task {
    type Error = UnknownTask;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<Task> for &'static str {
    fn from(t: Task) -> Self {
        t.name()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_list_the_allowed_ones() {
        for t in Task::ALL {
            assert_eq!(t.name().parse::<Task>(), Ok(t));
            assert_eq!(t.to_string(), t.name());
            assert!(!t.object_types().is_empty());
        }
        let e = "juggle".parse::<Task>().unwrap_err();
        assert_eq!(
            e,
            UnknownTask {
                name: "juggle".into(),
                expected: "pick-drop, extract, door-button, tray, pour, place".into()
            }
        );
        assert_eq!(
            e.to_string(),
            "unknown task 'juggle' (expected one of pick-drop, extract, door-button, tray, pour, place)"
        );
    }

    #[test]
    fn serde_uses_the_names() {
        #[derive(Serialize, Deserialize, PartialEq, Debug)]
        struct S {
            task: Task,
        }
        let s: S = toml::from_str("task = \"door-button\"").unwrap();
        assert_eq!(s.task, Task::DoorButton);
        assert_eq!(
            toml::to_string(&s).unwrap().trim(),
            "task = \"door-button\""
        );
        let e = toml::from_str::<S>("task = \"DoorButton\"").unwrap_err();
        assert!(
            e.to_string().contains(
                "unknown task 'DoorButton' (expected one of pick-drop, extract, door-button, tray, pour, place)"
            ),
            "{e}"
        );
    }
}
