"""Locate the data folders shipped inside the wheel (`templates/`, `c_runtime/`).

They live at the top level of the source tree and are force-included into the wheel as
``lpvgen/_data/...``, where :mod:`importlib.resources` finds them. When lpvgen is imported from a
source checkout instead (``python -c "import lpvgen"`` or ``python -m lpvgen`` in the repository root,
where the current folder comes first on ``sys.path``), ``_data`` does not exist and the top-level
folders of that checkout are used.
"""

from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

from lpvgen.runtime.errors import LpvgenError

#: A file each data folder must hold: it tells a checkout's folder from an unrelated one.
_MARKERS = {"templates": "c", "c_runtime": "lpv_runtime.h"}


def data_folder(name: str) -> Traversable:
    """Return the shipped data folder ``name`` (``"templates"`` or ``"c_runtime"``).

    Parameters
    ----------
    name : str
        Folder name as in the source tree.

    Returns
    -------
    importlib.resources.abc.Traversable
        The folder inside the installed package, or the source checkout's top-level folder.

    """
    folder = resources.files("lpvgen").joinpath("_data", name)
    if folder.is_dir():
        return folder
    checkout = Path(__file__).resolve().parents[2] / name  # lpvgen/runtime/resources.py -> the checkout
    if (checkout / _MARKERS.get(name, "")).exists() and (checkout.parent / "pyproject.toml").is_file():
        return checkout
    raise LpvgenError(
        f"lpvgen data folder '{name}' is missing from the installed package; "
        "reinstall with a non-editable `pip install .`"
    )
