"""One split and role of a store, frame by frame, for training in PyTorch.

A torch.utils.data.Dataset when torch is installed (then its samples hold tensors); a plain
indexable sequence of numpy samples otherwise.
"""
import numpy as np

from .errors import Error

try:
    import torch
    from torch.utils.data import Dataset as _Base
except ImportError:  # numpy-only use: the same samples, as numpy arrays
    torch = None
    _Base = object


class FrameDataset(_Base):
    """Every frame of the episodes of `splits`' `split` x `role` (or of `episodes`, an id list),
    in episode-id then step order. A sample is a dict:
      image        uint8 (H, W, 3) RGB of `camera` (omitted when camera is None)
      state        float32 (S_dataset,)
      action       float32 (chunk, A_dataset): this step's action and the next chunk - 1, the
                   episode's last action repeated past its end (so a chunk never crosses episodes)
      instruction  str, this step's instruction
      episode, frame, step  int
    `datasets`: keep only episodes of these dataset names (a policy's action space is one
    dataset's). `transform`: applied to each sample dict."""

    def __init__(self, store, splits=None, split="train", role="retain", episodes=None, camera=0,
                 chunk=1, datasets=None, transform=None):
        if episodes is None:
            if splits is None:
                raise Error("FrameDataset: give splits (with split and role) or episodes")
            splits.check_store(store)
            episodes = splits.ids(split, role)
        if chunk < 1:
            raise Error(f"FrameDataset: chunk must be >= 1, not {chunk}")
        self.store, self.camera, self.chunk, self.transform = store, camera, chunk, transform
        if camera is not None:
            store.camera_index(camera)
        keep = [int(e) for e in episodes if datasets is None or store.dataset(int(e)) in datasets]
        self.episodes = np.asarray(keep, np.int64)
        firsts = [store.frame_range(e) for e in keep]
        self._first = np.array([f for f, _ in firsts], np.int64)
        self._length = np.array([n for _, n in firsts], np.int64)
        self._offsets = np.concatenate([[0], np.cumsum(self._length)]).astype(np.int64)

    def __len__(self):
        return int(self._offsets[-1])

    def __getitem__(self, i):
        if not -len(self) <= i < len(self):
            raise IndexError(i)
        i %= len(self)
        k = int(np.searchsorted(self._offsets, i, side="right")) - 1
        e, step = int(self.episodes[k]), i - int(self._offsets[k])
        first, n = int(self._first[k]), int(self._length[k])
        frame = first + step
        s = self.store
        a_dim = s._width(e, "action")
        rows = np.minimum(np.arange(frame, frame + self.chunk), first + n - 1)
        sample = {
            "action": np.array(s.frames["action"][rows, :a_dim], np.float32),
            "state": (np.array(s.frames["state"][frame, :s._width(e, "state")], np.float32)
                      if s.state_dim else np.zeros(0, np.float32)),
            "instruction": s.string(int(s.frames["instruction"][frame])),
            "episode": e, "frame": frame, "step": step,
        }
        if self.camera is not None:
            sample["image"] = s.image(frame, self.camera)
        if torch is not None:
            for key in ("action", "state", "image"):
                if key in sample:
                    sample[key] = torch.from_numpy(np.ascontiguousarray(sample[key]))
        if self.transform is not None:
            sample = self.transform(sample)
        return sample
