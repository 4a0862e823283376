#!/usr/bin/env python3
"""PyTorch peer of seakeep's FNO, WNO, DeepONet and GRU paper presets, for a side-by-side speed comparison.

Reads a seakeep dataset NPZ (`t` [nt], `eta` [N, nt], `heave` [N, nt], optional `split`), builds in eager
PyTorch the same networks as seakeep's paper presets (src/operators/{fno,spectral_conv,gru,presets}.rs) and
prints one JSON line per model:

  {"framework":"pytorch","kind":"fno","params":...,"train_records_per_s":...,"predict_1000_s":...,
   "predict_one_ms":...}

Networks (heave response, zero ICs, nt = 1000; parameter counts equal seakeep's):
  fno        paper preset (table S3): grid input [eta, linspace(0, 1)] (2 channels) -> Linear(2, 32) lift,
             4 Fourier layers h <- K h + W h (K: spectral conv on the lowest 50 rfft bins, weights stored
             real [32, 32, 50, 2] and applied as one real bmm per bin, as seakeep does; W: Conv1d(32, 32, 1)),
             ReLU after every layer but the last, no padding, head Linear(32, 128) + ReLU, out Linear(128, 1).
             418,273 parameters. Adam lr 1e-3, weight decay 1e-4 (L2-coupled, as tch's), batch 20.
  fno-einsum the same network with the reference FNO code's complex einsum in the spectral conv (the idiomatic
             PyTorch form; same parameters, stored real and viewed complex).
  fno-bf16   fno, training and predicting under torch.autocast("cpu", dtype=torch.bfloat16) (the loss in
             f32), the peer of seakeep's bf16 training and predictions (`seakeep bench operators --kinds
             fno-bf16`: `TrainOptions::precision` and `Precision::Bf16`).
  gru        paper preset for heave case 1 (table S5): GRU 1 layer x 50 hidden, batch_first, Linear(50, 1)
             head. 8,001 parameters. Adam lr 1e-4, batch 20.
  gru-case2  paper-case2 preset: GRU 2 layers x 200 hidden, Linear(200, 1) head. 363,201 parameters.
  wno        paper preset (tables S4/S7/S9): width 64, 4 layers, db20 level 6, with pytorch_wavelets as the
             authors' WNO code. Adam lr 1e-3, weight decay 1e-6, batch 20.
  deeponet   paper preset for heave (table S2): branch and trunk 3 x 100, sin. Adam lr 1e-4, batch 1,200.
  pod-deeponet  paper preset (table S6): branch 750 x 3 then 100, 100 POD modes. Adam lr 1e-4, batch 1,200.
  deeponet-bf16, pod-deeponet-bf16  the two, training and predicting under autocast as fno-bf16 (seakeep
             trains them in bf16 mixed precision and predicts them in f32).

Measurement (torch.set_num_threads(--threads), default 2), mirroring `seakeep bench operators` (src/cli/bench.rs)'s work sizes:
  training   --train-batches mini-batches of the preset batch size per epoch (FNO 8, GRU 2, as seakeep bench),
             drawn from the training records (split == 0 when the NPZ has `split`, else all), shuffled, MSE
             on normalised data, Adam; one warm-up epoch, then the median of --epochs timed epochs.
  predict    1,000 records (records are reused cyclically if the NPZ has fewer) under torch.no_grad(), in
             chunks of --chunk records (run.sh passes the count `seakeep bench operators` reports for the
             kind on this CPU, predict_chunk in src/operators; without it 16 for the FNO, 256 for the
             GRU), including
             the normalise/denormalise; median of 3.
  one        one-record latency under torch.no_grad(): median of 50 calls after 3 warm-up calls.
  The *_best fields give the fastest epoch / prediction / call as well (seakeep bench operators keeps the faster of 2).

Environment: bench/peers/setup.sh makes bench/peers/.venv with torch 2.13.0 and numpy from PyPI (see there).
"""
import argparse
import json
import math
import statistics
import sys
import time

import numpy as np
import torch
from torch import nn



class SpectralConv1d(nn.Module):
    """seakeep's SpectralConv1d: rfft, complex channel mixing on the lowest `modes` bins, zeros, irfft."""

    def __init__(self, cin, cout, modes, impl="bmm"):
        super().__init__()
        self.cin, self.cout, self.modes, self.impl = cin, cout, modes, impl
        scale = 1.0 / (cin * cout)
        # [in, out, modes, 2] (real, imaginary), both parts U[0, scale) as the original FNO.
        self.weight = nn.Parameter(torch.rand(cin, cout, modes, 2) * scale)

    def forward(self, x):
        b, _, n = x.shape
        i, o, m = self.cin, self.cout, self.modes
        bins = n // 2 + 1
        x_ft = torch.fft.rfft(x, n=n, dim=-1)[:, :, :m]
        if self.impl == "einsum":
            mixed = torch.einsum("bix,iox->box", x_ft, torch.view_as_complex(self.weight))
        else:
            # [batch, in, m, 2] -> [m, batch, 2 * in] as [re..., im...]; one real bmm per bin with
            # [[Wr, Wi], [-Wi, Wr]], exactly seakeep's formulation.
            xr = torch.view_as_real(x_ft).permute(2, 0, 3, 1).reshape(m, b, 2 * i)
            wr = self.weight[..., 0].permute(2, 0, 1)
            wi = self.weight[..., 1].permute(2, 0, 1)
            block = torch.cat([torch.cat([wr, wi], 2), torch.cat([-wi, wr], 2)], 1)
            mixed = torch.view_as_complex(
                xr.bmm(block).view(m, b, 2, o).permute(1, 3, 0, 2).contiguous()
            )
        if m < bins:
            zeros = torch.zeros(b, o, bins - m, dtype=torch.complex64, device=x.device)
            mixed = torch.cat([mixed, zeros], 2)
        return torch.fft.irfft(mixed, n=n, dim=-1)


class Layered(nn.Module):
    """The frame seakeep's Fno and Wno share (src/operators/{fno,wno}.rs, zero ICs, no padding): eta and the
    grid linspace(0, 1) as 2 channels, Linear(2, width) lift, layers h <- K_l h + W_l h (W_l: Conv1d(width,
    width, 1)) with ReLU after every layer but the last, head Linear(width, head_width) + ReLU, out
    Linear(head_width, 1). Subclasses give the integral operator K_l (`integral`)."""

    def __init__(self, width, layers, head_width):
        super().__init__()
        self.lift = nn.Linear(2, width)
        self.pointwise = nn.ModuleList(nn.Conv1d(width, width, 1) for _ in range(layers))
        self.head = nn.Linear(width, head_width)
        self.out = nn.Linear(head_width, 1)

    def forward(self, eta):
        b, nt = eta.shape
        grid = torch.linspace(0.0, 1.0, nt).view(1, 1, nt).expand(b, 1, nt)
        h = torch.cat([eta.unsqueeze(1), grid], 1)  # [batch, 2, nt]
        h = self.lift(h.permute(0, 2, 1)).permute(0, 2, 1)
        last = len(self.pointwise) - 1
        for l, w in enumerate(self.pointwise):
            h = self.integral(l, h) + w(h)
            if l < last:
                h = torch.relu(h)
        h = torch.relu(self.head(h.permute(0, 2, 1)))
        return self.out(h).squeeze(2)


class Fno(Layered):
    """seakeep's Fno (src/operators/fno.rs): K_l the spectral convolution on the lowest `modes` bins."""

    def __init__(self, width=32, layers=4, modes=50, head_width=128, impl="bmm"):
        super().__init__(width, layers, head_width)
        self.spectral = nn.ModuleList(SpectralConv1d(width, width, modes, impl) for _ in range(layers))

    def integral(self, l, h):
        return self.spectral[l](h)


class Gru(nn.Module):
    """seakeep's Gru (src/operators/gru.rs), zero ICs: input 1 channel, stacked GRU, dense head."""

    def __init__(self, hidden, layers):
        super().__init__()
        self.gru = nn.GRU(1, hidden, num_layers=layers, batch_first=True)
        self.head = nn.Linear(hidden, 1)

    def forward(self, eta):
        out, _ = self.gru(eta.unsqueeze(2))
        return self.head(out).squeeze(2)


class Wno(Layered):
    """seakeep's Wno (src/operators/wno.rs), paper preset for heave (tables S4/S7/S9): width 64, 4 wavelet
    layers, db20 at level 6, ReLU, head 128. K_l written as the authors' WNO code writes it:
    pytorch_wavelets' DWT1DForward / DWT1DInverse (mode "symmetric", as pywt and seakeep), channel mixing
    by einsum on the approximation and the coarsest detail band, the finer detail bands passed through
    (WNO v1)."""

    def __init__(self, nt=1000, width=64, layers=4, level=6, wave="db20", head_width=128):
        super().__init__(width, layers, head_width)
        from pytorch_wavelets import DWT1DForward, DWT1DInverse

        self.dwt = DWT1DForward(J=level, wave=wave, mode="symmetric")
        self.idwt = DWT1DInverse(wave=wave, mode="symmetric")
        yl, yh = self.dwt(torch.zeros(1, 1, nt))
        la, ld = yl.shape[-1], yh[-1].shape[-1]
        scale = 1.0 / (width * width)
        self.w_approx = nn.ParameterList(nn.Parameter(torch.rand(width, width, la) * scale) for _ in range(layers))
        self.w_detail = nn.ParameterList(nn.Parameter(torch.rand(width, width, ld) * scale) for _ in range(layers))

    def integral(self, l, h):
        yl, yh = self.dwt(h)
        yh = list(yh)
        yh[-1] = torch.einsum("bix,iox->box", yh[-1], self.w_detail[l])
        approx = torch.einsum("bix,iox->box", yl, self.w_approx[l])
        return self.idwt((approx, yh))[..., : h.shape[-1]]


def mlp(sizes, last_activation):
    """seakeep's Mlp (src/operators/deeponet.rs): Linear layers with Xavier-normal weights and zero biases,
    sin between them (and after the last with last_activation)."""
    layers = []
    for a, b in zip(sizes, sizes[1:]):
        lin = nn.Linear(a, b)
        nn.init.normal_(lin.weight, 0.0, math.sqrt(2.0 / (a + b)))
        nn.init.zeros_(lin.bias)
        layers.append(lin)

    class Sin(nn.Module):
        def forward(self, x):
            return torch.sin(x)

    out = []
    for i, lin in enumerate(layers):
        out.append(lin)
        if i + 1 < len(layers) or last_activation:
            out.append(Sin())
    return nn.Sequential(*out)


class DeepOnet(nn.Module):
    """seakeep's DeepOnet, paper preset for heave (table S2): branch 1000 -> 100 -> 100 -> 100, trunk on the
    time grid (0 to 200 s) 1 -> 100 -> 100 -> 100 with sin after its last layer too, G = branch . trunk + b0."""

    def __init__(self, nt=1000, branch=(100, 100, 100), trunk=(100, 100, 100), time_span=200.0):
        super().__init__()
        self.branch = mlp([nt, *branch], False)
        self.trunk = mlp([1, *trunk], True)
        self.bias = nn.Parameter(torch.zeros(1))
        self.register_buffer("grid", torch.linspace(0.0, time_span, nt).view(-1, 1))

    def forward(self, eta):
        return self.branch(eta) @ self.trunk(self.grid).T + self.bias


class PodDeepOnet(nn.Module):
    """seakeep's PodDeepOnet, paper preset (table S6): branch 1000 -> 750 -> 750 -> 750 -> 100 onto 100 fixed
    POD modes of the training outputs plus their mean (buffers: random orthonormal stand-ins here, the
    cost does not depend on their values)."""

    def __init__(self, nt=1000, branch=(750, 750, 750, 100)):
        super().__init__()
        self.branch = mlp([nt, *branch], False)
        q = branch[-1]
        self.register_buffer("modes", torch.linalg.qr(torch.randn(nt, q))[0].T.contiguous())
        self.register_buffer("mean", torch.zeros(nt))

    def forward(self, eta):
        return self.branch(eta) @ self.modes + self.mean


# kind -> (constructor, batch size, lr, weight decay, batches per training epoch as seakeep bench)
KINDS = {
    "fno": (lambda: Fno(impl="bmm"), 20, 1e-3, 1e-4, 8),
    "fno-einsum": (lambda: Fno(impl="einsum"), 20, 1e-3, 1e-4, 8),
    "fno-bf16": (lambda: Fno(impl="bmm"), 20, 1e-3, 1e-4, 8),
    "gru": (lambda: Gru(50, 1), 20, 1e-4, 0.0, 2),
    "gru-case2": (lambda: Gru(200, 2), 20, 1e-4, 0.0, 2),
    "wno": (lambda: Wno(), 20, 1e-3, 1e-6, 8),
    # seakeep bench trains the DeepONet kinds one batch of 1,200 records an epoch
    "deeponet": (lambda: DeepOnet(), 1200, 1e-4, 0.0, 1),
    "pod-deeponet": (lambda: PodDeepOnet(), 1200, 1e-4, 0.0, 1),
    "deeponet-bf16": (lambda: DeepOnet(), 1200, 1e-4, 0.0, 1),
    "pod-deeponet-bf16": (lambda: PodDeepOnet(), 1200, 1e-4, 0.0, 1),
}


def params(model):
    return sum(p.numel() for p in model.parameters())


def measure(kind, eta, y, train_rows, args):
    make, batch, lr, wd, batches = KINDS[kind]
    torch.manual_seed(args.seed)
    model = make()
    n_params = params(model)
    nb = args.train_batches or batches
    # The training records, reused in turn when the NPZ has fewer than the work size (the DeepONet batch
    # of 1,200 from a 1,000-record NPZ): the cost does not depend on which records they are.
    n_train = batch * nb
    rows = train_rows[np.arange(n_train) % len(train_rows)]
    # Normalisation from the training records (global mean / std, as a scalar normaliser).
    e_mu, e_sd = float(eta[rows].mean()), float(eta[rows].std()) or 1.0
    y_mu, y_sd = float(y[rows].mean()), float(y[rows].std()) or 1.0
    e_tr = torch.from_numpy((eta[rows] - e_mu) / e_sd).float()
    y_tr = torch.from_numpy((y[rows] - y_mu) / y_sd).float()
    opt = torch.optim.Adam(model.parameters(), lr=lr, weight_decay=wd)
    gen = torch.Generator().manual_seed(args.seed)

    bf16 = kind.endswith("-bf16")

    def epoch():
        model.train()
        perm = torch.randperm(n_train, generator=gen)
        losses = []
        t0 = time.perf_counter()
        for s in range(0, n_train, batch):
            idx = perm[s : s + batch]
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                out = model(e_tr[idx])
            err = (out.float() - y_tr[idx]).square().mean(0)
            loss = err.mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.detach())
        loss = float(torch.stack(losses).mean())
        if not math.isfinite(loss):
            sys.exit(f"{kind}: training diverged (loss {loss})")
        return time.perf_counter() - t0

    epoch()  # warm-up: first allocations, lazy initialisation
    epochs = [epoch() for _ in range(args.epochs)]
    train_rate = n_train / statistics.median(epochs)

    model.eval()
    n_pred = args.predict_records
    pick = np.arange(n_pred) % eta.shape[0]
    raw = torch.from_numpy(eta[pick]).float()

    chunk = args.chunk or (16 if kind.startswith("fno") else 256)

    def predict(x):
        with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            xn = (x - e_mu) / e_sd
            parts = [model(xn[s : s + chunk]).float() for s in range(0, xn.shape[0], chunk)]
            return torch.cat(parts, 0) * y_sd + y_mu

    pred = []
    for _ in range(3):
        t0 = time.perf_counter()
        out = predict(raw)
        pred.append(time.perf_counter() - t0)
    assert out.shape == raw.shape
    one = raw[:1]
    for _ in range(3):
        predict(one)
    lat = []
    for _ in range(args.one_calls):
        t0 = time.perf_counter()
        predict(one)
        lat.append(time.perf_counter() - t0)
    return {
        "framework": "pytorch",
        "kind": kind,
        "params": n_params,
        "batch": batch,
        "train_records": n_train,
        "train_records_per_s": round(train_rate, 2),
        "train_records_per_s_best": round(n_train / min(epochs), 2),
        "train_epoch_s": [round(e, 3) for e in epochs],
        "predict_records": n_pred,
        "nt": int(raw.shape[1]),
        "predict_1000_s": round(statistics.median(pred), 3),
        "predict_1000_s_best": round(min(pred), 3),
        "predict_one_ms": round(1e3 * statistics.median(lat), 3),
        "predict_one_ms_best": round(1e3 * min(lat), 3),
        "predict_chunk": chunk,
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("npz")
    ap.add_argument("--kinds", default="fno,gru,gru-case2", help=f"comma list of {list(KINDS)}")
    ap.add_argument("--response", default="heave")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--epochs", type=int, default=3, help="timed epochs after the warm-up epoch")
    ap.add_argument("--train-batches", type=int, default=0, help="batches per epoch (0: seakeep bench's)")
    ap.add_argument("--predict-records", type=int, default=1000)
    ap.add_argument("--one-calls", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--chunk", type=int, default=0, help="records per forward pass when predicting (0: as seakeep)")
    ap.add_argument("--params-only", action="store_true", help="print the parameter counts and exit")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    kinds = [k for k in args.kinds.split(",") if k]
    for k in kinds:
        if k not in KINDS:
            sys.exit(f"unknown kind {k!r}; expected one of {list(KINDS)}")
    if args.params_only:
        for k in kinds:
            print(json.dumps({"framework": "pytorch", "kind": k, "params": params(KINDS[k][0]())}))
        return

    d = np.load(args.npz)
    eta = np.asarray(d["eta"], dtype=np.float32)
    y = np.asarray(d[args.response], dtype=np.float32)
    if eta.shape != y.shape or eta.ndim != 2 or d["t"].shape[0] != eta.shape[1]:
        sys.exit(f"bad NPZ shapes: t {d['t'].shape}, eta {eta.shape}, {args.response} {y.shape}")
    if "split" in d.files:
        train_rows = np.flatnonzero(np.asarray(d["split"]) == 0)
    else:
        train_rows = np.arange(eta.shape[0])
    for k in kinds:
        print(json.dumps(measure(k, eta, y, train_rows, args)), flush=True)


if __name__ == "__main__":
    main()
