"""Fraction of collisions that would be boundary events for P strips of whole cell
columns: a collision whose disk i or j lies in a column at a strip edge (the first or last
column of its strip), positions from the snapshot just before, collisions in the window
of 0.2 collisions per particle after it (disks move about 0.1 free paths).

    python tools/python/examples/boundary_share.py LOG
"""
import sys, numpy as np, granlog
log = granlog.open(sys.argv[1])
C = log.derived["cells_per_side"]; L = log.derived["box_length"]; N = log.config["n"]
w = L / C
Ps = [2, 4, 8, 16, 64]
rows = []
for k in range(0, len(log.snapshots), 10):
    s = log.snapshots[k]
    t0 = s.t
    # records after the snapshot: 0.1 * N collisions (0.2 per particle)
    got = []
    n = 0
    for p in log.iter_collisions(t0, np.inf, piece=1 << 15):
        got.append(p); n += len(p["t"])
        if n >= N // 10: break
    i = np.concatenate([p["i"] for p in got])[: N // 10]; j = np.concatenate([p["j"] for p in got])[: N // 10]
    col = np.floor(s.x / w).astype(np.int64) % C
    out = [k, 2 * s.collisions / N]
    for P in Ps:
        # strips of whole columns: strip q owns columns [q*C//P, (q+1)*C//P)
        edges = set()
        for q in range(P):
            a, b = q * C // P, (q + 1) * C // P - 1
            edges.update([a, b])
        edge = np.isin(col, list(edges))
        frac = np.mean(edge[i] | edge[j])
        out.append(frac)
    rows.append(out)
print("snapshot cpp " + " ".join(f"P={P}" for P in Ps))
for r in rows:
    print(f"{r[0]:3d} {r[1]:7.0f} " + " ".join(f"{x:.4f}" for x in r[2:]))
print("uniform 2P/C:  " + " ".join(f"{2*P/C:.4f}" for P in Ps))
