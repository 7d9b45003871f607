"""What the readers share: reading text in an unknown encoding, and skipping a bad channel with a warning."""

from __future__ import annotations

import re
import warnings
import zipfile
import zlib
from pathlib import Path, PurePosixPath

from ..errors import InputError, ReaderWarning
from ..trace import TraceSet

ENCODINGS = ("utf-8", "cp1252", "latin-1")  # tried in this order; latin-1 reads any byte


def decode(data: bytes) -> tuple[str, str]:
    """``(text, encoding)``: UTF-8 (a BOM dropped) if it decodes, else cp1252, else latin-1.

    cp1252 before latin-1: the two differ only in 0x80-0x9F, where latin-1 has control characters
    that no text file holds, and cp1252 has ``€``, ``–``, ``’``, ... ."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    for enc in ENCODINGS:
        try:
            return data.decode(enc), enc
        except UnicodeDecodeError:
            continue
    raise AssertionError("latin-1 decodes every byte")  # pragma: no cover


class Files:
    """The files of a test in a folder (and its ``Channel`` subfolder) or in a zip, by relative name
    (``"Channel/test.001"``, matched without case); messages name them ``test.zip:test/Channel/test.001``
    or by their path on disk."""

    def __init__(self, folder_or_zip: Path) -> None:
        self.path = folder_or_zip
        if folder_or_zip.is_file():
            try:
                self._zip: zipfile.ZipFile | None = zipfile.ZipFile(folder_or_zip)
                names = [n for n in self._zip.namelist() if not n.endswith("/")]
            except (zipfile.BadZipFile, OSError, RuntimeError, EOFError, NotImplementedError) as e:
                raise InputError(f"not a readable zip file: {e}", file=str(folder_or_zip)) from None
        else:
            self._zip = None
            try:
                names = [p.name for p in folder_or_zip.iterdir() if p.is_file()]
                names += [f"{d.name}/{p.name}" for d in folder_or_zip.iterdir()
                          if d.is_dir() and d.name.lower() == "channel" for p in d.iterdir() if p.is_file()]
            except OSError as e:
                raise InputError(f"cannot list the folder: {e.strerror}", file=str(folder_or_zip)) from None
        self.names = {n.replace("\\", "/").lower(): n for n in names}  # zips made on Windows may use "\\"

    def with_suffix(self, suffix: str) -> list[str]:
        """The names ending in ``suffix`` (any case), e.g. the ``.mme`` or ``.EV5`` of a test."""
        return sorted(n for k, n in self.names.items() if k.endswith(suffix.lower()))

    def find(self, name: str) -> str | None:
        """The file's real name for relative ``name`` (any case, ``/`` separated), or None when there is none."""
        return self.names.get(name.lower())

    def where(self, name: str) -> str:
        """``name`` as a message names it: ``test.zip:test/Channel/test.001`` in a zip, else its path on disk."""
        real = self.find(name) or name
        return f"{self.path}:{real}" if self._zip is not None else str(self.path / real)

    def read(self, name: str) -> bytes:
        """The bytes of file ``name``; InputError naming it when it is missing or cannot be read."""
        real = self.find(name)
        if real is None:
            raise InputError("missing file", file=self.where(name))
        try:
            return self._zip.read(real) if self._zip is not None else (self.path / real).read_bytes()
        except (OSError, zipfile.BadZipFile, KeyError, RuntimeError, EOFError, NotImplementedError, zlib.error) as e:
            raise InputError(f"cannot read: {e}", file=self.where(name)) from None  # incl. encrypted members

    def text(self, name: str) -> str:
        """The text of file ``name``, decoded as :func:`decode` does."""
        return decode(self.read(name))[0]


def test_folder(folder: Path, suffix: str) -> Path:
    """``folder``, or its one subfolder holding a ``suffix`` file when it has none itself (an unpacked
    download: ``v07292/v07292.EV5``)."""
    try:
        if any(f.suffix.lower() == suffix for f in folder.iterdir()):
            return folder
        subs = [d for d in folder.iterdir() if d.is_dir() and any(f.suffix.lower() == suffix for f in d.iterdir())]
    except OSError as e:
        raise InputError(f"cannot list the folder: {e.strerror}", file=str(folder)) from None
    return subs[0] if len(subs) == 1 else folder


def parent(name: str) -> str:
    """``"test/Channel/test.chn"`` -> ``"test/Channel/"``; ``"test.mme"`` -> ``""``."""
    p = str(PurePosixPath(name).parent)
    return "" if p == "." else p + "/"


def lines(text: str) -> list[str]:
    """The lines of a text split at ``\\n``, ``\\r\\n`` or ``\\r`` only (``str.splitlines`` also splits at
    U+0085, U+2028, form feeds ..., which a header value may hold)."""
    out = re.split(r"\r\n|\r|\n", text)
    return out[:-1] if out and out[-1] == "" else out


def compact(keys: list[str]) -> str:
    """``["001", "002", "003", "007"]`` -> ``"001-003, 007"`` (other keys listed as they are)."""
    out: list[str] = []
    run: list[str] = []
    for k in keys:
        if run and k.isdigit() and run[-1].isdigit() and int(k) == int(run[-1]) + 1:
            run.append(k)
            continue
        if run:
            out.append(run[0] if len(run) == 1 else f"{run[0]}-{run[-1]}")
        run = [k]
    if run:
        out.append(run[0] if len(run) == 1 else f"{run[0]}-{run[-1]}")
    return ", ".join(out)


class Skipper:
    """Collects the channels a reader could not read: ``strict`` raises the first error instead."""

    def __init__(self, file: str, strict: bool) -> None:
        self.file, self.strict = file, strict
        self.skipped: dict[str, str] = {}
        self.missing: list[str] = []
        self.errors: list[InputError] = []

    def skip(self, key: str, error: InputError, *, missing_file: bool = False) -> None:
        """Note channel ``key`` as skipped for ``error`` (raise it when ``strict``); ``missing_file``: its
        channel file is not there, which :meth:`result` warns about in one line with the others."""
        if self.strict:
            raise error
        self.skipped[key] = str(error)
        if missing_file:
            self.missing.append(key)
        else:
            self.errors.append(error)

    def result(self, traces: dict, listed: int) -> TraceSet:
        """The traces read, with a warning for what was skipped (missing channel files in one line,
        every other problem in a line of its own). If nothing could be read: the first channel's error,
        or an InputError saying that no channel file is there."""
        if not traces:
            if self.errors:
                raise self.errors[0]
            raise InputError(f"none of the {listed} listed channels has a channel file", file=self.file)
        if self.missing:
            warnings.warn(f"{self.file}: {len(self.missing)} of {listed} listed channels have no channel file "
                          f"and were skipped: {compact(self.missing)} (strict=True fails instead)",
                          ReaderWarning, stacklevel=3)
        for key, why in self.skipped.items():
            if key not in self.missing:
                warnings.warn(f"channel {key} skipped: {why}", ReaderWarning, stacklevel=3)
        return TraceSet(traces, skipped=self.skipped)
