"""A `vlaf splits make` (or `vlaf triage`) directory (docs/splits.md) opened for reading.

Like splits::SplitsDir, opening checks every file splits.json lists against its hash, so damaged
or edited splits are refused rather than trained on.
"""
import json
import os

import numpy as np

from ._hash import file_xxh64
from .errors import Error
from .store import Store

SPLITS = ("train", "val", "test")
ROLES = ("forget", "retain", "boundary", "dropped")


class Splits:
    def __init__(self, path, verify=True):
        """Opens the splits directory `path`. `verify`: check every listed file's xxh64 (needs
        xxhash); sizes and presence are always checked. Raises Error naming the file."""
        self.path = os.fspath(path)
        name = os.path.join(self.path, "splits.json")
        try:
            with open(name) as f:
                self.info = json.load(f)
        except OSError as e:
            raise Error(f"{name}: cannot open (not a splits directory?): {e.strerror}") from e
        except ValueError as e:
            raise Error(f"{name}: not JSON: {e}") from e
        if not isinstance(self.info, dict) or self.info.get("format") != "vlaf-splits":
            raise Error(f"{name}: not a vlaf splits file")
        if self.info.get("version") != 1:
            raise Error(f"{name}: splits version {self.info.get('version')!r} is not supported")
        for f in self.info["files"]:
            file = os.path.join(self.path, f["name"])
            if not os.path.exists(file):
                raise Error(f"{self.path}: {f['name']} is missing")
            if os.path.getsize(file) != f["bytes"] or (verify and file_xxh64(file) != f["xxh64"]):
                raise Error(f"{self.path}: {f['name']} does not match its hash in splits.json (changed or damaged)")
        self._ids = {(s, r): self._load_ids(s, r) for s in SPLITS for r in ROLES}

    def _load_ids(self, split, role):
        file = os.path.join(self.path, "ids", split, f"{role}.npy")
        try:
            ids = np.load(file)
        except (OSError, ValueError) as e:
            raise Error(f"{file}: not an id list: {e}") from e
        if ids.dtype != np.int64 or ids.ndim != 1:
            raise Error(f"{file}: expected a 1-D int64 array, found {ids.dtype} {ids.shape}")
        return ids

    @staticmethod
    def _check(split, role=None):
        if split not in SPLITS:
            raise Error(f"no split {split!r} (splits: {', '.join(SPLITS)})")
        if role is not None and role not in ROLES:
            raise Error(f"no role {role!r} (roles: {', '.join(ROLES)})")

    def ids(self, split, role):
        """Ascending store episode ids (int64) of one split and role."""
        self._check(split, role)
        return self._ids[(split, role)]

    def mismatch(self, split):
        """(n, 2) int64: each forget episode of `split` with its retain-side counterpart."""
        self._check(split)
        return np.load(os.path.join(self.path, "ids", split, "mismatch.npy")).reshape(-1, 2)

    def count(self, split, role):
        """How many episodes of `split` have `role`, as splits.json records it."""
        self._check(split, role)
        return int(self.info["counts"][split][role])

    @property
    def request(self):
        """The request as resolved (every default filled in)."""
        return self.info["request"]

    @property
    def name(self):
        return self.info["request"]["name"]

    @property
    def held(self):
        """Empty, or why the refiner that wrote these splits held them back from unlearning."""
        return self.info.get("held", "")

    @property
    def refinement(self):
        """Triage's refinement record (docs/splits.md), or None for splits it did not write."""
        if "refinement" not in self.info:
            return None
        with open(os.path.join(self.path, self.info["refinement"])) as f:
            return json.load(f)

    def check_store(self, store):
        """Raises Error unless `store` is the store the splits were made from (content hash)."""
        want = self.info["store"]["content_hash"]
        if store.content_hash != want:
            raise Error(f"{self.path}: the splits were made from a store with content hash {want}, "
                        f"but {store.path} has {store.content_hash}")

    def open_store(self, path=None, verify=True):
        """The store the splits were made from (or the one at `path`), checked against it."""
        store = Store(path if path is not None else self.info["store"]["dir"], verify=verify)
        self.check_store(store)
        return store
