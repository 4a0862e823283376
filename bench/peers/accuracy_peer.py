#!/usr/bin/env python3
"""neuraloperator peer for `seakeep bench accuracy --peers`: trains neuraloperator's FNO on the same exported
case dataset under the same training budget, and prints one JSON line with its test accuracy and its
validation curve (relative L2; for tension, of the fluctuation about each record's mean).

  accuracy_peer.py DATA.npz --response heave --case 2 --budget-s 1200 --clock cpu [--threads 2] [--seed 0]

The network is neuraloperator's `FNO` (1-D, 50 rfft bins, 501 for surge, as seakeep's paper preset;
hidden_channels=32, n_layers=4, a 128-wide projection as seakeep's head, its default lifting), fed eta (+ the 6 initial
conditions repeated along time for cases 6-10); neuraloperator appends the [0, 1] time grid itself (its
default positional embedding), so the network sees the same channels as seakeep's FNO. Training mirrors
seakeep's trainer (src/operators/trainer.rs) with the paper-caseN FNO preset: the NPZ's `split` (0 train,
1 validation, 2 test); one mean and one population standard deviation for eta and the response, one
per IC channel, over the training records; Adam (lr 1e-3, L2-coupled weight decay 1e-4, StepLR 50 / 0.5)
on the normalised MSE, batch 20, until the budget is spent (CPU seconds of this process, or wall
seconds); the weights of the best validation epoch are tested. Test metrics are seakeep's: per-record
MSE, relative L2 ||pred - truth|| / ||truth||, and the relative L2 of each record's fluctuation about its
own mean, in physical units, averaged over records.
"""
import argparse
import copy
import json
import sys
import time

import numpy as np
import torch


def rel_l2(pred, truth):
    return (np.linalg.norm(pred - truth, axis=1) / np.maximum(np.linalg.norm(truth, axis=1), 1e-30)).mean()


def fluct_rel_l2(pred, truth):
    p = pred - pred.mean(axis=1, keepdims=True)
    t = truth - truth.mean(axis=1, keepdims=True)
    return rel_l2(p, t)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("npz")
    ap.add_argument("--response", default="heave")
    ap.add_argument("--case", type=int, required=True)
    ap.add_argument("--budget-s", type=float, required=True)
    ap.add_argument("--clock", choices=["cpu", "wall"], default="cpu")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    try:
        from neuralop.models import FNO
    except ImportError as e:
        sys.exit(f"neuraloperator is not installed in this Python ({e}); run bench/peers/setup.sh")
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    clock = time.process_time if args.clock == "cpu" else time.perf_counter

    d = np.load(args.npz)
    eta = np.asarray(d["eta"], dtype=np.float32)
    y = np.asarray(d[args.response], dtype=np.float32)
    ic = np.asarray(d["ic"], dtype=np.float32)
    split = np.asarray(d["split"])
    rows = [np.flatnonzero(split == s) for s in (0, 1, 2)]
    n, nt = eta.shape
    varying = args.case >= 6
    tr = rows[0]
    e_m, e_s = eta[tr].mean(), eta[tr].std()
    y_m, y_s = y[tr].mean(), y[tr].std()
    c_m, c_s = ic[tr].mean(axis=0), ic[tr].std(axis=0)
    c_s = np.where(c_s > 1e-12, c_s, 1.0)

    def inputs(idx):
        parts = [((eta[idx] - e_m) / e_s)[:, None, :]]
        if varying:
            c = (ic[idx] - c_m) / c_s
            parts.append(np.broadcast_to(c[:, :, None], (len(idx), 6, nt)))
        return torch.from_numpy(np.ascontiguousarray(np.concatenate(parts, axis=1)))

    x = [inputs(r) for r in rows]
    t = [torch.from_numpy((y[r] - y_m) / y_s)[:, None, :] for r in rows]
    modes = min(nt // 2 + 1, 501) if args.response == "surge" else min(50, nt // 2 + 1)
    # neuraloperator keeps n_modes // 2 + 1 rfft bins along the last axis: 2 (modes - 1) keeps seakeep's
    # `modes` bins. projection_channel_ratio 4: a 128-wide projection, as seakeep's head.
    model = FNO(n_modes=(2 * (modes - 1),), hidden_channels=32, in_channels=x[0].shape[1], out_channels=1,
                n_layers=4, projection_channel_ratio=4)
    # real parameters, as seakeep counts them (a complex weight is two)
    params = sum(p.numel() * (2 if p.is_complex() else 1) for p in model.parameters())
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=50, gamma=0.5)

    def predict(i):
        model.eval()
        with torch.no_grad():
            out = torch.cat([model(x[i][s:s + 256]) for s in range(0, len(x[i]), 256)])
        model.train()
        return out[:, 0, :].numpy() * y_s + y_m

    start_clock, start_wall = clock(), time.perf_counter()
    best, best_epoch, epoch, iterations, curve = float("inf"), 0, 0, 0, []
    best_state = copy.deepcopy(model.state_dict())
    spent = False
    while not spent:
        perm = torch.randperm(len(tr))
        for s in range(0, len(tr), 20):
            b = perm[s:s + 20]
            opt.zero_grad()
            loss = torch.mean((model(x[0][b]) - t[0][b]) ** 2)
            loss.backward()
            opt.step()
            iterations += 1
            if clock() - start_clock >= args.budget_s:
                spent = True
                break
        sched.step()
        epoch += 1
        val_pred = predict(1)
        val_mse = float(np.mean(((val_pred - y[rows[1]]) / y_s) ** 2))
        score = fluct_rel_l2 if args.response == "tension" else rel_l2
        curve.append((clock() - start_clock, float(score(val_pred, y[rows[1]]))))
        if val_mse < best:
            best, best_epoch, best_state = val_mse, epoch, copy.deepcopy(model.state_dict())
    train_s = time.perf_counter() - start_wall
    cpu_s = time.process_time() - start_clock if args.clock == "cpu" else float("nan")
    model.load_state_dict(best_state)
    pred, truth = predict(2), y[rows[2]]
    trivial = np.broadcast_to(y[tr].mean(axis=0), truth.shape)
    print(json.dumps({
        "params": params, "epochs": epoch, "iterations": iterations, "best_epoch": best_epoch,
        "train_s": train_s, "cpu_s": cpu_s,
        "test_mse": float(np.mean((pred - truth) ** 2)), "test_rel_l2": float(rel_l2(pred, truth)),
        "test_fluct_rel_l2": float(fluct_rel_l2(pred, truth)),
        "trivial_mse": float(np.mean((trivial - truth) ** 2)), "trivial_rel_l2": float(rel_l2(trivial, truth)),
        "curve": curve,
    }))


if __name__ == "__main__":
    main()
