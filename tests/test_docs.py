"""The course site (``make docs``) builds from a fresh copy of the repository, warnings as errors.

The copy has the repository's tracked files and its new ones not ignored by git, so no
executed notebooks: every notebook page comes from the stored notebook, except two for which
the test writes an executed copy (one with outputs, one of other code) to check both ways.
"""

import base64
import html
import inspect
import json
import re
import shutil
import subprocess
import sys

import pytest

import pdmap
from pdmap._repo import paths

#: A 1x1 PNG, the "figure" of the copy of notebook 00 that the test calls executed.
PIXEL = base64.b64encode(
    bytes.fromhex(
        "89504e470d0a1a0a0000000d4948445200000001000000010806000000"
        "1f15c4890000000d49444154789c6360f8cfc0f01f0005000201e5270de1"
        "0000000049454e44ae426082"
    )
).decode()


def _text(page):
    """A page's text: tags removed, entities decoded, typographic quotes plain, spaces one."""
    text = html.unescape(re.sub(r"<[^>]+>", " ", page.read_text()))
    return " ".join(text.replace("\u2019", "'").replace("\u2018", "'").split())


def _plain(markdown):
    return " ".join(markdown.replace("`", "").split())


def _first_heading(markdown):
    return _plain(next(line for line in markdown.splitlines() if line.startswith("# "))[2:])


def _code_cells(nb):
    return [c for c in nb["cells"] if c["cell_type"] == "code"]


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The repository's files copied, two notebooks 'executed', the site built with -W."""
    repo = tmp_path_factory.mktemp("repo")
    ls_files = ["git", "-C", str(paths.ROOT), "ls-files", "-z", "-co", "--exclude-standard"]
    listed = subprocess.run(ls_files, capture_output=True, check=True).stdout.decode()
    for name in filter(None, listed.split("\0")):
        source = paths.ROOT / name
        if source.is_file():  # a tracked file deleted in the work tree is not copied
            (repo / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, repo / name)
    assert not (repo / "results" / "notebooks").exists(), "executed notebooks are not copied"
    executed = repo / "results" / "notebooks"
    executed.mkdir(parents=True)
    # 00 as if executed: its first code cell printed a line and drew a figure
    nb = json.loads((repo / "notebooks" / "00_overview.ipynb").read_text())
    _code_cells(nb)[0]["outputs"] = [
        {"output_type": "stream", "name": "stdout", "text": ["printed by the executed copy\n"]},
        {"output_type": "display_data", "metadata": {}, "data": {"image/png": PIXEL}},
    ]
    (executed / "00_overview.ipynb").write_text(json.dumps(nb))
    # 01 executed from other code: its page must not show these outputs
    nb = json.loads((repo / "notebooks" / "01_kinematics.ipynb").read_text())
    _code_cells(nb)[0]["source"] = ["results_dir: str = 'elsewhere'\n"]
    _code_cells(nb)[0]["outputs"] = [
        {"output_type": "stream", "name": "stdout", "text": ["printed by other code\n"]}
    ]
    (executed / "01_kinematics.ipynb").write_text(json.dumps(nb))
    out = repo / "build" / "docs" / "html"
    result = subprocess.run(
        [sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-j", "1", "-E",
         "-q", "-d", str(repo / "build" / "docs" / "doctrees"), "docs", str(out)],
        cwd=repo,
        capture_output=True,
        text=True,
        check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stdout + result.stderr
    assert "WARNING" not in result.stderr, result.stderr
    return repo, out, result.stdout


def test_the_home_page_lists_every_page(site):
    """Every notebook and top page from the home page; the package's reference from the API
    page (the sidebar lists only the open page's branch: conf.py's collapse_navbar)."""
    repo, out, _ = site
    home = (out / "index.html").read_text()
    for notebook in sorted((repo / "notebooks").glob("[0-9][0-9]_*.ipynb")):
        assert f'href="notebooks/{notebook.stem}.html"' in home, notebook.name
    for page in ("README.html", "lab.html", "reliability.html", "package.html", "api.html"):
        assert f'href="{page}"' in home, page
    assert 'href="api/pdmap.html"' in (out / "api.html").read_text()


def test_every_notebook_has_a_page_with_its_first_heading(site):
    repo, out, _ = site
    notebooks = sorted((repo / "notebooks").glob("[0-9][0-9]_*.ipynb"))
    assert len(notebooks) >= 9
    for notebook in notebooks:
        cells = json.loads(notebook.read_text())["cells"]
        page = out / "notebooks" / f"{notebook.stem}.html"
        assert page.is_file(), page
        assert _first_heading("".join(cells[0]["source"])) in _text(page), notebook.name


def test_a_notebook_shows_the_outputs_of_its_executed_copy_when_that_ran_its_code(site):
    _, out, printed = site
    executed = out / "notebooks" / "00_overview.html"
    assert "printed by the executed copy" in _text(executed)
    assert re.search(r'<img[^>]+src="\.\./_images/[0-9a-f]+\.png"', executed.read_text())
    assert "without outputs" not in _text(executed)
    other_code = _text(out / "notebooks" / "01_kinematics.html")
    assert "printed by other code" not in other_code
    assert "ran other code" in other_code
    missing = _text(out / "notebooks" / "02_data_collection.html")
    assert "This page shows the notebook as stored, without outputs" in missing
    assert "02_data_collection.ipynb is missing: make reproduce writes it" in missing
    assert "00_overview" not in printed.split("without outputs")[-1]
    assert "01_kinematics, 02_data_collection" in printed


def test_math_and_figures_of_the_notebooks_reach_the_page(site):
    _, out, _ = site
    page = (out / "notebooks" / "01_kinematics.html").read_text()
    assert 'class="math' in page, "the notebooks' $...$ is math"
    assert (out / "_images").is_dir()
    assert not list(out.rglob("*.ipynb_checkpoints"))


def test_the_api_reference_documents_the_docstrings(site):
    _, out, _ = site
    page = out / "api" / "pdmap.som.estimator.html"
    assert 'id="pdmap.som.estimator.SOM.complete"' in page.read_text()
    docstring = _plain(inspect.getdoc(pdmap.SOM.complete).split("\n\n")[0])
    assert docstring in _text(page)
    # import pdmap's names link to where they are documented
    top = (out / "api" / "pdmap.html").read_text()
    assert 'href="pdmap.som.estimator.html#pdmap.som.estimator.SOM"' in top
    assert 'href="pdmap.acquisition.schema.html#pdmap.acquisition.schema.PLANAR"' in top


def test_every_public_module_has_a_page_and_the_old_import_paths_none(site):
    repo, out, _ = site
    src = repo / "src"
    moved = {
        p.stem for p in (src / "pdmap").glob("*.py") if "Moved to :mod:`pdmap." in p.read_text()
    }
    assert len(moved) >= 25
    public = []
    for path in sorted((src / "pdmap").rglob("*.py")):
        parts = path.relative_to(src).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        private = any(p.startswith("_") for p in name.split("."))
        if private or (len(parts) == 2 and parts[1] in moved):
            assert not (out / "api" / f"{name}.html").exists(), name
        else:
            public.append(name)
    for sub in ("som", "analysis", "acquisition", "physics", "drawing", "hardware"):
        assert f"pdmap.{sub}" in public
    for name in public:
        page = out / "api" / f"{name}.html"
        assert page.is_file(), name
        assert f'id="module-{name}"' in page.read_text(), name


def test_the_readme_and_the_course_are_pages(site):
    repo, out, _ = site
    readme = out / "README.html"
    assert _first_heading((repo / "README.md").read_text()) in _text(readme)
    assert re.search(r'<img[^>]+src="_images/fig2\.png"', readme.read_text())
    course = sorted((repo / "course").glob("*.md"))
    for md in course:
        page = out / "course" / f"{md.stem}.html"
        assert page.is_file(), md.name
        assert _first_heading(md.read_text()) in _text(page), md.name
    home = (out / "index.html").read_text()
    if (repo / "course" / "README.md").is_file():
        assert 'href="course/README.html"' in home
    else:
        assert not (out / "course").exists()
    assert not list(out.rglob("solutions*")), "the worked solutions stay off the site"
