//! Exact reconstruction from the log alone.

use std::process::Command;

use crate::common::{record, records, rewrite, small, temp_dir, Collector};
use granlog::analysis::replay::state_at;
use granlog::analysis::verify::verify_log;
use granlog::config::CollisionLevel;
use granlog::physics::restitution::Law;
use granlog::run::{simulate, Control};

#[test]
fn verify_passes_for_every_law() {
    let dir = temp_dir("verify-laws");
    let laws = [
        Law::Elastic,
        Law::Constant { eps: 0.7, tc: None },
        Law::Constant {
            eps: 0.5,
            tc: Some(0.3),
        },
        Law::PAPER,
        Law::Step {
            eps_star: 0.5,
            g_star: 0.8,
        },
        Law::Viscoelastic { beta: 1e-4 },
    ];
    for (k, law) in laws.into_iter().enumerate() {
        for level in [CollisionLevel::Full, CollisionLevel::Compact] {
            let path = dir.join(format!("law{k}-{}.mcap", level.name()));
            let mut config = small(500, 0.25, law, 40.0, 30 + k as u64);
            config.record.collisions = level;
            let produced = record(&path, &config);
            let v = verify_log(&path, |_| {}).unwrap();
            assert_eq!(v.mismatch, None, "{law:?} {level:?}");
            assert_eq!(v.collisions, produced.collisions.len() as u64);
            assert_eq!(v.snapshots, produced.snapshots.len() as u64);
            assert_eq!(v.samples, produced.samples.len() as u64);
            assert!(v.summary.complete());
            // What a reader derives (ε always; t and g at the compact level) is what the
            // engine had, record by record, to the bit.
            let read = records(&path);
            assert_eq!(read.len(), produced.collisions.len());
            for (r, e) in read.iter().zip(&produced.collisions) {
                let bits = |x: f64| x.to_bits();
                assert!(
                    (bits(r.t), r.i, r.j, bits(r.g), bits(r.eps))
                        == (bits(e.t), e.i, e.j, bits(e.g), bits(e.eps)),
                    "{law:?} {level:?}: collision {} read as {r:?}, the engine had {e:?}",
                    e.index
                );
            }
            // The TC model's case is tested only if it forced some collisions elastic.
            if law.tc().is_some() {
                let forced = produced.collisions.iter().filter(|e| e.eps == 1.0).count();
                assert!(forced > 0 && forced < produced.collisions.len(), "{forced}");
            }
        }
    }
}

#[test]
fn verify_finds_an_altered_record() {
    let dir = temp_dir("verify-altered");
    let path = dir.join("good.mcap");
    record(&path, &small(400, 0.2, Law::PAPER, 30.0, 40));
    let target = 5000u64;
    let compact = dir.join("compact.mcap");
    let mut config = small(400, 0.2, Law::PAPER, 30.0, 40);
    config.record.collisions = CollisionLevel::Compact;
    record(&compact, &config);
    for (field, name) in [
        (0, "t"),
        (1, "g"),
        (2, "j"),
        (3, "t_corr"),
        (4, "j-compact"),
    ] {
        let source = if field >= 3 { &compact } else { &path };
        let bad = dir.join(format!("bad-{name}.mcap"));
        rewrite(source, &bad, |b| {
            let k = target.wrapping_sub(b.first_index) as usize;
            if k < b.len() {
                match field {
                    0 => b.t[k] += 1e-9,
                    1 => b.g[k] *= 1.0 + 1e-15,
                    3 => b.t_corr[k] = b.t_corr[k].wrapping_add(1),
                    _ => b.j[k] = (b.j[k] + 1) % 400,
                }
            }
        });
        let v = verify_log(&bad, |_| {}).unwrap();
        let m = v
            .mismatch
            .unwrap_or_else(|| panic!("altered {name} not found"));
        // An altered time moves the collision: it shows there or at the next record.
        assert!(
            v.collisions == target || (field % 3 == 0 && v.collisions == target + 1),
            "altered {name} of record {target}, mismatch reported after {} records: {m}",
            v.collisions
        );
        assert!(
            m.what.starts_with(&format!("collision {}", v.collisions)),
            "{m}"
        );
    }
    // Through the command line: exit 1 and the record named.
    let o = Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args(["replay", "--verify"])
        .arg(dir.join("bad-g.mcap"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("MISMATCH") && text.contains("collision 5000"),
        "{text}"
    );
    let o = Command::new(env!("CARGO_BIN_EXE_granlog"))
        .args(["replay", "--verify"])
        .arg(&path)
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn state_at_t_is_the_engines_state_at_t() {
    let dir = temp_dir("state-at");
    let path = dir.join("long.mcap");
    let base = small(500, 0.2, Law::Constant { eps: 0.8, tc: None }, 1e9, 41);
    let long = granlog::Config {
        stop: granlog::config::StopConfig {
            until_cpp: None,
            until_time: Some(40.0),
            ..Default::default()
        },
        ..base.clone()
    };
    record(&path, &long);
    for t in [0.0f64, 3.7, 12.5, 39.0] {
        // The same run stopped at t: its last snapshot is the engine's state at t.
        let mut short = long.clone();
        short.stop.until_time = Some(t.max(1e-12));
        let mut c = Collector::default();
        simulate(&short, &mut c, &Control::default()).unwrap();
        let engine = c.snapshots.last().unwrap();
        let (_, rebuilt) = state_at(&path, engine.time).unwrap();
        assert_eq!(rebuilt.collisions, engine.collisions, "t = {t}");
        for (a, b, name) in [
            (&rebuilt.x, &engine.x, "x"),
            (&rebuilt.y, &engine.y, "y"),
            (&rebuilt.vx, &engine.vx, "vx"),
            (&rebuilt.vy, &engine.vy, "vy"),
        ] {
            assert!(a == b, "t = {t}: {name} differs from the engine's");
        }
    }
    assert!(state_at(&path, 41.0)
        .unwrap_err()
        .to_string()
        .contains("past the end"));
}

#[test]
fn truncated_log_replays_what_it_holds() {
    let dir = temp_dir("replay-truncated");
    let path = dir.join("run.mcap");
    record(&path, &small(400, 0.2, Law::PAPER, 40.0, 42));
    let bytes = std::fs::read(&path).unwrap();
    let cut = dir.join("cut.mcap");
    for k in 1..20 {
        std::fs::write(&cut, &bytes[..bytes.len() * k / 20]).unwrap();
        match verify_log(&cut, |_| {}) {
            Ok(v) => {
                assert_eq!(v.mismatch, None, "cut {k}/20");
                assert!(!v.summary.complete());
            }
            Err(e) => assert!(!e.to_string().contains('\n')),
        }
        let _ = state_at(&cut, 1e9).map(|_| panic!("state past the end of a cut log"));
    }
}
