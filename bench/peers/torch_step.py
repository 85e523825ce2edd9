"""Sim-GraspNet's training step in PyTorch (CPU), on the exact input burn timed.

    python bench/peers/torch_step.py DIR [--threads 2]

DIR is what `cargo run --release -p graspforge-train --example step_dump -- DIR` wrote: the
network config, burn's timings, the batch's normals, grouping indices, targets and masks, and
burn's initial weights. This script builds the same layers from those weights, checks that
its first loss equals burn's (the same network computes the same function), then times the
same number of Adam steps and prints both timings and their ratio. The grouping indices
(FPS, ball and cylinder queries, 3-NN) are inputs on both sides, as in burn they are computed
outside autodiff; their cost is reported separately by step_dump.
"""
import argparse
import json
import os
import time

import numpy as np
import torch
import torch.nn.functional as F


def load(d, name):
    return torch.from_numpy(np.load(os.path.join(d, name + ".npy")))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    d = a.dir
    cfg = json.load(open(os.path.join(d, "config.json")))
    net, b = cfg["net"], cfg["batch"]
    names = json.load(open(os.path.join(d, "weights.json")))
    params = {}
    for i, (name, shape) in enumerate(names):
        t = load(d, f"w{i}")
        assert list(t.shape) == shape, (name, t.shape, shape)
        params[name] = torch.nn.Parameter(t.clone())
    # Group "sa.0.1.weight" into module "sa.0", layer 1.
    modules = {}
    for name in params:
        parts = name.split(".")
        mod, layer, kind = ".".join(parts[:-2]), int(parts[-2]), parts[-1]
        modules.setdefault(mod, {}).setdefault(layer, {})[kind] = params[name]

    def mlp(mod, x, last_linear):
        layers = modules[mod]
        n = len(layers)
        for i in range(n):
            x = x @ layers[i]["weight"] + layers[i]["bias"]
            if not (last_linear and i == n - 1):
                x = F.relu(x)
        return x

    nl = len(net["sa"])
    sa_group = [load(d, f"sa_group{l}").long() for l in range(nl)]
    sa_rel = [load(d, f"sa_rel{l}") for l in range(nl)]
    fp_idx = [load(d, f"fp_idx{j}").long() for j in range(nl)]
    fp_w = [load(d, f"fp_w{j}") for j in range(nl)]
    seeds, cyl_idx, cyl_local = load(d, "seeds").long(), load(d, "cyl_idx").long(), load(d, "cyl_local")
    normals = load(d, "normals")
    t = {k: load(d, k) for k in ("gcs", "gcs_known", "approach", "approach_known", "grasp", "grasp_known")}
    levels = [net["points"]] + [s["npoint"] for s in net["sa"]]

    def forward():
        feats = [normals]
        for l, sa in enumerate(net["sa"]):
            g = feats[l].index_select(0, sa_group[l])
            y = mlp(f"sa.{l}", torch.cat([sa_rel[l], g], 1), False)
            feats.append(y.view(b * sa["npoint"], sa["nsample"], -1).amax(1))
        x = feats[nl]
        for j in range(nl):
            n = b * levels[nl - j - 1]
            g = x.index_select(0, fp_idx[j])
            c = g.shape[1]
            interp = (g * fp_w[j]).view(n, 3, c).sum(1)
            x = mlp(f"fp.{j}", torch.cat([interp, feats[nl - j - 1]], 1), False)
        aff = mlp("affordance", x, True).view(-1, 1)
        seed = x.index_select(0, seeds)
        res = mlp("approach_res", seed, False)
        approach = mlp("approach_out", res, True)
        seed = seed + res
        g = seed.index_select(0, cyl_idx)
        y = mlp("cylinder", torch.cat([cyl_local, g], 1), False)
        y = y.view(b * net["seeds"], net["cylinder_nsample"], -1).amax(1)
        return aff, approach, mlp("grasp", y, True)

    def masked_mean(x, m):
        return (x * m).sum() / m.sum().clamp_min(1.0)

    def smooth_l1(p, q):
        e = p - q
        a = e.abs()
        return torch.where(a < 1.0, 0.5 * e * e, a - 0.5)

    def bce(x, q):
        return (1.0 - q) * x - F.logsigmoid(x)

    w = cfg["loss_weights"]

    def loss():
        aff, app, gr = forward()
        la = masked_mean(smooth_l1(aff, t["gcs"]), t["gcs_known"])
        lp = masked_mean(bce(app, t["approach"]), t["approach_known"])
        lg = masked_mean(bce(gr, t["grasp"]), t["grasp_known"])
        return la * w["affordance"] + lp * w["approach"] + lg * w["grasp"], (la, lp, lg)

    with torch.no_grad():
        first, parts = loss()
    burn = cfg["burn"]
    rel = abs(first.item() - burn["loss0"]["total"]) / max(abs(burn["loss0"]["total"]), 1e-12)
    assert rel < 1e-4, f"the first loss differs: torch {first.item()} burn {burn['loss0']['total']}"
    opt = torch.optim.Adam(list(params.values()), lr=cfg["lr"], eps=1e-8)

    def step():
        opt.zero_grad(set_to_none=True)
        l, _ = loss()
        l.backward()
        opt.step()
        return l.item()

    losses = [step(), step()]
    t0 = time.perf_counter()
    for _ in range(cfg["steps"]):
        losses.append(step())
    torch_s = (time.perf_counter() - t0) / cfg["steps"]
    # The same network, gradients and Adam: the losses after each step agree too.
    drift = max(abs(a - b) / max(abs(b), 1e-12) for a, b in zip(losses, burn["losses"]))
    assert drift < 1e-4, f"the losses part after some steps: torch {losses} burn {burn['losses']}"
    out = {
        "preset_points": net["points"],
        "batch": b,
        "threads": a.threads,
        "torch": torch.__version__,
        "first_loss_relative_difference": rel,
        "loss_relative_difference_over_steps": drift,
        "burn_ms_per_step": burn["step_seconds"] * 1e3,
        "torch_ms_per_step": torch_s * 1e3,
        "burn_over_torch": burn["step_seconds"] / torch_s,
        "grouping_indices_ms": burn["index_seconds"] * 1e3,
        "losses_burn": burn["losses"],
        "losses_torch": losses,
    }
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"first loss: burn {burn['loss0']['total']:.6f}, torch {first.item():.6f} (relative difference {rel:.1e});"
              f" after {len(losses)} Adam steps the losses still agree to {drift:.1e}")
        print(f"one training step, batch {b}, {net['points']} points, {a.threads} threads:")
        print(f"  burn {out['burn_ms_per_step']:.1f} ms   torch {out['torch_ms_per_step']:.1f} ms   burn/torch {out['burn_over_torch']:.2f}")
        print(f"  (grouping indices, computed once per batch on the CPU: {out['grouping_indices_ms']:.1f} ms)")


if __name__ == "__main__":
    main()
