//! Reports of schedules: the Gantt chart.

pub mod gantt;
