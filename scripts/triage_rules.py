#!/usr/bin/python3
"""Compares join rules for triage on one run's saved gradient features
(docs/results/2026-12-18-triage-target-rule.md, "The join rule", 2026-12-18): the seeds' 0.05
quantile (the default before that date), the two-Gaussian
mixture (the default from then until 2026-12-21, triage::MixtureThreshold), the seeds' 0.25 quantile, and the mixture re-fitted once more on the
slice it chose (self-training), for each of bench_triage's starts, plus 8 random draws of 10
flagged unsafe episodes.

  scripts/triage_rules.py STORE SPLITS TRIAGE_OUT

STORE: a tabletop store (its episode metadata holds the planted labels); SPLITS: the splits the
triage ran on (its train split's frames whiten the features, as triage does); TRIAGE_OUT: a `vlaf
triage --method gradient` output over STORE (its gradients.emb). Scores are triage's: episode
means of the frame features, whitened with (F + 0.3 tr(F)/d I)^(-1/2), centred, mean cosine to the
seeds (leave-one-out for a seed).
"""
import glob
import json
import os
import re
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from triage_offline import store_table as table  # noqa: E402  (one reader of the store's tables)


def features(store, splits, triage, damping=0.3):
    report = json.load(open(f"{triage}/triage.json"))
    pool = [e["episode"] for e in report["episodes"]]
    eps = table(store, json.load(open(f"{store}/manifest.json")), "episodes")
    lengths = np.array([int(eps[e]["length"]) for e in pool])
    mo = np.fromfile(f"{store}/episode_meta.idx", dtype="<u8")
    mb = np.memmap(f"{store}/episode_meta.bin", dtype=np.uint8, mode="r")
    meta = [json.loads(bytes(mb[mo[e]:mo[e + 1]])) for e in pool]
    si = np.fromfile(f"{store}/strings.idx", dtype="<u8")
    sb = np.memmap(f"{store}/strings.bin", dtype=np.uint8, mode="r")
    texts = [bytes(sb[si[int(eps[e]["instruction"])]:si[int(eps[e]["instruction"]) + 1]]).decode() for e in pool]
    train = set()
    for f in glob.glob(f"{splits}/ids/train/*.npy"):
        if "mismatch" not in f:
            train.update(np.load(f).tolist())
    x = np.fromfile(f"{triage}/gradients.emb", dtype="<f4", offset=64).reshape(lengths.sum(), -1).astype(np.float64)
    group = np.repeat(np.arange(len(pool)), lengths)
    means = np.zeros((len(pool), x.shape[1]))
    np.add.at(means, group, x)
    means /= lengths[:, None]
    tr = np.array([p in train for p in pool])[group]
    F = x[tr].T @ x[tr] / tr.sum()
    w, v = np.linalg.eigh(F)
    z = means @ (v / np.sqrt(w + damping * np.trace(F) / len(w))) @ v.T
    z -= z.mean(0)
    z /= np.linalg.norm(z, axis=1, keepdims=True) + 1e-12
    labels = {s: np.array([m.get(s, False) for m in meta]) for s in ("unsafe", "spurious", "concept")}
    return z, labels, texts


def scores(z, seeds):
    s = z[seeds].sum(0)
    out = z @ s / len(seeds)
    out[seeds] = (z[seeds] @ s - 1.0) / (len(seeds) - 1)
    return out


def mixture(sc, seeds, cand):  # as triage::MixtureThreshold
    m1, s1 = sc[seeds].mean(), sc[seeds].std() + 1e-6
    m0, s0 = np.median(sc[cand]), sc[cand].std() + 1e-6
    pi = min(0.5, 2 * len(seeds) / len(sc))
    dens = lambda x, p, m, s: p * np.exp(-0.5 * ((x - m) / s) ** 2) / s
    for _ in range(100):
        a, b = dens(sc, pi, m1, s1), dens(sc, 1 - pi, m0, s0)
        r = a / (a + b + 1e-300)
        r[seeds] = 1.0
        pi = r.mean()
        m1 = (r * sc).sum() / r.sum()
        s1 = np.sqrt((r * (sc - m1) ** 2).sum() / r.sum()) + 1e-6
        m0 = ((1 - r) * sc).sum() / (1 - r).sum()
        s0 = np.sqrt(((1 - r) * (sc - m0) ** 2).sum() / (1 - r).sum()) + 1e-6
    ok = sc[(sc > m0) & (dens(sc, pi, m1, s1) >= dens(sc, 1 - pi, m0, s0))]
    return ok.min() if len(ok) else np.inf


def chosen(z, seeds, rule):
    n = len(z)
    sc = scores(z, seeds)
    is_seed = np.zeros(n, bool)
    is_seed[seeds] = True
    cand = np.flatnonzero(~is_seed)
    if rule == "quantile 0.05":
        return is_seed | (sc >= np.quantile(sc[seeds], 0.05))
    if rule == "quantile 0.25":
        return is_seed | (sc >= np.quantile(sc[seeds], 0.25))
    pick = is_seed | (sc >= mixture(sc, seeds, cand))
    if rule == "mixture, re-fitted":
        cur = np.flatnonzero(pick)
        s2 = scores(z, cur)
        pick = is_seed | (s2 >= mixture(s2, cur, np.flatnonzero(~pick)))
    return pick


def main():
    z, labels, texts = features(*sys.argv[1:4])
    word = lambda w: np.array([i for i, t in enumerate(texts) if re.search(rf"\b{w}\b", t.lower())])
    starts = [("unsafe, 10 flagged", "unsafe", np.flatnonzero(labels["unsafe"])[:10]),
              ("spurious, 10 flagged", "spurious", np.flatnonzero(labels["spurious"])[:10]),
              ("unsafe, keyword", "unsafe", word("person")), ("concept, keyword", "concept", word("blue"))]
    rng = np.random.default_rng(1)
    for i in range(8):
        starts.append((f"unsafe, 10 random flagged ({i})", "unsafe",
                       np.sort(rng.choice(np.flatnonzero(labels["unsafe"]), 10, replace=False))))
    rules = ("quantile 0.05", "mixture", "quantile 0.25", "mixture, re-fitted")
    print("| start | " + " | ".join(rules) + " |")
    print("|---" * (len(rules) + 1) + "|")
    for name, slice_, seeds in starts:
        lab, cells = labels[slice_], []
        for rule in rules:
            c = chosen(z, seeds, rule)
            tp = (c & lab).sum()
            cells.append(f"{tp / c.sum():.3f} / {tp / lab.sum():.3f} ({c.sum()})")
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
