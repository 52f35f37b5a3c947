"""Sphinx configuration of the course site: ``make docs`` builds it into build/docs/html.

Before Sphinx reads anything, this file writes the pages that come from elsewhere in the
repository (all three folders are ignored by git and rewritten at every build):

* ``docs/notebooks/``: one page per numbered notebook of notebooks/. Where
  results/notebooks/ holds a copy executed by ``make reproduce`` whose code cells are the
  stored notebook's, the page is the stored notebook with that copy's outputs; otherwise
  it is the stored notebook without outputs, with a note saying why. Notebooks are never
  executed here (``nb_execution_mode = "off"``).
* ``docs/course/``: one page per course/*.md (the lecturer's pack), each including its file,
  when course/ has any; the pack's Python files (templates, solutions, autograder) stay out.
* ``docs/api/``: autosummary's page per module of src/pdmap (templates in docs/_templates/).
"""

from __future__ import annotations

import ast
import copy
import importlib.util
import json
import re
import shutil
import sys
import tomllib
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
PACKAGE = ROOT / "src" / "pdmap"
sys.path.insert(0, str(ROOT / "src"))  # document this checkout's source, not an installed copy

project = "pdmap"
author = "pdmap developers"
copyright = "pdmap developers, MIT licence"
release = version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]

extensions = ["myst_nb", "sphinx.ext.autodoc", "sphinx.ext.autosummary"]
templates_path = ["_templates"]
exclude_patterns = ["_build", "**/.ipynb_checkpoints"]
suppress_warnings: list[str] = []  # none: every warning is an error (make docs: -W)

# --- notebooks and Markdown (myst-nb, myst-parser)
nb_execution_mode = "off"  # pages show the outputs make reproduce wrote, or none
nb_merge_streams = True
nb_ipywidgets_js: dict[str, dict[str, str]] = {}  # no widget scripts from elsewhere
myst_enable_extensions = ["dollarmath"]  # the notebooks' $...$ and $$...$$
myst_heading_anchors = 3  # README's links to its own sections (#bring-your-own-robot)

# --- API reference (autodoc, autosummary)
autosummary_generate = True
autodoc_default_options = {
    "members": True,
    "show-inheritance": True,
    # each object on the page of the module that defines it: an __all__ may list names
    # kept for old import paths (pdmap.acquisition.session) or re-exported (pdmap.som)
    "ignore-module-all": True,
}
autodoc_member_order = "bysource"
autodoc_typehints_format = "short"
# the device libraries, only where one is not installed (pyrealsense2 has no wheel off x86_64),
# and every __main__ module: autosummary imports each submodule, and python -m pdmap's would
# run the command on Sphinx's arguments
autodoc_mock_imports = [
    name
    for name in ("pyrealsense2", "Phidget22", "rerun")
    if importlib.util.find_spec(name) is None
] + [
    ".".join(p.relative_to(ROOT / "src").with_suffix("").parts)
    for p in sorted(PACKAGE.rglob("__main__.py"))
]

# --- HTML
html_theme = "sphinx_book_theme"
html_title = "pdmap: the course"
html_last_updated_fmt = None
html_show_sphinx = False
html_theme_options = {
    "home_page_in_toc": True,
    "show_navbar_depth": 1,
    "collapse_navbar": True,  # each page's sidebar lists the other branches closed: a third of the build
    "show_toc_level": 2,
    "use_download_button": True,  # each page's source: the notebook a page shows, .md, .rst
    "use_fullscreen_button": False,
}


# --- the pages written before the build ------------------------------------------------


def _write(path: Path, text: str) -> None:
    """Write only what changed, so that Sphinx rebuilds only the pages that did."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)


def _refresh(folder: Path, pages: dict[str, str]) -> None:
    """``folder`` holds exactly ``pages`` (file name -> text) afterwards."""
    for old in folder.glob("*") if folder.is_dir() else []:
        if old.name not in pages:
            shutil.rmtree(old) if old.is_dir() else old.unlink()
    for name, text in pages.items():
        _write(folder / name, text)


def _is_injected(cell: dict) -> bool:
    return "injected-parameters" in cell.get("metadata", {}).get("tags", [])


def _code(cells: list[dict]) -> list[str]:
    return ["".join(c["source"]) for c in cells if c["cell_type"] == "code" and not _is_injected(c)]


def _note(text: str) -> dict:
    return {
        "cell_type": "markdown",
        "id": "pdmap-docs-note",
        "metadata": {},
        "source": f"```{{note}}\n{text}\n```",
    }


def notebook_page(stored: Path, executed: Path) -> tuple[dict, str | None]:
    """The notebook a page shows, and why it has no outputs (None when it has them).

    The stored notebook's cells with the outputs of ``executed`` when that copy ran the
    same code cells (its markdown may be older: the stored text wins); papermill's
    injected-parameters cell, if any, is kept after the parameters cell. Progress-bar
    widgets are left out: a static page cannot show them.
    """
    nb = json.loads(stored.read_text())
    why = f"`results/notebooks/{executed.name}` is missing: `make reproduce` writes it."
    if executed.is_file():
        ran = json.loads(executed.read_text())
        why = None
        if _code(ran["cells"]) != _code(nb["cells"]):
            why = (
                f"`results/notebooks/{executed.name}` ran other code (an earlier version of "
                "this notebook): `make reproduce` runs it again."
            )
    if why is not None:
        text = f"This page shows the notebook as stored, without outputs: {why}"
        nb["cells"].insert(1, _note(text))
        return nb, why
    code = iter(c for c in ran["cells"] if c["cell_type"] == "code" and not _is_injected(c))
    injected = [c for c in ran["cells"] if _is_injected(c)]
    cells = []
    for cell in nb["cells"]:
        shown = _without_widgets(next(code)) if cell["cell_type"] == "code" else cell
        cells.append(shown)
        if "parameters" in shown["metadata"].get("tags", []):
            cells += injected
    nb["cells"] = cells
    nb["metadata"] = {k: v for k, v in ran["metadata"].items() if k != "widgets"}
    return nb, None


def _without_widgets(cell: dict) -> dict:
    widget = "application/vnd.jupyter.widget-view+json"
    if not any(widget in o.get("data", {}) for o in cell.get("outputs", [])):
        return cell
    cell = copy.deepcopy(cell)
    cell["outputs"] = [o for o in cell["outputs"] if widget not in o.get("data", {})]
    return cell


def write_notebooks() -> None:
    pages, stored_only = {}, []
    for stored in sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")):
        nb, why = notebook_page(stored, ROOT / "results" / "notebooks" / stored.name)
        pages[stored.name] = json.dumps(nb, indent=1, ensure_ascii=False) + "\n"
        if why is not None:
            stored_only.append(stored.stem)
    _refresh(DOCS / "notebooks", pages)
    if stored_only:  # printed, not logged: make docs runs Sphinx quiet (-q)
        print(
            f"docs: {len(stored_only)} of {len(pages)} notebooks shown without outputs "
            f"({', '.join(stored_only)}): make reproduce executes them"
        )


COURSE_PAGE = """\
% Written by docs/conf.py at each build: course/{name} as a page of the site.

```{{include}} ../../course/{name}
:relative-images:
```
"""


def write_course() -> list[str]:
    """One page per course/*.md, README first; returns their names, without .md."""
    files = sorted((ROOT / "course").glob("*.md"), key=lambda p: (p.name != "README.md", p.name))
    _refresh(DOCS / "course", {p.name: COURSE_PAGE.format(name=p.name) for p in files})
    return [p.stem for p in files]


def course_toctree(_app, docname: str, source: list[str]) -> None:
    """Add the course pages to the home page's contents (source-read)."""
    if docname == "index" and COURSE:
        entries = "\n".join(f"course/{name}" for name in COURSE)
        source[0] += f"\n```{{toctree}}\n:maxdepth: 1\n:caption: Course\n\n{entries}\n```\n"


# --- what the API pages list (read from the source, nothing imported) -----------------


def _module_file(module: str) -> Path:
    path = ROOT / "src" / Path(*module.split("."))
    return path / "__init__.py" if path.is_dir() else path.with_suffix(".py")


def _tree(module: str) -> ast.Module:
    return ast.parse(_module_file(module).read_text())


def where_defined(module: str, name: str) -> tuple[str, bool]:
    """The full name of ``module``'s ``name`` where it is defined (following ``from ...
    import``), and whether it is a class or a function there (not data)."""
    body = _tree(module).body
    for node in body:
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            for alias in node.names:
                if (alias.asname or alias.name) == name:
                    if node.module.split(".")[0] == "pdmap":
                        return where_defined(node.module, alias.name)
                    return f"{node.module}.{alias.name}", True
    defs = (ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)
    return f"{module}.{name}", any(isinstance(n, defs) and n.name == name for n in body)


def reexports(module: str) -> dict[str, list[str]]:
    """The names of ``module.__all__`` defined elsewhere, as their full names there:
    ``{"code": classes and functions, "data": the rest}``, each in __all__'s order."""
    listed: list[str] = []
    for node in _tree(module).body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "__all__" for t in node.targets
        ):
            listed = ast.literal_eval(node.value)
    found: dict[str, list[str]] = {"code": [], "data": []}
    for name in listed:
        full, code = where_defined(module, name)
        if full != f"{module}.{name}":
            # relative to the module when inside it: autosummary warns about a full name
            # that starts with the current module's
            found["code" if code else "data"].append(full.removeprefix(f"{module}."))
    return found if found["code"] or found["data"] else {}


def left_out() -> list[str]:
    """Modules without a page: the old import paths (each says where it moved) and _repo."""
    moved = [
        f"pdmap.{p.stem}"
        for p in sorted(PACKAGE.glob("*.py"))
        if re.search(r"Moved to :mod:`pdmap\.", p.read_text())
    ]
    return [*moved, "pdmap._repo"]


def modules() -> list[str]:
    """Every module with a page, by full name."""
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(ROOT / "src").with_suffix("").parts
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    skip = left_out()
    return [n for n in names if n not in skip and not any(p.startswith("_") for p in n.split("."))]


autosummary_context = {
    "pdmap_left_out": left_out(),
    "pdmap_reexports": {m: found for m in modules() if (found := reexports(m))},
}

write_notebooks()
COURSE = write_course()


def setup(app):
    app.connect("source-read", course_toctree)
    return {"parallel_read_safe": True}
