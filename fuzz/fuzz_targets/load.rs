//! Any bytes as a scenario file with leading `--set PATH=VALUE` lines: load (parse, override,
//! validate), compile, and step the run a little (`shoal::fuzzing::load_and_step`). A panic,
//! an abort, a timeout or running out of memory is a finding.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    shoal::fuzzing::load_and_step(data);
});
