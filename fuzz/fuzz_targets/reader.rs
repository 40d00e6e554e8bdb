//! Fuzz target: any bytes as a log. The reader and every decoder must return an error or
//! a summary, never panic, loop or allocate without bound.
#![no_main]

use libfuzzer_sys::fuzz_target;

use granlog::log::{read_log_from, Flow, Topic};

fuzz_target!(|data: &[u8]| {
    let path = std::path::Path::new("fuzz-input.mcap");
    let _ = read_log_from(data, data.len() as u64, path, |m| {
        match m.topic {
            Topic::Collisions => {
                let _ = m.collisions();
            }
            Topic::Snapshots => {
                let _ = m.snapshot();
            }
            Topic::Energy => {
                let _ = m.energy();
            }
            Topic::Run => {
                let _ = m.run();
            }
        }
        Ok(Flow::Continue)
    });
});
