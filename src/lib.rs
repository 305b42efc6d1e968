//! # shoal
//!
//! A physics-backed simulator of teams of bionic underwater spherical robots (USRs), after the
//! MOAC-AMPC paper (Li, Guo et al.). Crate docs are completed by the foundation work.

#![warn(missing_docs)]

pub mod control;
pub mod currents;
pub mod scenario;
