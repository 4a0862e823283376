#!/usr/bin/env python3
"""Table of seakeep vs PyTorch from bench/peers/run.sh's outputs: OUT/rN/{seakeep.txt, pytorch.jsonl,
others.txt} per round and OUT/seakeep_cli.txt. Standard library only.

Each round's row: seakeep = `seakeep bench operators` (src/cli/bench.rs) (medians of 3 epochs after the first
and of 3 predictions); PyTorch = torch_peer.py medians (3 epochs after a warm-up, 3 predictions, 50 one-record
calls). The summary takes, per cell, the median over the rounds, and shows the median load beside it.
"""
import glob
import json
import os
import re
import statistics
import sys


def f(v, d=2):
    return "-" if v is None else f"{v:.{d}f}"


def load_round(d):
    sk, others, load = {}, {}, {}
    for line in open(os.path.join(d, "seakeep.txt")):
        m = re.match(r"^(\S+)\s+(\d+)\s+(\d+)\s+([\d.]+)\s+([\d.]+)\s*$", line)
        if m:
            sk[m[1]] = dict(params=int(m[2]), train=float(m[4]), pred=float(m[5]))
    pt = {j["kind"]: j for j in map(json.loads, open(os.path.join(d, "pytorch.jsonl")))}
    for line in open(os.path.join(d, "others.txt")):
        step, cores, _, la = (line.split() + ["nan"])[:4]
        side, kinds = step.split(":")
        for k in kinds.split(","):
            others[(side, k)] = float(cores)
            load[(side, k)] = float(la)
    return sk, pt, others, load


def sk_kind(kind):
    """The seakeep kind a PyTorch row compares with (fno-einsum is a PyTorch-only variant of fno; fno-bf16
    is on both sides)."""
    return kind[: -len("-einsum")] if kind.endswith("-einsum") else kind


HDR = (f"{'kind':<10} {'round':>5} {'params sk/pt':>15} {'train sk':>9} {'train pt':>9} {'ratio':>6} "
       f"{'pred sk':>8} {'pred pt':>8} {'ratio':>6} {'1 rec pt ms':>11} {'others sk/pt':>12} {'load sk/pt':>11}")


def row(kind, rnd, params, tsk, tpt, psk, ppt, one, osk, opt, lsk=None, lpt=None):
    tr = tsk / tpt if tsk and tpt else None
    pr = ppt / psk if psk and ppt else None
    return (f"{kind:<10} {rnd:>5} {params:>15} {f(tsk, 1):>9} {f(tpt, 1):>9} {f(tr):>6} "
            f"{f(psk):>8} {f(ppt):>8} {f(pr):>6} {f(one, 1):>11} {(f(osk) + '/' + f(opt)):>12} "
            f"{(f(lsk, 1) + '/' + f(lpt, 1)):>11}")


def med(v):
    v = [x for x in v if x is not None]
    return statistics.median(v) if v else None


def main(out):
    rounds = sorted(glob.glob(os.path.join(out, "r[0-9]*")), key=lambda p: int(p.rsplit("r", 1)[1]))
    data = [load_round(d) for d in rounds]
    cli = {}
    if os.path.exists(os.path.join(out, "seakeep_cli.txt")):
        for line in open(os.path.join(out, "seakeep_cli.txt")):
            m = re.match(r"^(\S+) predicted \S+ for (\d+) records in ([\d.]+) s", line)
            if m and int(m[2]) == 1000:
                cli[m[1]] = float(m[3])
    kinds = list(dict.fromkeys(k for _, pt, _, _ in data for k in pt))
    print()
    print("seakeep (tch 0.26 / libtorch 2.13.0 CPU) vs PyTorch 2.13.0 eager: same machine, same threads, same")
    print("networks. train = records/s at batch 20 (higher is better); pred = s to predict 1,000 records of 1,000")
    print("points (lower is better). ratio > 1 means seakeep is faster (train sk/pt; pred pt/sk).")
    print("others = cores (of 2) that other processes used during that step: rows with others near 0 are clean;")
    print("load = the 1-minute load average at the end of that step.")
    print(HDR)
    print("-" * len(HDR))
    mismatch = []
    for kind in kinds:
        for i, (sk, pt, oth, la) in enumerate(data, 1):
            if kind not in pt:
                continue
            p, s = pt[kind], sk.get(sk_kind(kind), {})
            if s and s["params"] != p["params"]:
                mismatch.append(kind)
            print(row(kind, i, f"{s.get('params', '-')}/{p['params']}", s.get("train"), p["train_records_per_s"],
                      s.get("pred"), p["predict_1000_s"], p["predict_one_ms"],
                      oth.get(("seakeep", sk_kind(kind))), oth.get(("pytorch", kind)),
                      la.get(("seakeep", sk_kind(kind))), la.get(("pytorch", kind))))
    print()
    print(f"median of {len(data)} round(s) per cell (each cell itself a median within its round):")
    print(HDR.replace(" round", "      ").replace("others sk/pt", "pred sk CLI"))
    print("-" * len(HDR))
    for kind in kinds:
        sks = [sk[sk_kind(kind)] for sk, _, _, _ in data if sk_kind(kind) in sk]
        pts = [pt[kind] for _, pt, _, _ in data if kind in pt]
        tsk = med([s["train"] for s in sks])
        psk = med([s["pred"] for s in sks])
        tpt = med([p["train_records_per_s"] for p in pts])
        ppt = med([p["predict_1000_s"] for p in pts])
        one = med([p["predict_one_ms"] for p in pts])
        lsk = med([la.get(("seakeep", sk_kind(kind))) for _, _, _, la in data])
        lpt = med([la.get(("pytorch", kind)) for _, _, _, la in data])
        params = f"{sks[0]['params'] if sks else '-'}/{pts[0]['params']}"
        line = row(kind, "", params, tsk, tpt, psk, ppt, one, None, None, lsk, lpt)
        print(line[: -24] + f"{f(cli.get(sk_kind(kind))):>12} " + line[-11:])
    print()
    print("pred sk CLI: `seakeep predict` of the NPZ's own 1,000 records (in-process time the CLI reports, one run).")
    print("fno-einsum: PyTorch with the reference FNO code's complex einsum spectral conv instead of seakeep's")
    print("real bmm (same network, same parameters), compared with seakeep's fno. fno-bf16: training and predictions")
    print("in bfloat16 on both sides (seakeep TrainOptions::precision and Precision::Bf16, PyTorch autocast),")
    print("the weights, optimiser and loss in f32.")
    for k in mismatch:
        print(f"WARNING: parameter counts differ for {k}")


if __name__ == "__main__":
    main(sys.argv[1])
