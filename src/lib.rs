//! # shoal
//!
//! A physics-backed simulator of teams of bionic underwater spherical robots (USRs), after the
//! MOAC-AMPC paper (Li, Guo et al.). Crate docs are completed by the foundation work.

#![warn(missing_docs)]

pub mod actuation;
pub mod control;
pub mod hydro;
pub mod scenario;
pub mod world;
