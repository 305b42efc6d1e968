//! The stepping API, as the "open simulator" issue's contract writes it: a user's PD
//! controller on robot-1 of the main job's pool (truth sensing), a snapshot at 20 s, and a
//! restored copy that steps on to the same numbers. The program is kept verbatim in
//! `contract/stepping_api.rs` (which `cargo fmt` leaves alone); the tests run it too.
//!
//! ```sh
//! cargo run --release --example stepping_api
//! ```

include!("contract/stepping_api.rs");
