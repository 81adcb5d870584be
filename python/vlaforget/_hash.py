"""xxHash64 of files, as the C++ side writes them (seed 0, 16 lower-case hex digits)."""
from .errors import Error


def file_xxh64(path):
    """Returns the hex digest of `path`'s bytes. Raises Error when xxhash is not installed."""
    try:
        import xxhash
    except ImportError as e:
        raise Error(f"{path}: checking its hash needs the xxhash module "
                    "(Debian: python3-xxhash); pass verify=False to skip the check") from e
    h = xxhash.xxh64(seed=0)
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()
