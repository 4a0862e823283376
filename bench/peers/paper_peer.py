#!/usr/bin/env python3
"""PyTorch peer for `seakeep bench paper --peers`: trains the paper-preset FNO or GRU on the same exported
case dataset that seakeep trained on, and prints one JSON line with its accuracy and epoch time.

  paper_peer.py DATA.npz --response heave --kind fno|gru --case 2 --epochs 10 [--threads 2] [--seed 0]

The networks are torch_peer.py's (the same layers and parameter counts as seakeep's presets). The
training mirrors seakeep's trainer (src/operators/trainer.rs): the NPZ's `split` (0 train, 1 validation,
2 test); one mean and one population standard deviation for eta and for the response over the training
records; Adam on the normalised MSE at the preset's batch size, learning rate and L2-coupled weight decay,
with the FNO's StepLR(50, 0.5); the weights of the best validation epoch are the ones tested. Test metrics
are in physical units, averaged over records as seakeep's: per-record MSE, and per-record relative L2
error ||pred - truth|| / ||truth||. Epoch time includes the validation pass, as seakeep's epoch time does.
Zero initial conditions only (cases 1-5).
"""
import argparse
import copy
import json
import math
import statistics
import sys
import time

import numpy as np
import torch

from torch_peer import Fno, Gru, params


def preset(kind, case, response, nt):
    """(model, batch, lr, weight decay, step every, gamma) of seakeep's paper-caseN preset."""
    if kind == "fno":
        modes = min(nt // 2 + 1, 501) if response == "surge" else min(50, nt // 2 + 1)
        return Fno(width=32, layers=4, modes=modes, head_width=128), 20, 1e-3, 1e-4, 50, 0.5
    if kind == "gru":
        layers, hidden, lr = {1: (1, 50, 1e-4), 2: (2, 200, 1e-4)}.get(case, (2, 200, 1e-5))
        return Gru(hidden, layers), 20, lr, 0.0, None, 1.0
    sys.exit(f"unknown kind {kind!r}: fno or gru")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("npz")
    ap.add_argument("--response", default="heave")
    ap.add_argument("--kind", required=True)
    ap.add_argument("--case", type=int, required=True)
    ap.add_argument("--epochs", type=int, required=True)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.case > 5:
        sys.exit("the PyTorch peer covers zero initial conditions (cases 1-5) only")
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)

    d = np.load(args.npz)
    eta = np.asarray(d["eta"], dtype=np.float32)
    y = np.asarray(d[args.response], dtype=np.float32)
    split = np.asarray(d["split"])
    rows = [np.flatnonzero(split == s) for s in (0, 1, 2)]
    tr, va, te = rows
    e_mu, e_sd = float(eta[tr].mean()), float(eta[tr].std()) or 1.0
    y_mu, y_sd = float(y[tr].mean()), float(y[tr].std()) or 1.0
    enc = lambda a, mu, sd, idx: torch.from_numpy((a[idx] - mu) / sd).float()
    e_tr, y_tr = enc(eta, e_mu, e_sd, tr), enc(y, y_mu, y_sd, tr)
    e_va, y_va = enc(eta, e_mu, e_sd, va), enc(y, y_mu, y_sd, va)

    model, batch, lr, wd, step, gamma = preset(args.kind, args.case, args.response, eta.shape[1])
    opt = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=wd)
    sched = torch.optim.lr_scheduler.StepLR(opt, step, gamma) if step else None
    gen = torch.Generator().manual_seed(args.seed)
    n = len(tr)
    best = (math.inf, 0, copy.deepcopy(model.state_dict()))
    epoch_s = []
    started = time.perf_counter()
    for epoch in range(1, args.epochs + 1):
        t0 = time.perf_counter()
        model.train()
        perm = torch.randperm(n, generator=gen)
        for s in range(0, n, batch):
            idx = perm[s : s + batch]
            loss = (model(e_tr[idx]) - y_tr[idx]).square().mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
        if sched:
            sched.step()
        model.eval()
        with torch.no_grad():
            val = float((model(e_va) - y_va).square().mean()) if len(va) else float(loss)
        if not math.isfinite(val):
            sys.exit(f"diverged at epoch {epoch}")
        if val < best[0]:
            best = (val, epoch, copy.deepcopy(model.state_dict()))
        epoch_s.append(time.perf_counter() - t0)
    train_s = time.perf_counter() - started

    model.load_state_dict(best[2])
    model.eval()
    with torch.no_grad():
        pred = model(torch.from_numpy((eta[te] - e_mu) / e_sd).float()).double().numpy() * y_sd + y_mu
    truth = y[te].astype(np.float64)
    err = pred - truth
    mse = float(np.mean(np.mean(err**2, axis=1)))
    rel = float(np.mean(np.linalg.norm(err, axis=1) / np.maximum(np.linalg.norm(truth, axis=1), 1e-12)))
    print(json.dumps({
        "framework": "pytorch",
        "torch": torch.__version__,
        "kind": args.kind,
        "params": params(model),
        "epochs": args.epochs,
        "best_epoch": best[1],
        "train_s": round(train_s, 3),
        # the first epoch is a warm-up (allocations, lazy set-up) when there are three or more, as seakeep's side
        "epoch_s_median": round(statistics.median(epoch_s[1:] if len(epoch_s) >= 3 else epoch_s), 4),
        "test_mse": mse,
        "test_rel_l2": rel,
        "n_train": int(n),
        "n_test": int(len(te)),
    }), flush=True)


if __name__ == "__main__":
    main()
