//! `granlog-strips-model`: the speed-up of the parallel engine's rule at P strips on a
//! machine with more cores than this one, from a simulation of the rule itself
//! (docs/performance.md, "The parallel engine past this machine").
//!
//! The model. P lanes in a ring, each with its own core. A lane's events come one after
//! another in simulated time, the gaps exponential with mean 1 (a uniform gas: every
//! lane has the same event rate); each is an edge event with probability `f` (the share
//! of disks in the 2·EDGE edge columns of a strip, f = 2·EDGE·P/C for C cell columns),
//! otherwise an inner event. An event costs the lane a wall time drawn from a gamma law
//! of mean 1 (one serial event) and coefficient of variation `--cost-cv`. As in the engine
//! (`crate::engine::parallel`): a lane runs its events in key order; an edge event runs
//! only once both neighbours' clocks (their earliest events not yet run) are past it, a
//! neighbour's progress seen `--wake` event costs later; while it waits, the lane runs
//! the inner events after it up to its next edge event, and its clock stays at the
//! waiting event. Left out: mail (a disk that crosses a strip edge, a partner across it),
//! late events and their undo, samples and the grid review; and the coordinator, whose
//! cost per collision is added afterwards as a serial bound (see the docs).
//!
//!     cargo build --release --bin granlog-strips-model
//!     target/release/granlog-strips-model --p 2,8,16,64 --n 1e6,1e7,1e8

use std::cmp::Reverse;
use std::collections::{BinaryHeap, VecDeque};

use clap::Parser;

use granlog::rng::Rng;

#[derive(Parser)]
#[command(
    name = "granlog-strips-model",
    about = "Modelled speed-up of the parallel engine's strips on P cores"
)]
struct Args {
    /// Strip counts (comma separated).
    #[arg(long, value_delimiter = ',', default_value = "2,8,16,64")]
    p: Vec<usize>,
    /// System sizes N (comma separated, e.g. 1e6,1e7).
    #[arg(long, value_delimiter = ',', default_value = "1e6,1e7,1e8")]
    n: Vec<f64>,
    /// Cell columns per √N (measured: 1120 columns at N = 10⁶, η = 0.1).
    #[arg(long, default_value_t = 1.12)]
    columns_per_sqrt_n: f64,
    /// Edge columns on each side of a strip (the engine's EDGE).
    #[arg(long, default_value_t = 9)]
    edge: u32,
    /// Fewest columns a strip may have (the engine's MIN_STRIP).
    #[arg(long, default_value_t = 36)]
    min_strip: u32,
    /// Coefficient of variation of an event's wall cost (0: every event costs the same).
    #[arg(long, default_value_t = 0.5)]
    cost_cv: f64,
    /// Delay, in event costs, before a waiting lane sees a neighbour's progress.
    #[arg(long, default_value_t = 0.1)]
    wake: f64,
    /// Events each lane runs (after as many again to settle).
    #[arg(long, default_value_t = 200_000)]
    events: u64,
    /// Lane cost per event over the serial engine's (measured: 1.0 in CPU time).
    #[arg(long, default_value_t = 1.0)]
    lane_cost: f64,
    /// The coordinator's cost per event, in serial events (measured: 0.2).
    #[arg(long, default_value_t = 0.2)]
    coordinator: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// What the simulation of one (P, f) measured.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Outcome {
    /// Share of the lanes' wall time spent running events.
    utilization: f64,
    /// Share of edge events that waited.
    waited: f64,
    /// Mean wait of an edge event that waited, in event costs.
    mean_wait: f64,
}

struct Lane {
    /// Events not yet run or run past the waiting head: (key, edge, run).
    ahead: VecDeque<(f64, bool, bool)>,
    /// Key of the last generated event.
    last: f64,
    /// Busy until this wall time (running an event), or waiting if `None`.
    busy_until: Option<f64>,
    /// Wall time the head began to wait, if it waits.
    wait_began: Option<f64>,
    /// Events run, and the wall time they took.
    events_run: u64,
    busy: f64,
}

struct Sim {
    f: f64,
    shape: u32,
    wake: f64,
    rng: Rng,
    lanes: Vec<Lane>,
    /// Running lanes by the wall time their event ends.
    ends: BinaryHeap<Reverse<(Ordered, usize)>>,
    now: f64,
    edge_events: u64,
    edge_waits: u64,
    wait_total: f64,
}

/// An f64 with a total order (wall times are finite).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ordered(f64);
impl Eq for Ordered {}
impl PartialOrd for Ordered {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Ordered {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

impl Sim {
    fn new(p: usize, f: f64, cost_cv: f64, wake: f64, seed: u64) -> Self {
        let shape = if cost_cv <= 0.0 {
            0
        } else {
            (1.0 / (cost_cv * cost_cv)).round().max(1.0) as u32
        };
        let lanes = (0..p)
            .map(|_| Lane {
                ahead: VecDeque::new(),
                last: 0.0,
                busy_until: None,
                wait_began: None,
                events_run: 0,
                busy: 0.0,
            })
            .collect();
        Sim {
            f,
            shape,
            wake,
            rng: Rng::from_seed(seed),
            lanes,
            ends: BinaryHeap::new(),
            now: 0.0,
            edge_events: 0,
            edge_waits: 0,
            wait_total: 0.0,
        }
    }

    /// An event's wall cost: gamma of mean 1 and shape `shape` (1 if 0).
    fn cost(&mut self) -> f64 {
        if self.shape == 0 {
            return 1.0;
        }
        let k = self.shape;
        let sum: f64 = (0..k).map(|_| -(1.0 - self.rng.uniform()).ln()).sum();
        sum / k as f64
    }

    /// Makes sure lane `l` has at least `want` events ahead.
    fn fill(&mut self, l: usize, want: usize) {
        while self.lanes[l].ahead.len() < want {
            let gap = -(1.0 - self.rng.uniform()).ln();
            let edge = self.rng.uniform() < self.f;
            let lane = &mut self.lanes[l];
            lane.last += gap;
            lane.ahead.push_back((lane.last, edge, false));
        }
    }

    /// Lane `l`'s clock: the key of its earliest event not yet run.
    fn clock(&mut self, l: usize) -> f64 {
        self.fill(l, 1);
        self.lanes[l].ahead[0].0
    }

    fn neighbours(&self, l: usize) -> [usize; 2] {
        let p = self.lanes.len();
        [(l + p - 1) % p, (l + 1) % p]
    }

    /// Starts lane `l`'s next event if it may run one; otherwise leaves it waiting.
    /// Returns whether its clock moved (its head ran).
    fn start(&mut self, l: usize) -> bool {
        self.fill(l, 1);
        let (key, edge, _) = self.lanes[l].ahead[0];
        let safe = !edge || {
            let [a, b] = self.neighbours(l);
            self.clock(a) > key && self.clock(b) > key
        };
        if safe {
            if let Some(began) = self.lanes[l].wait_began.take() {
                self.wait_total += self.now - began;
                self.edge_waits += 1;
            }
            if edge {
                self.edge_events += 1;
            }
            self.lanes[l].ahead.pop_front();
            while self.lanes[l].ahead.front().is_some_and(|e| e.2) {
                self.lanes[l].ahead.pop_front();
            }
            self.run(l);
            return true;
        }
        if self.lanes[l].wait_began.is_none() {
            self.lanes[l].wait_began = Some(self.now);
        }
        // The inner events after the waiting one, up to the next edge event.
        let mut k = 1;
        loop {
            self.fill(l, k + 1);
            let (_, edge, run) = self.lanes[l].ahead[k];
            if edge {
                break;
            }
            if !run {
                self.lanes[l].ahead[k].2 = true;
                self.run(l);
                return false;
            }
            k += 1;
        }
        self.lanes[l].busy_until = None;
        false
    }

    fn run(&mut self, l: usize) {
        let c = self.cost();
        let lane = &mut self.lanes[l];
        lane.busy_until = Some(self.now + c);
        lane.busy += c;
        lane.events_run += 1;
        self.ends.push(Reverse((Ordered(self.now + c), l)));
    }

    /// Runs until every lane has run `events` events; returns the wall time.
    fn go(&mut self, events: u64) -> f64 {
        // Lanes to look again at their next event: at first every idle one, then a
        // waiting lane `wake` after a neighbour's clock moved.
        let mut woken: BinaryHeap<Reverse<(Ordered, usize)>> = (0..self.lanes.len())
            .filter(|&l| self.lanes[l].busy_until.is_none())
            .map(|l| Reverse((Ordered(self.now), l)))
            .collect();
        loop {
            if self.lanes.iter().all(|lane| lane.events_run >= events) {
                return self.now;
            }
            let next_end = self.ends.peek().map(|r| r.0);
            let next_wake = woken.peek().map(|r| r.0);
            let (t, l, is_wake) = match (next_end, next_wake) {
                (Some(e), Some(w)) if w.0 < e.0 => (w.0 .0, w.1, true),
                (Some(e), _) => (e.0 .0, e.1, false),
                (None, Some(w)) => (w.0 .0, w.1, true),
                (None, None) => unreachable!("a lane always runs: the earliest clock is safe"),
            };
            if is_wake {
                woken.pop();
            } else {
                self.ends.pop();
            }
            self.now = t;
            if is_wake && self.lanes[l].busy_until.is_some() {
                continue;
            }
            if !is_wake {
                self.lanes[l].busy_until = None;
            }
            if self.start(l) {
                for v in self.neighbours(l) {
                    if v != l && self.lanes[v].busy_until.is_none() {
                        woken.push(Reverse((Ordered(self.now + self.wake), v)));
                    }
                }
            }
        }
    }
}

/// Simulates P lanes with edge share `f`: the lanes' utilization and waits, measured
/// over the second half of the run.
fn simulate(p: usize, f: f64, cost_cv: f64, wake: f64, events: u64, seed: u64) -> Outcome {
    let mut sim = Sim::new(p, f, cost_cv, wake, seed);
    let warm = sim.go(events);
    let busy0: f64 = sim.lanes.iter().map(|l| l.busy).sum();
    let (e0, w0, t0) = (sim.edge_events, sim.edge_waits, sim.wait_total);
    let end = sim.go(2 * events);
    let busy: f64 = sim.lanes.iter().map(|l| l.busy).sum::<f64>() - busy0;
    let waits = (sim.edge_waits - w0) as f64;
    Outcome {
        utilization: busy / (p as f64 * (end - warm)),
        waited: waits / ((sim.edge_events - e0) as f64).max(1.0),
        mean_wait: if waits > 0.0 {
            (sim.wait_total - t0) / waits
        } else {
            0.0
        },
    }
}

/// Why the arguments make no model, if they do not.
fn refusal(a: &Args) -> Option<String> {
    if a.p.iter().any(|&p| p < 2) {
        return Some(
            "--p: every strip count must be at least 2 (one strip is the serial engine)".into(),
        );
    }
    if a.n.iter().any(|&n| !(n.is_finite() && n >= 1.0)) {
        return Some("--n: every N must be a number of disks, at least 1".into());
    }
    for (name, v) in [
        ("--columns-per-sqrt-n", a.columns_per_sqrt_n),
        ("--lane-cost", a.lane_cost),
        ("--coordinator", a.coordinator),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Some(format!("{name}: must be a positive number, not {v}"));
        }
    }
    for (name, v) in [("--cost-cv", a.cost_cv), ("--wake", a.wake)] {
        if !(v.is_finite() && v >= 0.0) {
            return Some(format!("{name}: must be a number ≥ 0, not {v}"));
        }
    }
    if a.events == 0 || a.edge == 0 {
        return Some("--events and --edge must be at least 1".into());
    }
    None
}

/// Writes a line of the table; a closed standard output ends the program quietly.
fn say(line: impl std::fmt::Display) {
    use std::io::Write;
    if writeln!(std::io::stdout(), "{line}").is_err() {
        std::process::exit(0);
    }
}

fn main() {
    let a = Args::parse();
    if let Some(why) = refusal(&a) {
        eprintln!("granlog-strips-model: {why}");
        std::process::exit(2);
    }
    say(format!(
        "cost cv {}, wake {} events, lane cost {}×, coordinator {} serial events per event, {} events per lane",
        a.cost_cv, a.wake, a.lane_cost, a.coordinator, a.events
    ));
    say("");
    say("| N | columns | P | strip columns | edge share f | lane utilization | edge events that wait | mean wait (events) | speed-up, lanes | speed-up with the coordinator |");
    say("|---|---|---|---|---|---|---|---|---|---|");
    for &n in &a.n {
        let c = (a.columns_per_sqrt_n * n.sqrt()).floor() as u32;
        for &p in &a.p {
            let width = c / p as u32;
            if width < a.min_strip {
                say(format!("| {n:.0e} | {c} | {p} | {width} | | strips too narrow (fewer than {}) | | | | |", a.min_strip));
                continue;
            }
            let f = (2 * a.edge) as f64 / width as f64;
            let o = simulate(p, f, a.cost_cv, a.wake, a.events, a.seed);
            let lanes = p as f64 * o.utilization / a.lane_cost;
            // The coordinator on a core of its own handles at most 1/coordinator events
            // per serial event time.
            let total = lanes.min(1.0 / a.coordinator);
            say(format!(
                "| {n:.0e} | {c} | {p} | {width} | {:.2} % | {:.3} | {:.1} % | {:.1} | ×{lanes:.1} | ×{total:.1} |",
                100.0 * f,
                o.utilization,
                100.0 * o.waited,
                o.mean_wait
            ));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arguments_that_make_no_model_are_refused() {
        let args = |extra: &[&str]| {
            let mut v = vec!["granlog-strips-model"];
            v.extend_from_slice(extra);
            Args::try_parse_from(v).expect("arguments clap accepts")
        };
        assert_eq!(refusal(&args(&[])), None);
        for bad in [
            &["--p", "1"][..],
            &["--p", "0,8"],
            &["--n", "0"],
            &["--wake=-1"],
            &["--coordinator", "0"],
            &["--events", "0"],
        ] {
            assert!(refusal(&args(bad)).is_some(), "{bad:?}");
        }
    }

    #[test]
    fn without_edge_events_no_lane_waits() {
        let o = simulate(8, 0.0, 0.5, 0.1, 20_000, 1);
        assert!((o.utilization - 1.0).abs() < 1e-3, "{o:?}");
        assert_eq!(o.waited, 0.0);
    }

    #[test]
    fn edge_events_cost_more_the_more_there_are() {
        let few = simulate(8, 0.01, 0.5, 0.1, 20_000, 1);
        let many = simulate(8, 0.2, 0.5, 0.1, 20_000, 1);
        assert!(few.utilization < 1.0 && few.waited > 0.0, "{few:?}");
        assert!(many.utilization < few.utilization, "{few:?} {many:?}");
    }

    #[test]
    fn lanes_whose_every_event_is_an_edge_event_still_finish() {
        // The lane with the earliest clock may always run: the simulation never stalls,
        // and the lanes then mostly wait.
        let o = simulate(5, 1.0, 0.0, 0.0, 5_000, 3);
        assert!(o.utilization > 0.0 && o.utilization < 0.9, "{o:?}");
    }

    #[test]
    fn slower_wake_ups_cost_utilization() {
        let quick = simulate(8, 0.05, 0.5, 1.0, 20_000, 2);
        let slow = simulate(8, 0.05, 0.5, 50.0, 20_000, 2);
        assert!(
            slow.utilization < 0.5 * quick.utilization,
            "{quick:?} {slow:?}"
        );
    }
}
