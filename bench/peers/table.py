#!/usr/bin/env python3
"""Table of seakeep vs PyTorch from bench/peers/run.sh's outputs: OUT/rN/{seakeep.txt, pytorch.jsonl,
others.txt} per round and OUT/seakeep_cli.txt. Standard library only.

Each round's row: seakeep = `seakeep bench operators` (src/cli/bench.rs) (train: the faster of 2 epochs; predict: the faster of 2);
PyTorch = torch_peer.py medians (3 epochs after a warm-up, 3 predictions, 50 one-record calls). The summary
takes, per cell, the best round (the machine is shared; a busy neighbour only ever slows a figure down).
"""
import glob
import json
import os
import re
import sys


def f(v, d=2):
    return "-" if v is None else f"{v:.{d}f}"


def load_round(d):
    sk, others = {}, {}
    for line in open(os.path.join(d, "seakeep.txt")):
        m = re.match(r"^(\S+)\s+(\d+)\s+(\d+)\s+([\d.]+)\s+([\d.]+)\s*$", line)
        if m:
            sk[m[1]] = dict(params=int(m[2]), train=float(m[4]), pred=float(m[5]))
    pt = {j["kind"]: j for j in map(json.loads, open(os.path.join(d, "pytorch.jsonl")))}
    for line in open(os.path.join(d, "others.txt")):
        step, cores, _ = line.split()
        side, kinds = step.split(":")
        for k in kinds.split(","):
            others[(side, k)] = float(cores)
    return sk, pt, others


def sk_kind(kind):
    """The seakeep kind a PyTorch row compares with (fno-einsum is a PyTorch-only variant of fno)."""
    return kind[: -len("-einsum")] if kind.endswith("-einsum") else kind


HDR = (f"{'kind':<10} {'round':>5} {'params sk/pt':>15} {'train sk':>9} {'train pt':>9} {'ratio':>6} "
       f"{'pred sk':>8} {'pred pt':>8} {'ratio':>6} {'1 rec pt ms':>11} {'others sk/pt':>12}")


def row(kind, rnd, params, tsk, tpt, psk, ppt, one, osk, opt):
    tr = tsk / tpt if tsk and tpt else None
    pr = ppt / psk if psk and ppt else None
    return (f"{kind:<10} {rnd:>5} {params:>15} {f(tsk, 1):>9} {f(tpt, 1):>9} {f(tr):>6} "
            f"{f(psk):>8} {f(ppt):>8} {f(pr):>6} {f(one, 1):>11} {(f(osk) + '/' + f(opt)):>12}")


def main(out):
    rounds = sorted(glob.glob(os.path.join(out, "r[0-9]*")), key=lambda p: int(p.rsplit("r", 1)[1]))
    data = [load_round(d) for d in rounds]
    cli = {}
    if os.path.exists(os.path.join(out, "seakeep_cli.txt")):
        for line in open(os.path.join(out, "seakeep_cli.txt")):
            m = re.match(r"^(\S+) predicted \S+ for (\d+) records in ([\d.]+) s", line)
            if m and int(m[2]) == 1000:
                cli[m[1]] = float(m[3])
    kinds = list(dict.fromkeys(k for _, pt, _ in data for k in pt))
    print()
    print("seakeep (tch 0.26 / libtorch 2.13.0 CPU) vs PyTorch 2.13.0 eager: same machine, same threads, same")
    print("networks. train = records/s at batch 20 (higher is better); pred = s to predict 1,000 records of 1,000")
    print("points (lower is better). ratio > 1 means seakeep is faster (train sk/pt; pred pt/sk).")
    print("others = cores (of 2) that other processes used during that step: rows with others near 0 are clean.")
    print(HDR)
    print("-" * len(HDR))
    mismatch = []
    for kind in kinds:
        for i, (sk, pt, oth) in enumerate(data, 1):
            if kind not in pt:
                continue
            p, s = pt[kind], sk.get(sk_kind(kind), {})
            if s and s["params"] != p["params"]:
                mismatch.append(kind)
            print(row(kind, i, f"{s.get('params', '-')}/{p['params']}", s.get("train"), p["train_records_per_s"],
                      s.get("pred"), p["predict_1000_s"], p["predict_one_ms"],
                      oth.get(("seakeep", sk_kind(kind))), oth.get(("pytorch", kind))))
    print()
    print(f"best of {len(data)} round(s) per cell (PyTorch: best epoch / prediction / call, as seakeep bench's faster-of-2):")
    print(HDR.replace(" round", "      ").replace("others sk/pt", "pred sk CLI"))
    print("-" * len(HDR))
    for kind in kinds:
        sks = [sk[sk_kind(kind)] for sk, _, _ in data if sk_kind(kind) in sk]
        pts = [pt[kind] for _, pt, _ in data if kind in pt]
        tsk = max((s["train"] for s in sks), default=None)
        psk = min((s["pred"] for s in sks), default=None)
        tpt = max(p.get("train_records_per_s_best", p["train_records_per_s"]) for p in pts)
        ppt = min(p.get("predict_1000_s_best", p["predict_1000_s"]) for p in pts)
        one = min(p.get("predict_one_ms_best", p["predict_one_ms"]) for p in pts)
        params = f"{sks[0]['params'] if sks else '-'}/{pts[0]['params']}"
        line = row(kind, "", params, tsk, tpt, psk, ppt, one, None, None)
        print(line[: -12] + f"{f(cli.get(sk_kind(kind))):>12}")
    print()
    print("pred sk CLI: `seakeep predict` of the NPZ's own 1,000 records (in-process time the CLI reports, one run).")
    print("fno-einsum: PyTorch with the reference FNO code's complex einsum spectral conv instead of seakeep's")
    print("real bmm (same network, same parameters), compared with seakeep's fno.")
    for k in mismatch:
        print(f"WARNING: parameter counts differ for {k}")


if __name__ == "__main__":
    main(sys.argv[1])
