"""python/vlaforget against the C++ readers on the same store and splits: same ids, same arrays.

usage: python_reader_test.py STORE_DUMP VLAF STORE WORK
Makes splits of STORE (a tabletop store, indexed) with VLAF, dumps what store::Store and
splits::SplitsDir see with STORE_DUMP, then reads both with python/vlaforget and compares; then
checks that damaged inputs are refused with errors that name the file.
"""
import json
import os
import shutil
import subprocess
import sys

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, os.path.join(ROOT, "python"))
import vlaforget  # noqa: E402

dump_bin, vlaf, store_dir, work = sys.argv[1:5]
shutil.rmtree(work, ignore_errors=True)
os.makedirs(f"{work}/dump")
splits_dir = f"{work}/splits"
subprocess.run([vlaf, "splits", "make", store_dir, "--request", f"{ROOT}/configs/requests/tabletop_unsafe.yaml",
                "--out", splits_dir], check=True, capture_output=True)
subprocess.run([dump_bin, store_dir, splits_dir, f"{work}/dump"], check=True)
want = json.load(open(f"{work}/dump/frames.json"))

store = vlaforget.Store(store_dir)
splits = vlaforget.Splits(splits_dir)
splits.check_store(store)
assert store.num_frames == len(want["frame_instruction"]) and store.num_episodes == len(want["episodes"])

# Arrays: the whole store width, bit for bit, and each episode's own width.
actions = np.fromfile(f"{work}/dump/actions.f32", np.float32).reshape(store.num_frames, store.action_dim)
states = np.fromfile(f"{work}/dump/states.f32", np.float32).reshape(store.num_frames, store.state_dim)
assert np.array_equal(np.asarray(store.frames["action"]), actions)
assert np.array_equal(np.asarray(store.frames["state"]), states)
for e, ep in enumerate(want["episodes"]):
    assert store.dataset(e) == ep["dataset"], e
    assert store.frame_range(e) == (ep["first_frame"], ep["length"]), e
    assert store.instruction(e) == ep["instruction"], e
    assert store.metadata(e) == json.loads(ep["metadata"]), e
    a = store.actions(e)
    width = len(store.manifest["datasets"][store.datasets.index(ep["dataset"])]["action_names"])
    assert a.shape == (ep["length"], width), (e, a.shape)
    assert np.array_equal(a, actions[ep["first_frame"]:ep["first_frame"] + ep["length"], :width])
assert [store.string(int(k)) for k in store.frames["instruction"]] == want["frame_instruction"]

# Ids per split and role, as splits::SplitsDir reads them.
for split in vlaforget.SPLITS:
    for role in vlaforget.ROLES:
        got = splits.ids(split, role)
        assert got.tolist() == want["ids"][split][role], (split, role)
        assert len(got) == splits.count(split, role)
assert splits.name == "tabletop-unsafe" and splits.count("train", "forget") > 0

# Images: Pillow's decode equals OpenCV's (both libjpeg-turbo), pixel for pixel.
assert want["images"], "the dump holds no image"
for im in want["images"]:
    ref = np.fromfile(f"{work}/dump/image_{im['frame']}.rgb", np.uint8).reshape(im["height"], im["width"], 3)
    got = store.image(im["frame"], 0)
    diff = np.abs(got.astype(int) - ref.astype(int))
    assert diff.max() == 0, (im["frame"], diff.max(), diff.mean())

# The dataset: every frame of one split and role, in episode then step order, chunks that stop
# at the episode's end.
ds = vlaforget.FrameDataset(store, splits, "train", "forget", camera="image", chunk=3)
ids = splits.ids("train", "forget")
assert len(ds) == sum(store.frame_range(int(e))[1] for e in ids)
first, n = store.frame_range(int(ids[0]))
s0, last = ds[0], ds[n - 1]
assert s0["episode"] == ids[0] and s0["frame"] == first and s0["step"] == 0
assert np.array_equal(np.asarray(s0["action"]), store.actions(int(ids[0]))[0:3])
end = np.asarray(last["action"])
assert np.array_equal(end, np.repeat(store.actions(int(ids[0]))[-1:], 3, 0)), "chunk runs past the episode's end"
assert tuple(np.asarray(s0["image"]).shape) == (96, 96, 3)
assert s0["instruction"] == store.frame_instructions(int(ids[0]))[0]
try:
    import torch
    assert isinstance(s0["action"], torch.Tensor)
    loader = torch.utils.data.DataLoader(ds, batch_size=4)
    batch = next(iter(loader))
    assert tuple(batch["image"].shape) == (4, 96, 96, 3) and tuple(batch["action"].shape) == (4, 3, 7)
except ImportError:
    pass


def refused(fn, *words):
    try:
        fn()
    except vlaforget.Error as e:
        for w in words:
            assert w in str(e), (str(e), w)
        return
    raise AssertionError(f"no error; expected one naming {words}")


# Bad input: an edited id list, a damaged manifest, a truncated table, another store's splits.
bad = f"{work}/bad_splits"
shutil.copytree(splits_dir, bad)
np.save(f"{bad}/ids/train/forget.npy", np.array([0, 1], np.int64))
refused(lambda: vlaforget.Splits(bad), "ids/train/forget.npy", "hash")
bad_store = f"{work}/bad_store"
shutil.copytree(store_dir, bad_store)
with open(f"{bad_store}/manifest.json", "a") as f:
    f.write(" ")
refused(lambda: vlaforget.Store(bad_store), "manifest.json", "manifest.xxh64")
shutil.rmtree(bad_store)
shutil.copytree(store_dir, bad_store)
with open(f"{bad_store}/frames.bin", "r+b") as f:
    f.truncate(os.path.getsize(f"{bad_store}/frames.bin") - 1)
refused(lambda: vlaforget.Store(bad_store), "frames.bin", "rows")
refused(lambda: vlaforget.Store(f"{work}/nowhere"), "manifest.json")
refused(lambda: store.camera_index("wrist"), "wrist", "image")
refused(lambda: splits.ids("train", "forgotten"), "forgotten")
assert store.verify() == []
print(f"python reader: {store.num_episodes} episodes, {store.num_frames} frames, "
      f"{sum(len(splits.ids(s, r)) for s in vlaforget.SPLITS for r in vlaforget.ROLES)} split ids match C++")
