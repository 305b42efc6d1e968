//! The one integration-test binary of shoal; each file is a topic.

mod cli;
mod control;
mod currents;
mod paper;
mod physics;
mod plot;
mod scenario;
