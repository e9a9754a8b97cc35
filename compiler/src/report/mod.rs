//! Reports of schedules: the Gantt chart.

pub mod curve;
pub mod gantt;
