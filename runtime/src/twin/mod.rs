//! The digital twin's plant, with no I/O: a simulated cell that takes the executor's
//! protocol messages and answers with the events its robots cause, on a discrete-event
//! clock. [`plant`] holds the arms' physics, the ground-truth safety check and the
//! plant's side of reloads; [`truth`] says where the plant behaves otherwise than the
//! cell file ([`truth::Truth`]) and which faults it injects ([`truth::Faults`], drawn by
//! [`truth::Injector`]). The transport (sockets, reader threads, pacing by the wall
//! clock) and the printed summary are the command line's (`cellc twin`).

pub mod plant;
pub mod truth;
