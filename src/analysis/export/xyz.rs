//! Extended XYZ, one frame per state, as OVITO and ASE read it: the periodic cell
//! (`Lattice`, the box L × L in the plane, σ thick, periodic in x and y only), and per
//! disk its species `X` (the dummy element, which ASE and OVITO both take), position (x, y, 0) wrapped into [0, L), velocity (vx, vy, 0),
//! id and radius σ/2. The frame's comment line also carries `Time`, `collisions` and,
//! for a snapshot, its `index`. Numbers in the shortest form that reads back to the
//! same f64 (so positions read back bit for bit).

use std::io::Write;

use crate::config::Config;
use crate::log::Snapshot;
use crate::physics::theory::box_length;

/// The per-disk columns, in OVITO's and ASE's names.
pub const PROPERTIES: &str = "species:S:1:pos:R:3:velo:R:3:id:I:1:radius:R:1";

/// Writes one frame: of a recorded snapshot (`snapshot`: its index on the comment line)
/// or of a state rebuilt at some time (no index).
pub fn write_frame(
    w: &mut impl Write,
    config: &Config,
    snap: &Snapshot,
    snapshot: bool,
) -> std::io::Result<()> {
    let l = box_length(config.n, config.eta, config.sigma);
    let s = config.sigma;
    let index = if snapshot {
        format!(" index={}", snap.index)
    } else {
        String::new()
    };
    writeln!(w, "{}", snap.len())?;
    writeln!(
        w,
        "Lattice=\"{l:?} 0.0 0.0 0.0 {l:?} 0.0 0.0 0.0 {s:?}\" Properties={PROPERTIES} \
         Time={:?} collisions={}{index} pbc=\"T T F\"",
        snap.time, snap.collisions
    )?;
    let r = 0.5 * s;
    for k in 0..snap.len() {
        writeln!(
            w,
            "X {:?} {:?} 0.0 {:?} {:?} 0.0 {k} {r:?}",
            snap.x[k], snap.y[k], snap.vx[k], snap.vy[k]
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_reads_back_to_the_same_bits() {
        let config = Config {
            n: 2,
            ..Config::default()
        };
        let snap = Snapshot {
            index: 3,
            time: 0.1 + 0.2,
            collisions: 7,
            x: vec![1.0 / 3.0, 2.5e-7],
            y: vec![std::f64::consts::PI, 0.0],
            vx: vec![-1e-300, 1.0],
            vy: vec![2.0, -0.0],
            x_ref: vec![0.0; 2],
            y_ref: vec![0.0; 2],
            t_ref: vec![0.0; 2],
            n_coll: vec![0; 2],
        };
        let mut out = Vec::new();
        write_frame(&mut out, &config, &snap, true).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "2");
        assert!(
            lines[1].contains("Time=0.30000000000000004"),
            "{}",
            lines[1]
        );
        for (k, line) in lines[2..].iter().enumerate() {
            let f: Vec<&str> = line.split(' ').collect();
            assert_eq!(f[0], "X");
            let num = |i: usize| f[i].parse::<f64>().unwrap().to_bits();
            assert_eq!(num(1), snap.x[k].to_bits());
            assert_eq!(num(2), snap.y[k].to_bits());
            assert_eq!(num(4), snap.vx[k].to_bits());
            assert_eq!(num(5), snap.vy[k].to_bits());
            assert_eq!(f[7], k.to_string());
        }
        assert!(lines[1].contains(" index=3 "), "{}", lines[1]);
        // A state rebuilt at a time is no snapshot: no index.
        let mut out = Vec::new();
        write_frame(&mut out, &config, &snap, false).unwrap();
        let text = String::from_utf8(out).unwrap();
        let comment = text.lines().nth(1).unwrap();
        assert!(
            !comment.contains("index=") && comment.contains("collisions="),
            "{comment}"
        );
    }
}
