//! The box of the configuration as the simulated cable's walls: the floor the planner may
//! command (`workspace.table_*`) is the box, so the cable can never lie where the arms cannot
//! reach.

use sim::cable::BoxWalls;
use stack_config::StackConfig;

pub fn box_walls(config: &StackConfig) -> BoxWalls {
    let t = config.workspace.table;
    BoxWalls {
        x_min: t.x_min,
        x_max: t.x_max,
        y_min: t.y_min,
        y_max: t.y_max,
        friction: config.workspace.wall_friction,
    }
}
