"""Every writer on a full disk: an error, the previous file intact, no temporary left.

A full disk is simulated with a file-size limit (``RLIMIT_FSIZE``, as ``ulimit -f`` sets
it) in a child process: past it, a write fails with ``EFBIG`` as it would with
``ENOSPC``. Each writer first writes a small file, then, under the limit, a large one.
"""

import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux limits")

CHILD = textwrap.dedent(
    """
    import resource, signal, sys
    from pathlib import Path
    import numpy as np
    from pdmap import SOM, atomic
    from pdmap._repo import tables
    from pdmap.acquisition.datasets import Dataset, write_dataset

    folder, writer = Path(sys.argv[1]), sys.argv[2]
    rng = np.random.default_rng(0)

    def data(n):
        return np.column_stack([rng.uniform(0, 100, (n, 2)), rng.uniform(120, 140, n),
                                rng.uniform(-0.005, 0.005, n)])

    small, large = data(20), data(60_000)
    som_small = SOM(3, 3, seed=0).fit(small, epochs=1)
    som_large = SOM(30, 30, seed=0).fit(small, epochs=1)
    writers = {
        "dataset": lambda X: write_dataset(folder / "d.csv", Dataset(X)),
        "map": lambda X: (som_small if len(X) == 20 else som_large).save(folder / "m.npz"),
        "table": lambda X: tables.write([{"a": float(v)} for v in X[:, 0]], folder / "t.csv"),
        "json": lambda X: atomic.write_json(folder / "r.json", {"x": X[:, 0].tolist()}),
    }
    write = writers[writer]
    target = write(small) or next(p for p in folder.iterdir() if not p.name.startswith("."))
    before = Path(target).read_bytes() if Path(target).exists() else None
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails instead
    resource.setrlimit(resource.RLIMIT_FSIZE, (20_000, 20_000))
    try:
        write(large)
    except OSError as error:
        print("refused", error.errno)
    else:
        print("written")
    files = sorted(p.name for p in folder.iterdir())
    print(",".join(files))
    print(Path(target).read_bytes() == before)
    """
)


@pytest.mark.parametrize("writer", ["dataset", "map", "table", "json"])
def test_a_full_disk_refuses_the_write_and_keeps_the_previous_file(tmp_path, writer):
    result = subprocess.run(
        [sys.executable, "-c", CHILD, str(tmp_path), writer],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    refused, files, intact = result.stdout.split("\n")[:3]
    assert refused.startswith("refused"), result.stdout
    assert not [f for f in files.split(",") if f.startswith(".")], files  # no temporary left
    assert intact == "True"
