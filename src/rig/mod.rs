//! From simulation to a real rig: the rig log ([`log`]), identifying the physical model from
//! logs ([`identify`]), the rig's line protocol and its links ([`protocol`]), a rig in software
//! ([`emulator`]) and the control loop that runs a saved policy against a rig inside a safety
//! envelope ([`control_loop`]).

pub mod control_loop;
pub mod emulator;
pub mod identify;
pub mod log;
pub mod protocol;
