//! The single integration-test binary of shoal; one module per topic.

mod currents;
