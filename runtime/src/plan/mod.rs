//! The optimal schedule of a cell: [`search`] (A* with anytime incumbents) and its
//! local search [`lns`], both spending one step [`budget`]; the lower [`bounds`] the
//! search proves with; [`replan`], the scheduler that re-plans after interruptions.
//! Results depend on steps, seeds and thread counts, never on the machine.

pub mod bounds;
pub mod budget;
pub mod lns;
pub mod replan;
pub mod search;
