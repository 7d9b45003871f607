"""Readers of reference time histories, one module per format: :mod:`.csv` (wide and long CSV),
:mod:`.ev5` (NHTSA EV5 ASCII), :mod:`.isomme` (ISO-MME, folder or zip), :mod:`.lsdyna` (binout via
lasso-python), :mod:`.runfolder` (hingebody's own run folders). They build :class:`~hingebody.trace.Trace`\\ s;
:func:`read_reference` picks the reader from what is on disk.

Every reader checks its data and raises :class:`~hingebody.errors.InputError` naming file, channel
and row: missing channel, non-monotonic time, mixed sample rates, unknown unit, NaN runs, truncated
files. The test readers (EV5, ISO-MME) skip a channel they cannot read with a warning and read the
rest, unless asked to be ``strict``.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

from ..errors import InputError
from ..trace import Trace
from .common import test_folder
from .csv import read_csv, write_csv
from .ev5 import ev5_channels, read_ev5
from .isomme import read_isomme
from .lsdyna import read_binout, read_nodout
from .runfolder import from_result, read_run, traces_from_result

__all__ = ["ev5_channels", "from_result", "read_binout", "read_csv", "read_ev5", "read_isomme", "read_nodout",
           "read_reference", "read_run", "traces_from_result", "write_csv"]


def read_reference(path: str | Path, *, strict: bool = False) -> dict[str, Trace]:
    """Traces of a reference, whatever its format: the reader is picked from what is on disk.

    Parameters
    ----------
    path : str or Path
        A CSV file (:func:`read_csv`); an EV5 folder, ``.EV5`` file or zip (:func:`read_ev5`); an
        ISO-MME folder, ``.mme``/``.chn`` file or zip (:func:`read_isomme`); one channel file of
        either (``v10146.093``, ``Channel/test.002``); or a folder written by ``hingebody simulate
        --out`` (:func:`read_run`).
    strict : bool
        Fail on a channel that cannot be read instead of skipping it with a warning (tests only).

    Returns
    -------
    dict of str to Trace
        Keyed as the format's reader keys them.

    Raises
    ------
    InputError
        No such path, or nothing hingebody can read, naming the file.

    Examples
    --------
    >>> sorted(read_reference("tests/golden/gcm_ece_r33.csv"))
    ['B_pillar_bot: acceleration x CFC60', 'FW_center: displacement x']
    """
    p = Path(path)
    if p.is_file():
        traces = _read_file(p, strict)
    elif p.is_dir():
        traces = _read_folder(p, strict)
    else:
        raise InputError("no such file or folder", file=str(p))
    if traces is None:
        raise InputError("not a reference: expected a .csv file, an EV5 folder, .EV5 file or zip, an ISO-MME "
                         "folder, .mme file or zip, or a folder written by 'hingebody simulate --out'", file=str(p))
    return traces


def _read_file(p: Path, strict: bool) -> dict[str, Trace] | None:
    """The traces of a reference file, by its suffix or, for a zip, by what it holds; None if none fits."""
    suffix = p.suffix.lower()
    if suffix == ".csv":
        return read_csv(p)
    if suffix == ".ev5":
        return read_ev5(p, strict=strict)
    if suffix in (".mme", ".chn"):
        return read_isomme(p, strict=strict)
    if suffix[1:].isdigit():  # one channel file of a test
        return _one_channel(p, strict)
    if zipfile.is_zipfile(p):
        return _read_zip(p, strict)
    return None


def _read_zip(p: Path, strict: bool) -> dict[str, Trace] | None:
    """The traces of a zipped ISO-MME or EV5 test; None if the zip holds neither."""
    try:
        with zipfile.ZipFile(p) as z:
            names = [n.lower() for n in z.namelist()]
    except (zipfile.BadZipFile, OSError, RuntimeError, EOFError, NotImplementedError) as e:
        raise InputError(f"not a readable zip file: {e}", file=str(p)) from None
    if any(n.endswith(".mme") for n in names):
        return read_isomme(p, strict=strict)
    if any(n.endswith(".ev5") for n in names):
        return read_ev5(p, strict=strict)
    return None


def _read_folder(p: Path, strict: bool) -> dict[str, Trace] | None:
    """The traces of an EV5 or ISO-MME test folder or of a run folder; None if it is none of them."""
    if test_folder(p, ".ev5") != p or any(f.suffix.lower() == ".ev5" for f in p.iterdir()):
        return read_ev5(p, strict=strict)
    if test_folder(p, ".mme") != p or any(f.suffix.lower() == ".mme" for f in p.iterdir()):
        return read_isomme(p, strict=strict)
    if (p / "traces.csv").is_file():
        return read_run(p)
    return None


def _one_channel(p: Path, strict: bool) -> dict[str, Trace]:
    """The channel of one channel file: ``v10146.093`` beside its ``v10146.EV5``, or ``test.002`` in the
    ``Channel`` folder of an ISO-MME test (read with its test, for an explicit time reference)."""
    header = next((f for f in p.parent.iterdir() if f.suffix.lower() == ".ev5" and f.stem.lower() == p.stem.lower()),
                  None)
    if header is not None:
        return read_ev5(header, channels=[p.suffix[1:]])
    if p.parent.name.lower() == "channel":
        test = read_isomme(p.parent.parent, strict=strict)
        mine = {k: tr for k, tr in test.items() if Path(tr.source.get("file", "")).name.lower() == p.name.lower()}
        if mine:
            return mine
        why = [w for w in test.skipped.values() if p.name.lower() in w.lower()]
        raise InputError(why[0] if why else "not a channel file of the test's .chn list", file=str(p))
    raise InputError("a channel file, but no vNNNNN.EV5 header beside it nor an ISO-MME Channel folder around it",
                     file=str(p))

