"""New bodies: variants of a template (prune, splice, scale, as `anymorph morph generate` makes
them), random valid variants of a family (`anymorph morph random`) and length variants of a body
(`anymorph morph lengths`), as MJCF text or files."""

import os

from . import _core


def _emit(morphs, out):
    """MJCF text of each morphology, or (out given) the paths of the files written there."""
    if out is None:
        return [m.to_mjcf() for m in morphs]
    os.makedirs(out, exist_ok=True)
    paths = []
    for m in morphs:
        path = os.path.join(os.fspath(out), m.name + ".xml")
        with open(path, "w") as f:
            f.write(m.to_mjcf())
        paths.append(path)
    return paths


def _bodies(value, key):
    if isinstance(value, str):
        return [value]
    if all(isinstance(b, str) for b in value):
        return list(value)
    raise TypeError(f"generate({key}=...): expected a body name or a list of them")


def generate(template, *, name=None, out=None, **operations):
    """A variant of `template` (a benchmark name, an MJCF path or a Morphology).

    Operations apply in the order the keywords are given, each list in its order:
      prune="bfoot" or ["bfoot", "ffoot"]   remove a body and its subtree
      splice="bshin"                        remove a body, keep its children
      scale={"bthigh": 1.2}                 scale a limb's lengths about its joint
      ops=[("prune", "bfoot"), ("scale", "fthigh", 0.8), ...]   any order, explicitly
    Returns the MJCF text, or with out=DIR writes DIR/<name>.xml and returns its path.
    anymorph.parse_mjcf(text) (or anymorph.make(path)) turns either into a body.
    """
    ops = []
    for key, value in operations.items():
        if key in ("prune", "splice"):
            ops += [(key, body, 1.0) for body in _bodies(value, key)]
        elif key == "scale":
            items = value.items() if isinstance(value, dict) else value
            ops += [("scale", body, float(f)) for body, f in items]
        elif key == "ops":
            for op in value:
                kind, body, *factor = op
                ops.append((kind, body, float(factor[0]) if factor else 1.0))
        else:
            raise TypeError(f"generate() got an unexpected keyword '{key}'; operations are "
                            "prune, splice, scale and ops (plus name, out)")
    base = template if isinstance(template, _core.Morphology) else _core.morphology(template)
    m = _core._generate(base, ops, name or base.name + "_variant")
    return _emit([m], out)[0]


def random(family, count=10, seed=1, out=None):
    """`count` random valid variants of a family's template (random prunes and splices, limb
    lengths scaled by U(0.8, 1.2)); the same seed gives the same bodies on every platform.
    Returns their MJCF texts, or with out=DIR writes the files and returns their paths."""
    return _emit(_core._random(family, count, seed), out)


def lengths(base, count=2, seed=1, spread=0.2, out=None):
    """`count` variants of `base` (a benchmark name, an MJCF path or a Morphology) with its
    structure kept and every limb's length scaled by U(1 - spread, 1 + spread), named
    "<base>_len<seed>_<k>"; the same seed gives the same bodies. Returns their MJCF texts, or
    with out=DIR writes the files and returns their paths."""
    return _emit(_core._lengths(base, count, seed, float(spread)), out)
