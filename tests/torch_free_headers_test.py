#!/usr/bin/env python3
# Checks that no source under cli/ or pipeline/ includes a LibTorch header, directly or through
# a project header, so those folders compile no LibTorch translation unit.
import pathlib, re, sys, tempfile
inc = re.compile(r'^\s*#\s*include\s*([<"])([^>"]+)[>"]', re.M)

def chain(root, path, cache):
    """The include chain from `path` to a torch header, or None."""
    if path in cache: return cache[path]
    cache[path] = None
    for kind, name in inc.findall(path.read_text()):
        if name.startswith(('torch/', 'ATen/', 'c10/')):
            cache[path] = [f'<{name}>']
            return cache[path]
        p = root / name
        if kind == '"' and p.is_file():
            c = chain(root, p, cache)
            if c:
                cache[path] = [name] + c
                return cache[path]
    return None

def offenders(root):
    cache = {}
    out = []
    for folder in ('cli', 'pipeline'):
        for f in sorted((root / folder).glob('*.[ch]*')):
            c = chain(root, f, cache)
            if c: out.append(f'{f.relative_to(root)} includes LibTorch: ' + ' -> '.join(c))
    return out

# The check must see an indirect include, or it proves nothing.
with tempfile.TemporaryDirectory() as t:
    t = pathlib.Path(t)
    for name, text in {'cli/a.cc': '#include "stage/b.h"\n', 'stage/b.h': '#include "stage/c.h"\n',
                       'stage/c.h': '#include <torch/torch.h>\n', 'pipeline/ok.cc': '#include <vector>\n'}.items():
        (t / name).parent.mkdir(parents=True, exist_ok=True)
        (t / name).write_text(text)
    assert offenders(t) == ['cli/a.cc includes LibTorch: stage/b.h -> stage/c.h -> <torch/torch.h>'], offenders(t)

bad = offenders(pathlib.Path(sys.argv[1]))
print('\n'.join(bad) if bad else 'cli/ and pipeline/ include no LibTorch header')
sys.exit(1 if bad else 0)
