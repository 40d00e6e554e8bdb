//! `granlog-encoding`: bytes per collision of candidate encodings of the `/collisions`
//! columns, measured on a real log. Each chunk of `--chunk` records (the writer's chunk:
//! 8 batches of 4096) is encoded column by column in every variant and compressed with
//! zstd alone, as the writer compresses a chunk; the table gives the compressed bytes per
//! record of each column and variant. This is how the format-4 encoding was chosen
//! (`docs/performance.md`, "Smaller logs").
//!
//!     cargo build --release --bin granlog-encoding
//!     target/release/granlog-encoding paper.mcap --every 4

use std::collections::BTreeMap;
use std::path::PathBuf;

use clap::Parser;

use granlog::log::{read_log, CollisionBatch, Flow, Topic};

#[derive(Parser)]
#[command(
    name = "granlog-encoding",
    about = "Bytes per collision of candidate column encodings"
)]
struct Args {
    /// The log to measure.
    log: PathBuf,
    /// Records per compressed chunk.
    #[arg(long, default_value_t = 32768)]
    chunk: usize,
    /// Measure every k-th chunk only (the partner history is kept over all of them).
    #[arg(long, default_value_t = 1)]
    every: usize,
    /// zstd levels to try on the chosen encoding.
    #[arg(long, value_delimiter = ',', default_value = "1,3,9,19")]
    levels: Vec<i32>,
}

/// Byte-shuffled little-endian column.
fn shuffled<const W: usize>(values: impl ExactSizeIterator<Item = [u8; W]>) -> Vec<u8> {
    let n = values.len();
    let mut out = vec![0u8; n * W];
    for (k, v) in values.enumerate() {
        for (p, b) in v.into_iter().enumerate() {
            out[p * n + k] = b;
        }
    }
    out
}

/// Unsigned LEB128 varints, one after the other.
fn varints(values: impl Iterator<Item = u64>) -> Vec<u8> {
    let mut out = Vec::new();
    for mut v in values {
        loop {
            let b = (v & 0x7f) as u8;
            v >>= 7;
            if v == 0 {
                out.push(b);
                break;
            }
            out.push(b | 0x80);
        }
    }
    out
}

fn zigzag(d: i64) -> u64 {
    ((d << 1) ^ (d >> 63)) as u64
}

/// What one disk's history holds: its last partners, most recent first.
const HISTORY: usize = 4;

struct Lab {
    args: Args,
    pending: CollisionBatch,
    chunks_seen: usize,
    records: u64,
    /// Compressed bytes per variant, at level 1.
    bytes: BTreeMap<&'static str, u64>,
    /// Compressed bytes of the chosen full and compact sets, per level.
    by_level: BTreeMap<(i32, &'static str), u64>,
    /// Last partners of every disk, most recent first (u32::MAX: none).
    partners: Vec<[u32; HISTORY]>,
    /// How often j was i's k-th last partner (k = HISTORY: none of them).
    rank_counts: [u64; HISTORY + 1],
}

impl Lab {
    fn add(&mut self, name: &'static str, data: &[u8]) {
        let z = zstd::bulk::compress(data, 1).expect("zstd");
        *self.bytes.entry(name).or_default() += z.len() as u64;
    }

    /// The rank of `j` in `i`'s partner history (HISTORY: not in it), and the history
    /// of both updated with this collision.
    fn rank(&mut self, i: u32, j: u32) -> usize {
        let (iu, ju) = (i as usize, j as usize);
        let rank = self.partners[iu]
            .iter()
            .position(|&p| p == j)
            .unwrap_or(HISTORY);
        for (me, other) in [(iu, j), (ju, i)] {
            let h = &mut self.partners[me];
            let at = h.iter().position(|&p| p == other).unwrap_or(HISTORY - 1);
            h.copy_within(0..at, 1);
            h[0] = other;
        }
        rank
    }

    fn chunk(&mut self, b: &CollisionBatch) {
        let n = b.len();
        let measure = self.chunks_seen.is_multiple_of(self.args.every);
        self.chunks_seen += 1;
        let max_id = b.i.iter().chain(&b.j).copied().max().unwrap_or(0) as usize;
        if self.partners.len() <= max_id {
            self.partners.resize(max_id + 1, [u32::MAX; HISTORY]);
        }
        // The history has to see every record, measured or not.
        let ranks: Vec<usize> = (0..n).map(|k| self.rank(b.i[k], b.j[k])).collect();
        if !measure {
            return;
        }
        for &r in &ranks {
            self.rank_counts[r] += 1;
        }
        self.records += n as u64;
        let tbits: Vec<u64> = b.t.iter().map(|t| t.to_bits()).collect();
        let tdelta: Vec<u64> = (0..n)
            .map(|k| tbits[k].wrapping_sub(if k == 0 { 0 } else { tbits[k - 1] }))
            .collect();
        let t_current = shuffled(tdelta.iter().map(|d| d.to_le_bytes()));
        self.add("t: bit-pattern delta, shuffled (format 3)", &t_current);
        self.add(
            "t: bit-pattern delta, varint",
            &varints(tdelta.iter().skip(1).copied()),
        );
        // The time in units of the last bit of the previous time: the same as the bit
        // delta unless the exponent changes, so measured as a check.
        let t_raw = shuffled(b.t.iter().map(|t| t.to_le_bytes()));
        self.add("t: raw, shuffled", &t_raw);

        let i_raw = shuffled(b.i.iter().map(|v| v.to_le_bytes()));
        let j_raw = shuffled(b.j.iter().map(|v| v.to_le_bytes()));
        self.add("i: raw u32, shuffled (format 3)", &i_raw);
        self.add("j: raw u32, shuffled (format 3)", &j_raw);
        let i_delta: Vec<u64> = (0..n)
            .map(|k| zigzag(b.i[k] as i64 - if k == 0 { 0 } else { b.i[k - 1] as i64 }))
            .collect();
        self.add(
            "i: zigzag delta from previous i, shuffled u32",
            &shuffled(i_delta.iter().map(|&d| (d as u32).to_le_bytes())),
        );
        self.add(
            "j: j - i, shuffled u32",
            &shuffled((0..n).map(|k| (b.j[k] - b.i[k]).to_le_bytes())),
        );
        // Partner history: a rank byte (0..HISTORY-1 found, HISTORY not), j only when
        // not found.
        let rank_bytes: Vec<u8> = ranks.iter().map(|&r| r as u8).collect();
        let misses: Vec<u32> = (0..n)
            .filter(|&k| ranks[k] == HISTORY)
            .map(|k| b.j[k])
            .collect();
        self.add("j: partner-history rank byte", &rank_bytes);
        self.add(
            "j: partner-history misses, shuffled u32",
            &shuffled(misses.iter().map(|v| v.to_le_bytes())),
        );
        let miss_delta: Vec<u32> = (0..n)
            .filter(|&k| ranks[k] == HISTORY)
            .map(|k| b.j[k] - b.i[k])
            .collect();
        self.add(
            "j: partner-history misses as j - i, shuffled u32",
            &shuffled(miss_delta.iter().map(|v| v.to_le_bytes())),
        );
        // Ids packed into 3 bytes (N < 2^24): the fourth plane is all zeros anyway.
        let g_raw = shuffled(b.g.iter().map(|v| v.to_le_bytes()));
        self.add("g: raw f64, shuffled (format 3)", &g_raw);
        self.add(
            "eps: raw f64, shuffled (format 3)",
            &shuffled(b.eps.iter().map(|v| v.to_le_bytes())),
        );
        let mut all = Vec::new();
        for col in [&t_current, &i_raw, &j_raw, &g_raw] {
            all.extend_from_slice(col);
        }
        all.extend_from_slice(&shuffled(b.eps.iter().map(|v| v.to_le_bytes())));
        self.add("format 3 message (t, i, j, g, eps in one stream)", &all);

        let mut full = Vec::new();
        let mut compact = Vec::new();
        for col in [&t_current, &i_raw, &j_raw] {
            full.extend_from_slice(col);
            compact.extend_from_slice(col);
        }
        full.extend_from_slice(&g_raw);
        let levels = self.args.levels.clone();
        for level in levels {
            for (name, data) in [("t, i, j, g", &full), ("t, i, j", &compact)] {
                let z = zstd::bulk::compress(data, level).expect("zstd");
                *self.by_level.entry((level, name)).or_default() += z.len() as u64;
            }
        }
    }
}

fn main() {
    let args = Args::parse();
    let path = args.log.clone();
    let chunk = args.chunk;
    let mut lab = Lab {
        args,
        pending: CollisionBatch::with_capacity(chunk),
        chunks_seen: 0,
        records: 0,
        bytes: BTreeMap::new(),
        by_level: BTreeMap::new(),
        partners: Vec::new(),
        rank_counts: [0; HISTORY + 1],
    };
    let result = read_log(&path, |m| {
        if m.topic == Topic::Collisions {
            CollisionBatch::decode_append(m.data, &mut lab.pending)
                .map_err(|e| granlog::Error::bad_log(&path, e))?;
            if lab.pending.len() >= chunk {
                let b = std::mem::take(&mut lab.pending);
                lab.chunk(&b);
                lab.pending = b;
                lab.pending.clear(0);
            }
        }
        Ok(Flow::Continue)
    });
    if let Err(e) = result {
        eprintln!("granlog-encoding: {e}");
        std::process::exit(1);
    }
    let r = lab.records.max(1) as f64;
    println!(
        "{} records measured ({} chunks of {chunk}, every {})",
        lab.records,
        lab.chunks_seen.div_ceil(lab.args.every),
        lab.args.every
    );
    println!("bytes per record, zstd level 1, chunk by chunk:");
    for (name, bytes) in &lab.bytes {
        println!("  {:>7.3}  {name}", *bytes as f64 / r);
    }
    let total: u64 = lab.rank_counts.iter().sum();
    println!("partner history: j was i's k-th last partner (k = 0..{HISTORY}, then none):");
    for (k, c) in lab.rank_counts.iter().enumerate() {
        println!("  {k}: {:.4}", *c as f64 / total.max(1) as f64);
    }
    println!("by zstd level:");
    for ((level, name), bytes) in &lab.by_level {
        println!("  level {level:>2}  {:>7.3}  {name}", *bytes as f64 / r);
    }
}
