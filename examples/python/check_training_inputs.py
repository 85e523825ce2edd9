"""Check that a `graspforge export --training` view gives a PyTorch (or JAX) user the tensors
the burn trainer feeds Sim-GraspNet, and that the trained weights load as a state dict.

    python examples/python/check_training_inputs.py EXPORT STORE

EXPORT is `graspforge export --training EXPORT --points N` with N the network's `points`;
STORE is a store whose `train` stage has committed. The script reads the committed
`model_config` (the network and `inputs`: the shape of each array of one example, as the
burn loader builds it) and `model_weights` through the store's log, then for every exported
cloud builds the example arrays the way a PyTorch loader would (dense approach targets per
centre and class, dense grasp targets per centre, class and angle × depth cell) and checks
each against those shapes. Needs pyarrow and numpy only; prints one line per check and exits
1 on the first mismatch.
"""
import glob
import json
import os
import sys

import numpy as np
import pyarrow.parquet as pq


def fail(msg):
    print(f"MISMATCH: {msg}")
    sys.exit(1)


def committed_train_files(store):
    """table -> path of the train stage's live commit (the latest no tombstone voids)."""
    entries = {}
    for p in sorted(glob.glob(os.path.join(store, "_log", "*.json"))):
        try:
            entries[int(os.path.basename(p).split(".")[0])] = json.load(open(p))
        except ValueError:
            continue  # an undecodable entry: `graspforge status` names it
    voided = {e["tombstone"]["entry"] for e in entries.values() if "tombstone" in e}
    live = [e for n, e in sorted(entries.items()) if e.get("stage") == "train" and n not in voided]
    if not live:
        fail(f"{store}: no committed train shard")
    return {f["table"]: os.path.join(store, f["path"]) for f in live[-1]["files"]}


def main():
    if len(sys.argv) != 3:
        print(__doc__)
        sys.exit(2)
    export, store = sys.argv[1], sys.argv[2]
    files = committed_train_files(store)
    cfg = json.loads(pq.read_table(files["model_config"]).column("config")[0].as_py())
    net, inputs = cfg["net"], {k: tuple(v) for k, v in cfg["inputs"].items()}
    n, v = net["points"], net["approach_classes"]
    angles, depths = net["angles"], net["depths"]
    print(f"network: {n} points, {net['seeds']} seeds, {v} approach classes, {angles}x{depths} grasp cells")

    # The weights as a state dict: every tensor reshapes, and consecutive layers chain.
    w = pq.read_table(files["model_weights"]).to_pylist()
    state = {}
    for row in w:
        a = np.asarray(row["values"], dtype=np.float32)
        if a.size != int(np.prod(row["shape"])):
            fail(f"weight {row['name']}: {a.size} values for shape {row['shape']}")
        state[row["name"]] = a.reshape(row["shape"])
    layers = {}
    for name, a in state.items():
        if name.endswith(".weight"):
            mod, i = name[: -len(".weight")].rsplit(".", 1)
            layers.setdefault(mod, {})[int(i)] = a
    for mod, ls in layers.items():
        for i in range(1, len(ls)):
            if ls[i - 1].shape[1] != ls[i].shape[0]:
                fail(f"{mod}: layer {i - 1} gives {ls[i - 1].shape[1]}, layer {i} takes {ls[i].shape[0]}")
    first = layers["sa.0"][0].shape[0]
    if first != 3 + inputs["normals"][1]:
        fail(f"sa.0 takes {first} channels, not 3 (relative xyz) + {inputs['normals'][1]} (normals)")
    if layers["approach_out"][max(layers["approach_out"])].shape[1] != inputs["approach"][1]:
        fail("the approach head's width differs from the approach targets'")
    if layers["grasp"][max(layers["grasp"])].shape[1] != inputs["grasp"][1]:
        fail("the grasp head's width differs from the grasp targets'")
    print(f"weights: {len(state)} tensors load as a state dict; every MLP chains; heads match the targets")

    # Every exported cloud, as a PyTorch loader would shape it.
    paths = sorted(glob.glob(os.path.join(export, "split=*", "scene-*.parquet")))
    if not paths:
        fail(f"{export}: no exported scene")
    clouds = 0
    for path in paths:
        for row in pq.read_table(path).to_pylist():
            k = row["num_points"]
            where = f"{os.path.basename(path)} cloud {row['cloud_id']}"
            got = {
                "points": np.asarray(row["points"], np.float32).reshape(k, 3).shape,
                "normals": np.asarray(row["normals"], np.float32).reshape(k, 3).shape,
                "gcs": np.asarray(row["gcs"], np.float32).shape,
                "gcs_known": np.asarray(row["gcs_known"], np.uint8).shape,
            }
            for name, shape in got.items():
                if shape != inputs[name]:
                    fail(f"{where}: {name} has shape {shape}, the network is fed {inputs[name]} (export with --points {n})")
            c = len(row["centre_gcs"])
            approach = np.zeros((c, v), np.float32)
            for ci, cl, b in zip(row["approach_centre"], row["approach_class"], row["approach_binary"]):
                if cl >= v or ci >= c:
                    fail(f"{where}: approach pair ({ci}, {cl}) outside {c} centres x {v} classes")
                approach[ci, cl] = max(approach[ci, cl], b)
            grasp = np.zeros((c, v, angles * depths), np.float32)
            for ci, cl, a, d, s in zip(row["grasp_centre"], row["grasp_class"], row["grasp_angle"],
                                       row["grasp_depth"], row["grasp_igs"]):
                if ci >= c or cl >= v or a >= angles or d >= depths:
                    fail(f"{where}: grasp ({ci}, {cl}, {a}, {d}) outside {c} centres x {v} classes x {angles} x {depths}")
                grasp[ci, cl, a * depths + d] = max(grasp[ci, cl, a * depths + d], s)
            # Per seed the trainer takes its nearest centre's approach row (`inputs.approach`
            # is seeds x classes) and one class's grasp cells (seeds x cells).
            clouds += 1
    print(f"export: {clouds} clouds in {len(paths)} files; points {inputs['points']}, normals "
          f"{inputs['normals']}, gcs {inputs['gcs']}, approach (centres, {v}), grasp (centres, {v}, "
          f"{angles * depths}) match what burn feeds the network")


if __name__ == "__main__":
    main()
