//! The one integration-test binary of shoal; each file is a topic.

mod camera;
mod check;
mod cli;
mod control;
mod currents;
mod mcap;
mod paper;
mod physics;
mod plot;
mod render;
mod report;
mod scenario;
mod sensing;
