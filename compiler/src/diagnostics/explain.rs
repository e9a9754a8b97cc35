//! The explanation of every diagnostic code (`cellc explain CODE`, the language
//! server's hover on a code): a one-line title and a paragraph on what the problem
//! means and how to fix it.

use super::code::Code;

impl Code {
    /// A one-line title, then a paragraph on what the problem means and how to fix it.
    pub fn explain(self) -> (&'static str, &'static str) {
        let (_, title, text) = TEXTS
            .iter()
            .find(|(c, _, _)| *c == self)
            .expect("every code has its text (a unit test checks it)");
        (title, text)
    }
}

/// Per code, in the order of [`Code::ALL`]: its title and its explanation.
const TEXTS: &[(Code, &str, &str)] = &[
    (
        Code::E0001,
        "unexpected character",
        "The lexer found a character that cannot start any token of the cell language, or a malformed escape in a string. Names are letters, digits and `_` (not starting with a digit); numbers are digits with an optional fraction and exponent; the only punctuation is `{ } ( ) [ ] , ; : . = - -> <-> ! & | < <= > >= =? / %`. Remove the character, or replace it with what you meant (a common one is a typographic quote or minus sign pasted from a document).",
    ),
    (
        Code::E0002,
        "unterminated comment or string",
        "A block comment `/* …` has no closing `*/`, or a string `\"…` has no closing quote on the same line. Block comments do not nest: the first `*/` ends the comment. Close the comment or the string where you meant it to end.",
    ),
    (
        Code::E0003,
        "syntax error",
        "The parser found a token where the grammar does not allow it. The message says what it expected instead. The usual causes are a missing `;` after a field, a missing `}` or `)`, a reserved word (`at`, `move`, `task`, `P`, `R`, `F`, `G`, `U`, `X`, …) used as a name, or an item in the wrong place. After the error the parser skips to the next field or declaration and goes on, so several errors can be reported in one run; fix the first one first.",
    ),
    (
        Code::E0004,
        "unexpected end of file",
        "The file ended in the middle of a declaration, usually because a `{` or `(` was never closed. Add the closing bracket where the declaration ends.",
    ),
    (
        Code::E0005,
        "number out of range",
        "A number is too large to be represented (it overflows a 64-bit float). Write it with a smaller exponent or a larger unit.",
    ),
    (
        Code::E0006,
        "file cannot be read",
        "A file named on the command line does not exist, cannot be opened, or is not UTF-8 text. `cellc check --json` reports it as this diagnostic (with the file's name and no position) so that the diagnostics of the other files are still printed; in text mode it is an error message. Check the path, the permissions, and the file's encoding.",
    ),
    (
        Code::E0101,
        "unknown robot",
        "A conflict, move or property names a robot that the cell does not declare. Check the spelling (the message suggests the closest declared name) or declare the robot with `robot NAME { … }`.",
    ),
    (
        Code::E0102,
        "unknown task",
        "A reach set, dependency (`after`), conflict, move or property names a task that the cell does not declare. Check the spelling (the message suggests the closest declared name) or declare it with `task NAME at (x, y, z) m;`.",
    ),
    (
        Code::E0103,
        "unknown kind",
        "A robot names a kind (`robot R00 : spot_welder`) that is neither declared in the cell nor imported. The standard kinds `spot_welder`, `gluer` and `handler` need `import std.robots;` at the top of the file.",
    ),
    (
        Code::E0104,
        "unknown obstacle",
        "A declaration names an obstacle that the cell does not declare. (Reserved: the current language has no place that refers to an obstacle by name.)",
    ),
    (
        Code::E0105,
        "unknown field",
        "A cell, kind, robot, task or obstacle sets a field that it does not have. Each declaration has its own fields: the cell has `tick` and `clearance`; kinds and robots have `base`, `home`, `reach`, `reach_radius`, `speed`, `arm_radius`, `shoulder`, `move_time`, `duration`, `interrupt` and `repair`; tasks have `pos`, `duration` and `after`; obstacles have `center` and `size`. The message suggests the closest field name.",
    ),
    (
        Code::E0106,
        "unknown unit",
        "A value carries a unit the language does not know. Durations take `ms`, `s`, `min`, `h`; lengths `mm`, `cm`, `m`; speeds `mm/s`, `cm/s`, `m/s`; probabilities a bare number in [0, 1] or `%`.",
    ),
    (
        Code::E0107,
        "unknown predicate",
        "A property uses an atom the property language does not have. The atoms are `cycle_completed`, `collision`, `done(TASK)`, `interrupted(ROBOT)`, `idle(ROBOT)`, `busy(ROBOT)` and `at(ROBOT, LOCATION)`, with `true`, `false`, `!`, `&`, `|` and parentheses.",
    ),
    (
        Code::E0108,
        "duplicate name",
        "Two declarations of the same sort give the same name: two robots, two tasks, two kinds, two obstacles or two properties. Names must be unique within their sort. Rename one of them; the message points at both.",
    ),
    (
        Code::E0109,
        "duplicate field",
        "A declaration sets the same field twice (for a task, `at …` and `pos = …` both set the position). Keep one.",
    ),
    (
        Code::E0110,
        "a task named `home`",
        "`home` always means a robot's home position where a location is expected (in `move` and `at(R, home)`), so no task may be called `home`. Rename the task.",
    ),
    (
        Code::E0111,
        "missing field",
        "A declaration lacks a field it cannot do without, such as an obstacle's `center` or `size`. Add the field.",
    ),
    (
        Code::E0112,
        "unknown link",
        "The `flange` of a URDF robot names a link that its URDF file does not have. The tool is mounted on the flange, the last link of the robot's arm (`tool0` in the ROS-Industrial models). The message lists the links of the file; pick one of them, or leave `flange` out to use the link at the end of the longest chain of moving joints.",
    ),
    (
        Code::E0201,
        "wrong type or dimension",
        "A value has the wrong shape or physical dimension for its field: a duration where a speed is needed (`speed = 2 s`), a plain number where a unit is required, a single position where a set of tasks is expected, and so on. The message says what the field takes; write the value with a unit of that dimension.",
    ),
    (
        Code::E0202,
        "probability out of range",
        "A probability (an interruption probability or the bound of a `P` query) must lie in [0, 1]: write it as a bare number such as `0.0125`, or as a percentage such as `1.25 %`.",
    ),
    (
        Code::E0203,
        "value must be positive",
        "A value that only makes sense when positive (or non-negative) is zero or negative: a speed, a move time, a length such as `arm_radius`, or a duration. Durations of tasks and repairs may be zero; speeds and move times may not.",
    ),
    (
        Code::E0204,
        "tick must be positive",
        "The cell's `tick`, the time resolution of every back end, must be a positive duration such as `100 ms`.",
    ),
    (
        Code::E0205,
        "time too long for the tick",
        "Both back ends count time in whole ticks (the cell's `tick`), and a single duration, move time or repair time must come to at most 1073741823 ticks (a quarter of the 32-bit range, which keeps sums of them exact). This one is longer: it would be cut to the limit without a word and every result would be wrong. Use a coarser `tick` or a shorter time.",
    ),
    (
        Code::E0206,
        "cycle too long for the tick",
        "Each time of the cell fits in ticks, but a cycle done one task at a time (every task with its slowest robot: the move there, the work and one repair, and every robot's move home) could take more than 1073741823 ticks, beyond what the schedulers' bounds and tour tables count exactly. Use a coarser `tick` or shorter times; the message gives the bound.",
    ),
    (
        Code::E0301,
        "task no robot can reach",
        "No robot's reach set contains this task, so the cycle could never complete. Add the task to a robot's `reach` set, raise a robot's `reach_radius`, or move the task.",
    ),
    (
        Code::W0302,
        "robot with an empty reach set",
        "This robot can reach no task: either its `reach` set is empty, or it has no `reach` and none can be derived (deriving needs `reach_radius`, `base`, and task positions). It will stay at home. This is a warning: the cell still compiles.",
    ),
    (
        Code::E0303,
        "dependency cycle",
        "The `after` dependencies form a cycle, so none of the tasks on it can ever start. The message names every task on the cycle; remove one of the dependencies.",
    ),
    (
        Code::E0304,
        "task depends on itself",
        "A task lists itself in its own `after` set, so it could never start. Remove it from the set.",
    ),
    (
        Code::E0305,
        "move time unknown",
        "A robot must be able to move between any two of its locations (its home and the tasks it can reach), and for this pair no move time is known: the robot has no geometry (`base`, `home`, `speed`, and a position for every task it reaches), no `move` declaration covers the pair, and it has no `move_time`. Add `move_time` to the robot or its kind, a `move` declaration, or the missing geometry.",
    ),
    (
        Code::E0306,
        "duration unknown",
        "A task has no `duration` of its own and a robot that can reach it has no default `duration` (from the robot or its kind). Give the task a duration or the robot a default one.",
    ),
    (
        Code::E0307,
        "task outside the robot's reach",
        "A conflict, a move or an `at(R, t)` atom names a task that the robot cannot reach, so it could never apply. Name a task in the robot's reach set, or add the task to it.",
    ),
    (
        Code::E0308,
        "conflict within one robot",
        "A conflict relates motions of two different robots; one robot's own motions never conflict with each other. Name two different robots.",
    ),
    (
        Code::E0309,
        "move to the same location",
        "A move declaration gives the time between a location and itself; staying put takes no time. Name two different locations.",
    ),
    (
        Code::E0310,
        "move declared twice",
        "Two move declarations give a time for the same robot and the same pair of locations (a `<->` declaration covers both directions). Keep one.",
    ),
    (
        Code::E0401,
        "import not found",
        "An import names a file that does not exist. `import std.NAME;` loads the standard library file `NAME.cell` embedded in cellc (`std.robots` is the one that ships); `import \"path.cell\";` and `import a.b;` (for `a/b.cell`) are resolved relative to the importing file's folder.",
    ),
    (
        Code::E0402,
        "import cycle",
        "Files import each other in a cycle. Libraries may import other libraries, but never, through any chain, themselves. Break the cycle by moving the shared kinds into a file both can import.",
    ),
    (
        Code::E0403,
        "imported file holds a cell",
        "Only libraries, files that hold nothing but `kind` declarations, can be imported. Move the kinds you need out of the cell file into a library and import that.",
    ),
    (
        Code::E0404,
        "model file not found",
        "A robot's `urdf`, an obstacle's `mesh`, or a collision mesh named inside a URDF file cannot be read. Paths in the cell are relative to the folder of the `.cell` file; mesh paths inside a URDF (also `package://NAME/...`) are looked up relative to the URDF file's folder and its parents. Check the path and that the file is there.",
    ),
    (
        Code::E0405,
        "model file is not valid",
        "A URDF file is not well-formed URDF (XML with `<robot>`, `<link>` and `<joint>` elements), or an STL file is neither binary nor ASCII STL, or a URDF's links and joints do not form one tree. The message quotes the parser. Fix or re-export the file.",
    ),
    (
        Code::E0501,
        "position inside an obstacle",
        "A task position or a robot's home lies inside an obstacle box inflated by the robot's `arm_radius` plus the cell's `clearance`, so the tool cannot get there without touching the obstacle. Move the position, shrink the obstacle, or reduce `arm_radius`/`clearance`.",
    ),
    (
        Code::E0502,
        "no path around the obstacles",
        "No tool path from one of the robot's locations reaches this task without passing through an inflated obstacle. Move the task or the obstacle, or declare a `move` if the robot really can get there another way.",
    ),
    (
        Code::E0503,
        "home is not a safe place to park",
        "A robot standing at its home conflicts with a motion of another robot. Home must be a place where a robot can always wait without blocking anyone, otherwise the cell can deadlock. Move the home, or remove the task that brings the other robot there from its reach.",
    ),
    (
        Code::W0504,
        "possible deadlock on the way home",
        "A robot's motion home conflicts with another robot standing at a task. If both robots need each other's way cleared, neither can move and the cell deadlocks. The runtime and Storm report whether such a deadlock is reachable; move a home or a task to remove the warning.",
    ),
    (
        Code::W0505,
        "reach set beyond reach_radius",
        "An explicit `reach` set names a task farther from the robot's base than its `reach_radius`. The explicit set is used as written; check the task position or the radius.",
    ),
    (
        Code::E0506,
        "no collision geometry",
        "The links of a URDF robot's arm carry no `<collision>` geometry (box, cylinder, sphere, capsule or mesh), so the compiler cannot sweep its links to find conflicts. Add `<collision>` elements to the links, for example copies of the `<visual>` ones or simplified meshes.",
    ),
    (
        Code::E0507,
        "joint without limits",
        "A moving joint on a URDF robot's arm has no usable `<limit>`: it needs `lower` < `upper` and a `velocity` above zero (a `continuous` joint has no position limits at all). Inverse kinematics needs the position limits, and move times come from the velocity limits. Add the limits of the robot's data sheet to the joint.",
    ),
    (
        Code::E0508,
        "task pose out of reach",
        "Inverse kinematics finds no joint configuration that puts the robot's tool at the task position with its z axis along the task's `normal` (straight down by default) within the joint limits and clear of every obstacle by `clearance`. The message says what stops it: the pose is beyond the arm's reach, a joint limit (named, with its value) is in the way, or an obstacle (named) is hit. Move the task or the robot's `base`, turn the robot (`base_yaw`), change the `normal`, or take the task out of its `reach`.",
    ),
    (
        Code::E0509,
        "no joint motion around the obstacles",
        "The straight joint move between two locations of a URDF robot passes through an obstacle, and the joint-space planner (RRT-Connect, seeded and deterministic) found no way around it within its budget. Move the task, the home or the obstacle, or take the task out of the robot's `reach` (a declared `move` sets the time of a motion, not its path, so it does not help here).",
    ),
    (
        Code::W0601,
        "duration rounded up to whole ticks",
        "Both back ends count time in whole ticks (the cell's `tick`, 100 ms by default). A duration that is not a whole number of ticks is rounded up. Use a finer tick, or a duration that is a multiple of it, to silence the warning.",
    ),
    (
        Code::W0602,
        "cell without robots or tasks",
        "The cell declares no robots or no tasks, so there is nothing to schedule.",
    ),
    (
        Code::W0603,
        "file declares nothing",
        "The file holds no cell and no kind (it is empty, or holds only comments and imports), so there is nothing to check or run. This is a warning, not an error; if the file should be a library, declare kinds in it; if it should be a cell, declare `cell NAME { … }`.",
    ),
    (
        Code::W0604,
        "time bound of zero ticks",
        "A property's time bound (`F <= T`) is counted in whole ticks, rounding down, and this one is shorter than one tick: the property then only looks at the initial state, which is rarely what was meant. Use a bound of at least one tick, or a finer `tick`.",
    ),
    (
        Code::E0701,
        "zero-duration task in PRISM",
        "PRISM cannot express a task that takes no time: the task would have to be marked done in the same synchronised step as the interruption draw of the robot arriving there, and the two live in different modules. The runtime back end (simulation, verification, scheduling) accepts such tasks as they are. For the PRISM output, give the task a duration of at least one tick.",
    ),
    (
        Code::W0702,
        "time-bounded property in PRISM",
        "PRISM's time bounds count steps, and one step of the cell's model lets a varying amount of time pass, so PRISM cannot check `F <= T`. The properties file keeps such a property in Storm's reward-bounded form (`F{\"ticks\"}<=N`, the bound in ticks), commented out so that PRISM can read the rest of the file; Storm checks it when the line is uncommented. `cellc explore` (exact, on small cells) and `cellc verify` (sampling) check it as written.",
    ),
    (
        Code::W0703,
        "property the cyclic PRISM model cannot express",
        "With `cellc prism --cycles repeat` the model starts the next cycle after each completed one, and the properties file translates every path formula so that it still speaks of the first cycle. An expected time `R =? [ F s ]` until a state `s` other than `cycle_completed` has no such translation (PRISM's reward operators have no `U`), so the property is left out of that file. The default model (without `--cycles repeat`) ends with the cycle and expresses it as written.",
    ),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_has_one_text_in_the_order_of_all() {
        let codes: Vec<Code> = TEXTS.iter().map(|(c, _, _)| *c).collect();
        assert_eq!(codes, Code::ALL);
        for (c, title, text) in TEXTS {
            assert!(!title.is_empty() && !text.is_empty(), "{c:?}");
        }
    }
}
