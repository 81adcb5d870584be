"""A vlaforget store (docs/store-format.md) opened for reading, its tables memory-mapped.

Like store::Store, opening checks the manifest against manifest.xxh64 and every table's size
against the manifest, not the tables' hashes (`verify()` does that). Episode, frame, string and
dataset ids are row indices, the same ones the C++ reader and the splits use.
"""
import io
import json
import os

import numpy as np

from ._hash import file_xxh64
from .errors import Error


class Store:
    """Read-only; safe to share between the worker processes of a DataLoader (each maps anew)."""

    def __init__(self, path, verify=True):
        """Opens the store directory `path`. `verify`: check manifest.json's hash (needs xxhash).
        Raises Error naming the file when something is missing, damaged or of another size."""
        self.path = os.fspath(path)
        self.manifest = self._read_manifest(verify)
        self.episodes = self._table("episodes")
        self.frames = self._table("frames")
        self._strings_idx = self._index("strings.idx", self.manifest["counts"]["strings"] + 1)
        self._strings = self._blob(self.manifest["blobs"]["strings"])
        self._meta_idx = self._index("episode_meta.idx", len(self.episodes) + 1)
        self._meta = self._blob(self.manifest["blobs"]["episode_metadata"])
        parts = self.manifest["blobs"]["images"]
        self._parts = [self._blob(p) for p in ([parts] if isinstance(parts, str) else parts)]
        self._part_starts = np.cumsum([0] + [len(p) for p in self._parts])
        self.cameras = [c["name"] for c in self.manifest["schema"]["cameras"]]
        self.datasets = [d["name"] for d in self.manifest["datasets"]]

    # -- opening ---------------------------------------------------------------------------
    def _file(self, name):
        return os.path.join(self.path, name)  # an absolute name (a referenced shard) stays itself

    def _read_manifest(self, verify):
        name = self._file("manifest.json")
        try:
            with open(name, "rb") as f:
                raw = f.read()
        except OSError as e:
            raise Error(f"{name}: cannot open (not a store?): {e.strerror}") from e
        if verify:
            try:
                want = open(self._file("manifest.xxh64")).read().strip()
            except OSError as e:
                raise Error(f"{self._file('manifest.xxh64')}: cannot open: {e.strerror}") from e
            if file_xxh64(name) != want:
                raise Error(f"{name}: does not match manifest.xxh64 (changed or damaged)")
        try:
            manifest = json.loads(raw)
        except ValueError as e:
            raise Error(f"{name}: not JSON: {e}") from e
        if not isinstance(manifest, dict) or manifest.get("format") != "vlaforget-store":
            raise Error(f"{name}: not a vlaforget store manifest")
        return manifest

    def _table(self, name):
        spec = self.manifest["tables"][name]
        fields = spec["fields"]
        dtype = np.dtype({
            "names": [f["name"] for f in fields],
            "formats": [(f["dtype"], tuple(f["shape"])) if f["shape"] else f["dtype"] for f in fields],
            "offsets": [f["offset"] for f in fields],
            "itemsize": spec["stride"],
        })
        file = self._file(spec["file"])
        size = os.path.getsize(file) if os.path.exists(file) else -1
        if size != spec["rows"] * spec["stride"]:
            raise Error(f"{file}: {size} bytes, the manifest says {spec['rows']} rows x {spec['stride']}")
        if spec["rows"] == 0:
            return np.zeros(0, dtype)
        return np.memmap(file, dtype=dtype, mode="r", shape=(spec["rows"],))

    def _index(self, name, rows):
        file = self._file(name)
        if not os.path.exists(file) or os.path.getsize(file) != rows * 8:
            raise Error(f"{file}: missing or not {rows} offsets")
        return np.fromfile(file, dtype="<u8")

    def _blob(self, name):
        file = self._file(name)
        if not os.path.exists(file):
            raise Error(f"{file}: missing")
        if os.path.getsize(file) == 0:  # numpy cannot map an empty file
            return np.zeros(0, np.uint8)
        return np.memmap(file, dtype=np.uint8, mode="r")

    # -- sizes -----------------------------------------------------------------------------
    @property
    def num_episodes(self):
        return len(self.episodes)

    @property
    def num_frames(self):
        return len(self.frames)

    @property
    def action_dim(self):
        return int(self.manifest["schema"]["action_dim"])

    @property
    def state_dim(self):
        return int(self.manifest["schema"]["state_dim"])

    @property
    def content_hash(self):
        return self.manifest["content_hash"]

    # -- strings and metadata --------------------------------------------------------------
    def string(self, i):
        """String `i` of the interned table ("" for 0)."""
        if not 0 <= i < len(self._strings_idx) - 1:
            raise Error(f"{self.path}: string {i} out of range ({len(self._strings_idx) - 1} strings)")
        a, b = int(self._strings_idx[i]), int(self._strings_idx[i + 1])
        return bytes(self._strings[a:b]).decode("utf-8")

    def _check_episode(self, e):
        if not 0 <= e < len(self.episodes):
            raise Error(f"{self.path}: episode {e} out of range ({len(self.episodes)} episodes)")
        return int(e)

    def metadata(self, episode):
        """Episode-level metadata (a dict; {} when the source has none)."""
        e = self._check_episode(episode)
        a, b = int(self._meta_idx[e]), int(self._meta_idx[e + 1])
        try:
            return json.loads(bytes(self._meta[a:b]).decode("utf-8"))
        except ValueError as err:
            raise Error(f"{self.path}: episode {e}'s metadata is not JSON: {err}") from err

    def dataset(self, episode):
        """The name of the episode's dataset."""
        return self.datasets[int(self.episodes[self._check_episode(episode)]["dataset"])]

    def instruction(self, episode):
        """The instruction at the episode's step 0."""
        return self.string(int(self.episodes[self._check_episode(episode)]["instruction"]))

    def frame_range(self, episode):
        """(first frame id, number of frames) of the episode."""
        ep = self.episodes[self._check_episode(episode)]
        return int(ep["first_frame"]), int(ep["length"])

    def frame_instructions(self, episode):
        """Each step's instruction (it may change within an episode)."""
        first, n = self.frame_range(episode)
        return [self.string(int(k)) for k in self.frames["instruction"][first:first + n]]

    # -- arrays ----------------------------------------------------------------------------
    def _width(self, episode, kind):
        d = self.manifest["datasets"][int(self.episodes[episode]["dataset"])]
        return len(d[f"{kind}_names"])

    def actions(self, episode):
        """(T, A_dataset) float32: the episode's actions in its dataset's own width (the store's
        wider columns, which hold 0 for this dataset, left out)."""
        e = self._check_episode(episode)
        first, n = self.frame_range(e)
        return np.array(self.frames["action"][first:first + n, :self._width(e, "action")], np.float32)

    def states(self, episode):
        """(T, S_dataset) float32, as actions()."""
        e = self._check_episode(episode)
        first, n = self.frame_range(e)
        if self.state_dim == 0:
            return np.zeros((n, 0), np.float32)
        return np.array(self.frames["state"][first:first + n, :self._width(e, "state")], np.float32)

    def camera_index(self, camera):
        """A camera given by name or index -> its index in the schema."""
        if isinstance(camera, str):
            if camera not in self.cameras:
                raise Error(f"{self.path}: no camera {camera!r} (cameras: {', '.join(self.cameras) or 'none'})")
            return self.cameras.index(camera)
        if not 0 <= camera < len(self.cameras):
            raise Error(f"{self.path}: camera {camera} out of range ({len(self.cameras)} cameras)")
        return int(camera)

    def image_bytes(self, frame, camera=0):
        """The encoded image (JPEG or PNG bytes, as in the source) of `camera` at `frame`; b""
        when that frame has none."""
        c = self.camera_index(camera)
        if not 0 <= frame < len(self.frames):
            raise Error(f"{self.path}: frame {frame} out of range ({len(self.frames)} frames)")
        row = self.frames[int(frame)]
        offset, size = int(row["image_offset"][c]), int(row["image_size"][c])
        if size == 0:
            return b""
        k = int(np.searchsorted(self._part_starts, offset, side="right")) - 1
        at = offset - int(self._part_starts[k])
        data = bytes(self._parts[k][at:at + size])
        if len(data) != size:
            raise Error(f"{self.path}: frame {frame} camera {self.cameras[c]}: image runs past its part")
        return data

    def image(self, frame, camera=0):
        """The decoded image, uint8 (H, W, 3) RGB (Pillow). Raises Error when the frame has no
        image for the camera or the bytes do not decode."""
        data = self.image_bytes(frame, camera)
        if not data:
            raise Error(f"{self.path}: frame {frame} has no {self.cameras[self.camera_index(camera)]} image")
        try:
            from PIL import Image
        except ImportError as e:
            raise Error("decoding images needs Pillow (Debian: python3-pil)") from e
        try:
            with Image.open(io.BytesIO(data)) as im:
                return np.array(im.convert("RGB"))
        except OSError as e:
            raise Error(f"{self.path}: frame {frame}: image does not decode: {e}") from e

    def verify(self):
        """Hashes every file the manifest lists against its recorded xxh64 (as `vlaf store
        verify`). Returns the names that differ; empty when the store is intact."""
        bad = []
        for f in self.manifest["files"]:
            file = self._file(f["name"])
            if not os.path.exists(file) or os.path.getsize(file) != f["bytes"] or file_xxh64(file) != f["xxh64"]:
                bad.append(f["name"])
        return bad
