"""vlaforget's stores and splits, read from Python without vlaforget's binaries.

numpy is the one requirement. Images decode through Pillow (Debian's python3-pil), integrity
checks hash through xxhash (python3-xxhash), and `FrameDataset` is a torch Dataset when torch is
installed. The formats are docs/store-format.md and docs/splits.md; these classes read them the
way the C++ readers (store/store.h, splits/splits.h) do and give the same ids and arrays.
"""
from .errors import Error
from .store import Store
from .splits import Splits, SPLITS, ROLES
from .dataset import FrameDataset
from .export import save_policy_dir

__all__ = ["Error", "Store", "Splits", "SPLITS", "ROLES", "FrameDataset", "save_policy_dir"]
