//! Physics checks on small systems (DESIGN.md §6).

use crate::common::{small, Collector};
use granlog::engine::{Engine, Event, Scheduled};
use granlog::physics::geometry::Vec2;
use granlog::physics::restitution::Law;
use granlog::physics::theory;
use granlog::run::init::initial_state;
use granlog::run::{simulate, Control};

fn engine_for(config: &granlog::Config) -> Engine {
    config.validate().unwrap();
    Engine::new(config, &initial_state(config).unwrap())
}

/// Smallest pair distance by brute force over all pairs.
fn min_distance_brute_force(engine: &Engine) -> f64 {
    let s = engine.state();
    let bx = engine.periodic_box();
    let pos: Vec<Vec2> = (0..s.len()).map(|i| s.position(i)).collect();
    let mut best = f64::INFINITY;
    for i in 0..pos.len() {
        for j in 0..i {
            best = best.min(bx.separation(pos[i], pos[j]).length());
        }
    }
    best
}

#[test]
fn elastic_conserves_energy_and_momentum_and_never_overlaps() {
    let config = small(1000, 0.2, Law::Elastic, 1e9, 11);
    let mut engine = engine_for(&config);
    let e0 = engine.kinetic_energy();
    let p_scale = (2.0 * e0).sqrt(); // |p| of one disk carrying all the energy
    let target = 200_000;
    let mut checks = 0;
    while engine.counters().collisions < target {
        match engine.next_event() {
            Event::Collision(ev) => {
                assert_eq!(ev.eps, 1.0);
                if ev.index % 20_000 == 0 {
                    let d = min_distance_brute_force(&engine);
                    assert!(d >= 1.0 - 1e-9, "overlap: closest pair at {d}");
                    let (dc, _, _) = engine.closest_pair();
                    assert_eq!(dc, d, "cell-accelerated check disagrees with brute force");
                    checks += 1;
                }
            }
            Event::Scheduled(_) => {}
            Event::Exhausted => panic!("elastic gas ran out of events"),
        }
    }
    assert!(checks >= 10);
    let e1 = engine.kinetic_energy();
    assert!(
        ((e1 - e0) / e0).abs() < 1e-12,
        "energy drift {}",
        (e1 - e0) / e0
    );
    let p = engine.momentum();
    assert!(p.length() / p_scale < 1e-12, "momentum {p}");
}

/// Elastic gas of `n` disks at `eta`: the collision frequency over 200 collisions per
/// particle, after 20 to equilibrate, against Enskog's, within 3 %.
fn assert_collision_rate_is_enskog(n: u64, eta: f64, seed: u64) {
    let config = small(n, eta, Law::Elastic, 1e9, seed);
    let mut engine = engine_for(&config);
    // A gas that stops colliding fails here instead of running for ever: the run must be
    // done well before ten times the time Enskog's frequency gives it.
    let expected = 220.0 / theory::enskog_frequency(eta, 1.0, 1.0, 1.0);
    engine.schedule(Scheduled::Stop, 10.0 * expected);
    let run_to = |engine: &mut Engine, collisions: u64| {
        while engine.counters().collisions < collisions {
            if let Event::Scheduled(_) | Event::Exhausted = engine.next_event() {
                panic!(
                    "{} collisions at t = {} (expected {collisions} by about {expected})",
                    engine.counters().collisions,
                    engine.now()
                );
            }
        }
    };
    run_to(&mut engine, 20 * n / 2);
    let (c0, t0) = (engine.counters().collisions, engine.now());
    run_to(&mut engine, 220 * n / 2);
    let (c1, t1) = (engine.counters().collisions, engine.now());
    let measured = 2.0 * (c1 - c0) as f64 / (n as f64 * (t1 - t0));
    let temperature = engine.kinetic_energy() / n as f64;
    let enskog = theory::enskog_frequency(eta, 1.0, 1.0, temperature);
    let rel = measured / enskog - 1.0;
    eprintln!("N {n}, eta {eta}: collision frequency {measured:.5}, Enskog {enskog:.5}, rel. diff {rel:+.4}");
    assert!(
        rel.abs() < 0.03,
        "rate {measured} vs Enskog {enskog} ({rel:+.4})"
    );
}

#[test]
fn elastic_collision_rate_matches_enskog() {
    assert_collision_rate_is_enskog(2000, 0.1, 12);
}

/// A dilute gas: free flights of many box lengths between a disk's collisions, so pairs
/// meet in a periodic image other than the one nearest at their reference times. (Taking
/// the image there made this gas stop colliding after about 5 collisions per particle.)
#[test]
fn dilute_collision_rate_matches_enskog() {
    assert_collision_rate_is_enskog(200, 0.002, 13);
}

#[test]
fn constant_restitution_follows_haff() {
    let (n, eta, eps) = (4000u64, 0.05, 0.9);
    let config = small(n, eta, Law::Constant { eps, tc: None }, 20.0, 13);
    let mut c = Collector::default();
    simulate(&config, &mut c, &Control::default()).unwrap();
    let rate = theory::haff_rate(eps, eta, 1.0, 1.0, 1.0);
    let mut worst: f64 = 0.0;
    let mut compared = 0;
    for s in &c.samples {
        let haff = theory::haff_temperature(1.0, rate, s.t);
        let rel = s.temperature / haff - 1.0;
        worst = worst.max(rel.abs());
        compared += 1;
    }
    let last = c.samples.last().unwrap();
    eprintln!(
        "Haff: {compared} samples to t = {:.2} (T = {:.4}), worst rel. deviation {worst:.4}",
        last.t, last.temperature
    );
    assert!(
        last.temperature < 0.3,
        "did not cool enough to test anything"
    );
    assert!(compared > 20);
    assert!(worst < 0.05, "T(t) departs from Haff's law by {worst}");
}

#[test]
fn step_law_applies_eps_by_threshold_and_losses_add_up() {
    let (g_star, eps_star) = (0.8, 0.6);
    let config = small(1000, 0.1, Law::Step { eps_star, g_star }, 40.0, 14);
    let mut c = Collector::default();
    simulate(&config, &mut c, &Control::default()).unwrap();
    let (mut elastic, mut inelastic) = (0, 0);
    for ev in &c.collisions {
        if ev.g <= g_star {
            assert_eq!(ev.eps, 1.0, "g = {} <= g* but eps = {}", ev.g, ev.eps);
            assert_eq!(ev.loss, 0.0);
            elastic += 1;
        } else {
            assert_eq!(ev.eps, eps_star, "g = {} > g* but eps = {}", ev.g, ev.eps);
            inelastic += 1;
        }
    }
    assert!(
        elastic > 1000 && inelastic > 1000,
        "{elastic} elastic, {inelastic} inelastic"
    );
    let e_start = c.samples[0].kinetic_energy;
    for w in c.samples.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let losses: f64 = c.collisions[a.collisions as usize..b.collisions as usize]
            .iter()
            .map(|e| e.loss)
            .sum();
        let drop = a.kinetic_energy - b.kinetic_energy;
        assert!(
            (drop - losses).abs() <= 1e-9 * drop.abs().max(1e-6 * e_start),
            "between t = {} and {}: energy drop {drop}, recorded losses {losses}",
            a.t,
            b.t
        );
    }
}

#[test]
fn tc_model_makes_quick_recollisions_elastic() {
    let tc = 0.5;
    let config = small(
        1000,
        0.3,
        Law::Constant {
            eps: 0.5,
            tc: Some(tc),
        },
        20.0,
        15,
    );
    let mut c = Collector::default();
    simulate(&config, &mut c, &Control::default()).unwrap();
    let mut last = vec![None::<f64>; 1000];
    let mut forced = 0;
    for ev in &c.collisions {
        let recent = [ev.i, ev.j]
            .iter()
            .any(|&k| last[k as usize].is_some_and(|t| ev.t - t < tc));
        assert_eq!(
            ev.eps,
            if recent { 1.0 } else { 0.5 },
            "collision {}",
            ev.index
        );
        forced += recent as u32;
        last[ev.i as usize] = Some(ev.t);
        last[ev.j as usize] = Some(ev.t);
    }
    assert!(forced > 100, "TC model never triggered ({forced})");
}

#[test]
fn viscoelastic_law_is_applied_and_conserves_the_bookkeeping() {
    let beta = 1e-4;
    let config = small(1000, 0.1, Law::Viscoelastic { beta }, 20.0, 16);
    let mut c = Collector::default();
    simulate(&config, &mut c, &Control::default()).unwrap();
    for ev in &c.collisions {
        assert_eq!(
            ev.eps,
            granlog::physics::restitution::viscoelastic(ev.g, beta)
        );
        assert!(ev.eps < 1.0 && ev.eps > 0.7);
    }
    let (first, last) = (&c.samples[0], c.samples.last().unwrap());
    let drop = first.kinetic_energy - last.kinetic_energy;
    assert!((drop - last.dissipated).abs() < 1e-9 * drop);
}

#[test]
fn recording_does_not_change_the_simulation() {
    let config = small(500, 0.2, Law::PAPER, 20.0, 17);
    let mut bare = Collector::default();
    simulate(&config, &mut bare, &Control::default()).unwrap();
    let dir = crate::common::temp_dir("no-change");
    let mut recorded = Collector::default();
    let recorder = granlog::log::Recorder::create(&dir.join("a.mcap"), false).unwrap();
    simulate(&config, &mut (recorder, &mut recorded), &Control::default()).unwrap();
    assert_eq!(bare.collisions, recorded.collisions);
    assert_eq!(bare.snapshots, recorded.snapshots);
    assert_eq!(bare.end, recorded.end);
}

#[test]
fn an_engine_rebuilt_from_a_mid_run_state_continues_identically() {
    for law in [
        Law::PAPER,
        Law::Constant {
            eps: 0.8,
            tc: Some(0.05),
        },
        Law::Elastic,
    ] {
        let config = small(800, 0.25, law, 1e9, 18);
        let mut a = engine_for(&config);
        let run =
            |e: &mut Engine, until: u64, out: &mut Vec<granlog::run::observer::CollisionEvent>| {
                while e.counters().collisions < until {
                    if let Event::Collision(ev) = e.next_event() {
                        out.push(ev);
                    }
                }
            };
        let mut first = Vec::new();
        run(&mut a, 30_000, &mut first);
        let s = a.state();
        let mut b = Engine::from_state(
            &config,
            s.disk_states(),
            s.now,
            s.collisions,
            a.dissipated(),
        );
        let (mut rest_a, mut rest_b) = (Vec::new(), Vec::new());
        run(&mut a, 80_000, &mut rest_a);
        run(&mut b, 80_000, &mut rest_b);
        assert_eq!(rest_a.len(), 50_000);
        assert!(rest_a == rest_b, "{law:?}: the rebuilt engine diverged");
        assert_eq!(a.dissipated().to_bits(), b.dissipated().to_bits());
    }
}

#[test]
fn a_grazing_pair_that_never_approaches_does_not_hang_the_engine() {
    // Disk 0 runs along y = 10; disk 1 rests at y = 11, exactly one diameter away from
    // that line: the predicted contact at t = 5 is tangent (g = 0), and must be dropped
    // rather than predicted again and again.
    let n = 2u64;
    let l: f64 = 20.0;
    let eta = n as f64 * std::f64::consts::PI / (4.0 * l * l);
    let config = granlog::Config {
        n,
        eta,
        ..small(2, 0.1, Law::Elastic, 1e9, 1)
    };
    let disks = vec![
        granlog::physics::collision::DiskState {
            x: 2.0,
            y: 10.0,
            vx: 1.0,
            vy: 0.0,
            t: 0.0,
            count: 0,
        },
        granlog::physics::collision::DiskState {
            x: 7.0,
            y: 11.0,
            vx: 0.0,
            vy: 0.0,
            t: 0.0,
            count: 0,
        },
    ];
    let mut e = Engine::from_state(&config, disks, 0.0, 0, 0.0);
    assert!((e.periodic_box().l - l).abs() < 1e-12);
    e.schedule(granlog::engine::Scheduled::Stop, 100.0);
    for _ in 0..100_000 {
        match e.next_event() {
            Event::Scheduled(granlog::engine::Scheduled::Stop) => {
                assert_eq!(e.counters().collisions, 0);
                return;
            }
            Event::Collision(c) => panic!("tangent pass recorded as a collision: {c:?}"),
            _ => {}
        }
    }
    panic!("the engine is stuck at t = {}", e.now());
}

#[test]
fn the_checker_finds_an_overlap_and_energy_that_does_not_add_up() {
    use granlog::physics::collision::DiskState;
    use granlog::run::check::Checker;
    let config = small(4, 0.05, Law::Elastic, 10.0, 1);
    let disk = |x: f64, y: f64, vx: f64| DiskState {
        x,
        y,
        vx,
        vy: 0.0,
        t: 0.0,
        count: 0,
    };
    // Two disks overlapping by 1 % and flying apart: the engine never collides them.
    let disks = vec![
        disk(1.0, 1.0, -0.1),
        disk(1.99, 1.0, 0.1),
        disk(5.0, 5.0, 0.0),
        disk(5.0, 3.0, 0.0),
    ];
    let engine = Engine::from_state(&config, disks.clone(), 0.0, 0, 0.0);
    let mut checker = Checker::new(&engine, 1.0, 1.0, 1);
    let failure = checker.check(&engine, 0).unwrap_err();
    assert!(failure.contains("disks 0 and 1 overlap"), "{failure}");
    assert_eq!(checker.report().passed, 0);
    // Apart, they pass; an engine claiming energy it never had does not.
    let mut apart = disks;
    apart[1].x = 2.5;
    let engine = Engine::from_state(&config, apart.clone(), 0.0, 0, 0.0);
    let mut checker = Checker::new(&engine, 1.0, 1.0, 1);
    checker.check(&engine, 0).unwrap();
    assert_eq!(checker.report().passed, 1);
    let claimed = Engine::from_state(&config, apart, 0.0, 0, 1e-3);
    let failure = checker.check(&claimed, 0).unwrap_err();
    assert!(failure.contains("energy bookkeeping"), "{failure}");
}

#[test]
fn touching_and_round_off_overlapping_pairs_at_the_start() {
    use granlog::physics::collision::DiskState;
    let config = small(2, 0.01, Law::Constant { eps: 0.5, tc: None }, 10.0, 1);
    let disk = |x: f64, vx: f64| DiskState {
        x,
        y: 3.0,
        vx,
        vy: 0.0,
        t: 0.0,
        count: 0,
    };
    for (gap, approaching) in [
        (1.0, true),
        (1.0 - 1e-15, true),
        (1.0, false),
        (1.0 - 1e-15, false),
    ] {
        let v = if approaching { 1.0 } else { -1.0 };
        let disks = vec![disk(2.0, v), disk(2.0 + gap, -v)];
        let mut engine = Engine::from_state(&config, disks, 0.0, 0, 0.0);
        engine.schedule(granlog::engine::Scheduled::Stop, 0.5);
        match engine.next_event() {
            Event::Collision(c) if approaching => {
                assert_eq!(c.t, 0.0, "gap {gap}");
                assert_eq!(c.g, 2.0);
                // They now fly apart at eps * g and never meet again before the stop.
                assert!(matches!(engine.next_event(), Event::Scheduled(_)));
            }
            Event::Scheduled(_) if !approaching => {}
            other => panic!("gap {gap}, approaching {approaching}: {other:?}"),
        }
    }
}

/// The next collision of `disks` after `now` by brute force: every pair, in each of the
/// nine periodic images around the one nearest at `now`. Returns (t, i, j), i < j.
pub(crate) fn next_collision_brute_force(
    disks: &[granlog::physics::collision::DiskState],
    bx: &granlog::physics::geometry::PeriodicBox,
    sigma: f64,
    now: f64,
) -> (f64, usize, usize) {
    let mut best = (f64::INFINITY, 0, 0);
    for i in 0..disks.len() {
        for j in i + 1..disks.len() {
            let (a, b) = (&disks[i], &disks[j]);
            let t_star = a.t.max(b.t);
            let v = a.velocity() - b.velocity();
            let d = bx.separation(a.position_at(now), b.position_at(now)) - v * (now - t_star);
            for kx in -1..=1 {
                for ky in -1..=1 {
                    let r = d + Vec2::new(kx as f64, ky as f64) * bx.l;
                    if let Some(dt) =
                        granlog::physics::collision::time_to_contact(r, v, sigma * sigma)
                    {
                        if t_star + dt < best.0 {
                            best = (t_star + dt, i, j);
                        }
                    }
                }
            }
        }
    }
    best
}

/// The engine's cells, crossing margins and one-image predictions against brute force:
/// before each of its collisions, the next collision of its current state over all pairs
/// and images is the one it executes (same pair, same time to 1e-9). Brute force starts
/// afresh from the engine's state every time, so chaos cannot make the two drift apart.
/// Boxes of four cells per side (little or no margin) and many; dense, dilute, inelastic.
#[test]
fn every_collision_is_the_one_brute_force_finds_next() {
    let step = |eps_star, g_star| Law::Step { eps_star, g_star };
    let cases = [
        (8, 0.3, Law::Elastic),
        (12, 0.1, Law::Elastic),
        (14, 0.15, step(0.5, 0.5)),
        (30, 0.05, Law::Elastic),
        (60, 0.4, Law::Elastic),
        (40, 0.01, Law::Elastic),
        (200, 0.1, Law::PAPER),
    ];
    let mut regrids = 0;
    for (n, eta, law) in cases {
        let config = small(n, eta, law, 1e9, 5);
        let mut engine = engine_for(&config);
        let bx = engine.periodic_box();
        let nc = engine.derived(&config).cells_per_side;
        let mut done = 0;
        // Enough collisions in the smallest boxes to meet the rare pair that drifts apart
        // in the crossing margins (without the margin's cap, 12 disks at 0.1 go wrong at
        // the 15 278th collision).
        let collisions = if n <= 14 {
            20_000
        } else {
            400_000 / n as usize
        };
        while done < collisions {
            let disks = engine.state().disk_states();
            let expected = next_collision_brute_force(&disks, &bx, config.sigma, engine.now());
            let ev = loop {
                match engine.next_event() {
                    Event::Collision(ev) => break ev,
                    Event::Scheduled(_) => {}
                    Event::Exhausted => panic!("n = {n}, eta = {eta}: out of events"),
                }
            };
            let (t, i, j) = expected;
            assert_eq!(
                (ev.i as usize, ev.j as usize),
                (i, j),
                "n = {n}, eta = {eta}, {nc} cells per side, collision {done}: the engine \
                 collided another pair at {} (brute force: {t})",
                ev.t
            );
            assert!(
                (ev.t - t).abs() <= 1e-9 * (1.0 + t),
                "n = {n}, eta = {eta}, collision {done}: at {} (brute force: {t})",
                ev.t
            );
            done += 1;
        }
        regrids += engine.counters().regrids;
    }
    // The dilute systems widen their grids on the way (the collisions must not change).
    assert!(regrids > 0, "no system rebuilt its grid");
}
