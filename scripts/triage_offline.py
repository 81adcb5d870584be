#!/usr/bin/python3
"""Re-scores a triage run's saved gradient features in numpy, to try dampings and layer subsets
without recomputing gradients (docs/results/2026-12-18-triage-target-rule.md, "Choosing, on the quickstart
store").

  scripts/triage_offline.py STORE TRIAGE_OUT SLICE [--features F[:A-B]]... [--damping L]...
                            [--against LABEL] [--seeds-from SPLITS] [--rounds N] [--fdr Q] [--per-file]

STORE: the tabletop store triage ran on (its episode metadata holds the planted labels).
TRIAGE_OUT: a `vlaf triage` output; its seeds are the seeds, its gradients.emb the default features.
SLICE: spurious, unsafe or concept, the planted label the candidates are scored against.
--features: gradients.emb files of runs over the same pool (columns A-B of each), concatenated.
--against LABEL: only candidates with LABEL (or SLICE) count, e.g. spurious against concept.
--seeds-from SPLITS: the forget episodes of these splits (all three) are the seeds instead of the
run's; the run's features serve any request (with --target predicted they do not depend on it).
The run's own refined-slice line is then of its own seeds.
--rounds N: also join by the mixture rule and re-seed with the slice, as `vlaf triage --rule
mixture --rounds N` does (triage/reseed.h), printing each pass's slice against the labels.
--fdr Q: with --rounds, join by the random-set rule at false-discovery rate Q instead
(`vlaf triage --rule random_sets --fdr Q`).
--per-file: whiten and normalise each --features file on its own and score by the mean of the
files' cosines: with the gradients of one run per training checkpoint, TracIn over checkpoints
(equal weights; docs/results/2026-12-21-triage-tracin.md).
Scores are as triage computes them: episode means of the frame features, whitened with
(F + damping * tr(F) / d * I)^(-1/2), F over all frames, centred, cosine to the seeds' mean.
Prints the run's own refined slice against the planted labels (precision, recall, and the ROC-AUC
of its scores), then the candidates' ROC-AUC per damping, re-scored, beside the seeds' own
separation from the candidates (the label-free number `--layer-groups best` chooses a group by).
"""
import argparse
import json
import math
import os

import numpy as np


def store_table(path, manifest, name):
    spec = manifest["tables"][name]
    fields = spec["fields"]
    dtype = np.dtype({"names": [f["name"] for f in fields],
                      "formats": [(f["dtype"], tuple(f["shape"])) if f["shape"] else f["dtype"] for f in fields],
                      "offsets": [f["offset"] for f in fields], "itemsize": spec["stride"]})
    return np.memmap(f"{path}/{spec['file']}", dtype=dtype, mode="r", shape=(spec["rows"],))


def auc(score, label):
    order = np.argsort(score, kind="mergesort")
    rank = np.empty(len(score))
    rank[order] = np.arange(1, len(score) + 1)
    pos = label.sum()
    if pos == 0 or pos == len(label):
        return float("nan")  # one class only: no ranking to judge
    return (rank[label].sum() - pos * (pos + 1) / 2) / (pos * (len(label) - pos))


def mixture_threshold(members, others):
    """triage/influence_scores.cc's MixtureThreshold, in numpy."""
    x = np.concatenate([members, others])
    k = len(members)

    def moments(v, w):
        m = (w * v).sum() / max(w.sum(), 1e-300)
        return m, np.sqrt((w * (v - m) ** 2).sum() / max(w.sum(), 1e-300)) + 1e-6

    def weighted(v, p, m, sd):
        return p * np.exp(-0.5 * ((v - m) / sd) ** 2) / sd

    m1, s1 = moments(members, np.ones(k))
    _, s0 = moments(others, np.ones(len(others)))
    m0 = np.quantile(others, 0.5)
    pi = min(0.5, 2.0 * k / len(x))
    for _ in range(100):
        a, b = weighted(x, pi, m1, s1), weighted(x, 1 - pi, m0, s0)
        r = a / (a + b + 1e-300)
        r[:k] = 1.0
        pi = r.mean()
        m1, s1 = moments(x, r)
        m0, s0 = moments(x, 1 - r)
    ok = (x > m0) & (weighted(x, pi, m1, s1) >= weighted(x, 1 - pi, m0, s0))
    return x[ok].min() if ok.any() else np.nextafter(x.max(), np.inf)


def random_set_z(x, score, current):
    """triage/influence_scores.cc's StandardizedScores against RandomSetNullOf, in numpy: each
    row's score as a z against its score with a random set of as many rows (x unit rows)."""
    n, k = len(x), int(current.sum())
    mean = x @ x.mean(0)
    var = np.maximum(np.einsum("ij,jk,ik->i", x, x.T @ x / n, x) - mean ** 2, 0)
    size = np.where(current, k - 1, k)
    sd = np.sqrt(var * (n - size) / (size * (n - 1)))
    return np.where(sd > 0, (score - mean) / np.where(sd > 0, sd, 1), 0.0)


def fdr_threshold(z, q):
    """triage/influence_scores.cc's FdrThreshold: Benjamini-Hochberg on one-sided normal p-values."""
    order = np.sort(z)[::-1]
    p = 0.5 * np.array([math.erfc(v / math.sqrt(2)) for v in order])
    ok = np.nonzero(p <= q * np.arange(1, len(p) + 1) / len(p))[0]
    return order[ok[-1]] if len(ok) else np.nextafter(order[0], np.inf)


def reseed(x, seeds, label, rounds, fdr=None):
    """Prints each pass of re-seeding: score against the slice, join by the mixture rule (or,
    with fdr, by the random-set rule at that false-discovery rate)."""
    current = seeds
    for p in range(rounds + 1):
        k = int(current.sum())
        score = x @ x[current].sum(0) / k
        score[current] = (score[current] * k - 1) / (k - 1)
        if fdr is None:
            joined = seeds | (score >= mixture_threshold(score[current], score[~current]))
        else:
            z = random_set_z(x, score, current)
            joined = seeds | (z >= fdr_threshold(z[~current], fdr))
        print(f"  pass {p}: scored against {k}, slice {int(joined.sum())}, precision {label[joined].mean():.3f}, "
              f"recall {label[joined].sum() / label.sum():.3f}")
        if (joined == current).all():
            print("  a fixed point")
            return
        current = joined
    print(f"  no fixed point in {rounds} rounds")


def episode_rows(frames, group, n, lengths):
    """Returns damping -> the episodes' unit rows as triage scores them: the means of their frames'
    features, whitened with the damped second moment over all frames (damping 0: plain, as
    `vlaf triage --damping 0`), centred."""
    means = np.zeros((n, frames.shape[1]))
    np.add.at(means, group, frames)
    means /= lengths[:, None]
    fisher = frames.T @ frames / len(frames)
    w, v = np.linalg.eigh(fisher)

    def rows(damping):
        x = means @ (v / np.sqrt(w + damping * np.trace(fisher) / len(w))) if damping > 0 else means.copy()
        x -= x.mean(0)
        return x / (np.linalg.norm(x, axis=1, keepdims=True) + 1e-12)
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("store")
    ap.add_argument("triage")
    ap.add_argument("slice", choices=["spurious", "unsafe", "concept"])
    ap.add_argument("--features", action="append")
    ap.add_argument("--damping", action="append", type=float)
    ap.add_argument("--against")
    ap.add_argument("--seeds-from")
    ap.add_argument("--rounds", type=int)
    ap.add_argument("--fdr", type=float)
    ap.add_argument("--per-file", action="store_true")
    a = ap.parse_args()
    try:
        report = json.load(open(f"{a.triage}/triage.json"))
    except (OSError, ValueError) as e:
        raise SystemExit(f"{a.triage}/triage.json: cannot read a triage report: {e}")
    pool = [e["episode"] for e in report["episodes"]]
    seeds = np.array([e["seed"] for e in report["episodes"]])
    manifest = json.load(open(f"{a.store}/manifest.json"))
    episodes = store_table(a.store, manifest, "episodes")
    lengths = np.array([int(episodes[e]["length"]) for e in pool], dtype=np.int64)
    meta_offsets = np.fromfile(f"{a.store}/episode_meta.idx", dtype="<u8")
    meta_blob = np.memmap(f"{a.store}/episode_meta.bin", dtype=np.uint8, mode="r")
    meta = [json.loads(bytes(meta_blob[meta_offsets[e]:meta_offsets[e + 1]])) for e in pool]
    label = np.array([m.get(a.slice, False) for m in meta])
    keep = ~seeds
    if a.against:
        keep &= label | np.array([m.get(a.against, False) for m in meta])

    chosen = seeds | np.array([e["added"] for e in report["episodes"]])
    own = np.array([e["score"] for e in report["episodes"]])
    print(f"{a.triage}: refined slice {int(chosen.sum())}, precision {label[chosen].mean():.3f}, "
          f"recall {label[chosen].sum() / label.sum():.3f} ({int(label.sum())} planted), "
          f"ROC-AUC of its scores {auc(own[keep], label[keep]):.3f}")
    if a.seeds_from:
        try:
            forget = {int(i) for s in ("train", "val", "test") for i in np.load(f"{a.seeds_from}/ids/{s}/forget.npy")}
        except (OSError, ValueError) as e:
            raise SystemExit(f"{a.seeds_from}: not a `vlaf splits make` directory with ids/*/forget.npy: {e}")
        seeds = np.array([e in forget for e in pool])
        keep = ~seeds
        if a.against:
            keep &= label | np.array([m.get(a.against, False) for m in meta])
    if not a.features and not os.path.exists(f"{a.triage}/gradients.emb"):
        return  # a run without feature rows (the counterfactual method): its own slice is all there is
    columns = []
    for spec in a.features or [f"{a.triage}/gradients.emb"]:
        path, _, cols = spec.partition(":")
        x = np.fromfile(path, dtype="<f4", offset=64)
        if x.size == 0 or x.size % int(lengths.sum()):
            raise SystemExit(f"{path}: {x.size} floats are not rows for the {int(lengths.sum())} frames of "
                             f"{a.triage}'s pool (features of another run or store?)")
        x = x.reshape(int(lengths.sum()), -1)
        lo, hi = map(int, cols.split("-")) if cols else (0, x.shape[1])
        columns.append(x[:, lo:hi].astype(np.float64))
    group = np.repeat(np.arange(len(pool)), lengths)
    # --per-file: each file's rows whitened and normalised on their own, then joined with equal
    # weight, so a cosine of joined rows is the mean of the files' cosines (TracIn over checkpoints).
    blocks = [episode_rows(c, group, len(pool), lengths) for c in columns] if a.per_file else \
        [episode_rows(np.concatenate(columns, axis=1), group, len(pool), lengths)]
    for damping in a.damping or [0.3]:
        x = np.concatenate([b(damping) for b in blocks], axis=1) / math.sqrt(len(blocks))
        score = x @ x[seeds].mean(0)
        k = int(seeds.sum())
        loo = score.copy()
        loo[seeds] = (score[seeds] * k - 1) / (k - 1)
        print(f"damping {damping}: ROC-AUC {auc(score[keep], label[keep]):.3f} "
              f"({int(label[keep].sum())} positives, {int((~label[keep]).sum())} negatives); "
              f"the seeds' leave-one-out ROC-AUC against the candidates {auc(loo, seeds):.3f}")
        if a.rounds is not None:
            reseed(x, seeds, label, a.rounds, a.fdr)


if __name__ == "__main__":
    main()
