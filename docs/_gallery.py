"""sphinx-gallery's hooks for the examples in examples/ (named by string in conf.py, so that
the configuration stays picklable).

Each example runs in the Sphinx process with a short command line (:data:`ARGS`) and its
``--out`` folder under ``docs/_build/gallery``; the PNGs it saves there are shown below the
code block that wrote them (:func:`saved_pngs`), as matplotlib figures left open would be.
"""

from __future__ import annotations

import builtins
import os
import shutil
from pathlib import Path

from sphinx_gallery.scrapers import figure_rst

DOCS = Path(__file__).resolve().parent
EXAMPLES = DOCS.parent / "examples"
OUT = DOCS / "_build" / "gallery"

# example -> (its arguments in the docs build, the saved PNGs to show, as globs under --out)
ARGS: dict[str, tuple[list[str], list[str]]] = {
    "custom_scene": (["--steps", "10"], ["nbo/report.png", "greedy/report.png"]),
    "small_study": (
        ["--runs", "2", "--steps", "8"],
        ["paired_location_error.png", "ecdf_location_error.png"],
    ),
    "inspect_nlp": ([], ["*.png"]),
    "fmincon_comparison": ([], []),
}


def _out(name: str) -> Path:
    return OUT / name


def reset_argv(gallery_conf, script_vars) -> list[str]:
    """The example's arguments: its entry in :data:`ARGS` and an empty ``--out`` folder
    (each example must have an entry)."""
    name = Path(script_vars["src_file"]).stem
    if name not in ARGS:  # its defaults could run for minutes in every build
        raise KeyError(f"examples/{name}.py needs its docs-build arguments in docs/_gallery.py")
    out = _out(name)
    shutil.rmtree(out, ignore_errors=True)  # a study would resume, not run, in an old folder
    out.mkdir(parents=True)
    # relative to examples/, where the example runs: its printed paths name no machine
    return [*ARGS[name][0], "--out", os.path.relpath(out, EXAMPLES)]


def give_file(gallery_conf, fname, when) -> None:
    """sphinx-gallery runs an example without ``__file__`` (for its notebooks); the examples
    find the repository from it, so it is lent, as a builtin, while one runs."""
    if fname is None:
        return
    if when == "before":  # fname is the example's name in examples/
        builtins.__file__ = str(EXAMPLES / Path(fname).name)
    elif hasattr(builtins, "__file__"):
        del builtins.__file__


def saved_pngs(block, block_vars, gallery_conf) -> str:
    """An image scraper: the PNGs of :data:`ARGS` that the example saved since the last block."""
    name = Path(block_vars["src_file"]).stem
    shown = block_vars.setdefault("nbo_shown", set())
    out = _out(name)
    found = [
        path
        for pattern in ARGS.get(name, ([], []))[1]
        for path in sorted(out.glob(pattern))
        if path not in shown
    ]
    images = []
    for path, target in zip(found, block_vars["image_path_iterator"], strict=False):
        shutil.copyfile(path, target)
        shown.add(path)
        images.append(target)
    return figure_rst(images, gallery_conf["src_dir"]) if images else ""
