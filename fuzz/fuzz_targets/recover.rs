//! Fuzz target: a seed log plus arbitrary mutation bytes. The bytes are the choices of
//! one mutation of `tools/mutate/mutants.rs` (which original, which kind: bit flips,
//! cuts, garbage, records dropped, copied or swapped, or an edit of one message that
//! keeps every CRC valid, written through the `mcap` crate as granlog writes), applied
//! to one of a few small seed logs recorded on first use with this very version (so that
//! they verify). The mutant goes through `read_log`, `verify_log`, `recover` and the
//! verification of the recovered copy, and is held to the oracle against the seed's
//! content, computed once: what granlog calls complete and verified is the seed, or a
//! clean prefix of it when it says it was recovered; a recovered copy is complete,
//! verifies and is a clean prefix; no panic; every error in one line.
//!
//!     cargo fuzz run recover --sanitizer none -- -rss_limit_mb=2048
#![no_main]

#[path = "../../tools/mutate/mutants.rs"]
#[allow(dead_code)]
mod mutants;

use std::path::PathBuf;
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;

use mutants::{judge, make_original, mutate, quiet_panics, small, Make, Original, Rng, Spec, KINDS};

struct Seeds {
    dir: PathBuf,
    originals: Vec<Original>,
}

/// The seed logs: small and quick to verify (every execution verifies one or two).
fn seeds() -> &'static Seeds {
    static SEEDS: OnceLock<Seeds> = OnceLock::new();
    SEEDS.get_or_init(|| {
        quiet_panics();
        let dir = std::env::temp_dir().join(format!("granlog-fuzz-recover-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("a scratch directory");
        let step = small(20, granlog::physics::restitution::Law::PAPER, 10.0, 1);
        let specs = [
            Spec {
                name: "step-20",
                make: Make::Fresh(step.clone()),
            },
            Spec {
                name: "resumed-20",
                make: Make::Resumed(step, 16.0),
            },
            Spec {
                name: "constant-tc-30",
                make: Make::Fresh(small(
                    30,
                    granlog::physics::restitution::Law::Constant {
                        eps: 0.5,
                        tc: Some(0.05),
                    },
                    6.0,
                    2,
                )),
            },
        ];
        let originals = specs
            .iter()
            .map(|spec| {
                let path = make_original(&dir, spec).expect("a seed log");
                Original::load(spec.name, &path).expect("a seed log")
            })
            .collect();
        Seeds { dir, originals }
    })
}

fuzz_target!(|data: &[u8]| {
    let s = seeds();
    let mut rng = Rng::from_bytes(data);
    let o = &s.originals[rng.below(s.originals.len())];
    let kind = KINDS[rng.below(KINDS.len())];
    let m = mutate(o, kind, &mut rng);
    let path = s.dir.join("mutant.mcap");
    std::fs::write(&path, &m.bytes).expect("writes the mutant");
    let v = judge(&o.content, &path, &s.dir.join("recovered.mcap"));
    assert!(
        v.holds(),
        "{} of {}: {}: {:?}",
        kind.name(),
        o.name,
        m.what,
        v.failures
    );
});
