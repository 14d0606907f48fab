"""Remove the second release of pythonfmu's interpreter state from its Linux binary.

pythonfmu 0.7's binary (the one every pythonfmu FMU ships in ``binaries/linux64``) keeps the
embedded interpreter's state in a namespace-scope ``std::shared_ptr`` and also releases it
from an ELF destructor, ``(anonymous namespace)::onLibraryUnload()``, the last entry of its
``.fini_array``. When the library is still loaded at process exit (a host that frees its
instances without unloading the library, as FMI allows), exit first runs the static
``shared_ptr``'s destructor (registered with ``__cxa_atexit``), which frees the state; then
``_dl_fini`` runs ``onLibraryUnload()``, whose ``reset()`` decrements the reference count in
the freed block. valgrind: "Invalid read of size 4 in finalizePythonInterpreter ... 8 bytes
inside a block of size 128 free'd", the block allocated in ``pythonfmu::createInstance``.
glibc later finds the freed chunk's links overwritten and aborts the process ("corrupted
double-linked list"), typically in libgfortran's exit handler.

On unload by ``dlclose`` the two run in the other order (the ``.fini_array`` runs last entry
first, and ``__cxa_finalize`` runs from its first entry), so the static destructor alone
releases the state correctly in both cases. :func:`drop_unload_finalizer` therefore shortens
``DT_FINI_ARRAYSZ`` by that one entry, after checking that the last entry is that function.
A binary of another layout (another pythonfmu version) is left as it is.
"""

from __future__ import annotations

import io
import struct

ON_UNLOAD_SYMBOL = "_ZN12_GLOBAL__N_115onLibraryUnloadEv"
"""Mangled name of pythonfmu's ``(anonymous namespace)::onLibraryUnload()``."""

_WORD_BYTES = 8


def _fini_array_entries(elf, section) -> list[int]:
    """The addresses in ``.fini_array``, relocation addends applied (shape: one per entry)."""
    words = list(struct.unpack(f"<{section['sh_size'] // _WORD_BYTES}Q", section.data()))
    base = section["sh_addr"]
    rela = elf.get_section_by_name(".rela.dyn")
    if rela is not None:
        for rel in rela.iter_relocations():
            k, r = divmod(rel["r_offset"] - base, _WORD_BYTES)
            if r == 0 and 0 <= k < len(words) and rel["r_info_type"] == 8:  # R_X86_64_RELATIVE
                words[k] = rel["r_addend"]
    return words


def drop_unload_finalizer(binary: bytes) -> tuple[bytes, str | None]:
    """The binary without ``onLibraryUnload()`` among its finalizers.

    Parameters
    ----------
    binary : bytes
        A shared library (``binaries/linux64/<model>.so`` of a pythonfmu FMU).

    Returns
    -------
    patched : bytes
        The library with ``DT_FINI_ARRAYSZ`` one entry shorter (same length), or ``binary``
        unchanged.
    reason : str or None
        Why it was left unchanged (not a 64-bit little-endian ELF, no such symbol, the symbol
        not the last finalizer); None when patched.
    """
    from elftools.common.exceptions import ELFError
    from elftools.elf.elffile import ELFFile

    try:
        elf = ELFFile(io.BytesIO(binary))
    except ELFError as exc:
        return binary, f"not an ELF file ({exc})"
    if elf.elfclass != 64 or not elf.little_endian:
        return binary, "not a 64-bit little-endian ELF file"
    symtab = elf.get_section_by_name(".symtab") or elf.get_section_by_name(".dynsym")
    targets = [s["st_value"] for s in (symtab.get_symbol_by_name(ON_UNLOAD_SYMBOL) or [])] \
        if symtab is not None else []
    fini = elf.get_section_by_name(".fini_array")
    dynamic = elf.get_section_by_name(".dynamic")
    if not targets or fini is None or dynamic is None:
        return binary, f"no {ON_UNLOAD_SYMBOL} finalizer (another pythonfmu build?)"
    entries = _fini_array_entries(elf, fini)
    if not entries or entries[-1] not in targets:
        return binary, "onLibraryUnload() is not the last entry of .fini_array"
    patched = bytearray(binary)
    for i, tag in enumerate(dynamic.iter_tags()):
        if tag.entry.d_tag == "DT_FINI_ARRAYSZ":
            if tag.entry.d_val != len(entries) * _WORD_BYTES:
                return binary, "DT_FINI_ARRAYSZ does not match .fini_array"
            offset = dynamic["sh_offset"] + i * dynamic["sh_entsize"] + _WORD_BYTES
            struct.pack_into("<Q", patched, offset, (len(entries) - 1) * _WORD_BYTES)
            return bytes(patched), None
    return binary, "no DT_FINI_ARRAYSZ entry"


def finalizers(binary: bytes) -> list[int]:
    """The addresses the dynamic loader calls at unload (``DT_FINI_ARRAYSZ`` of them)."""
    from elftools.elf.elffile import ELFFile

    elf = ELFFile(io.BytesIO(binary))
    size = next(t.entry.d_val for t in elf.get_section_by_name(".dynamic").iter_tags()
                if t.entry.d_tag == "DT_FINI_ARRAYSZ")
    return _fini_array_entries(elf, elf.get_section_by_name(".fini_array"))[: size // _WORD_BYTES]


def symbol_address(binary: bytes, name: str = ON_UNLOAD_SYMBOL) -> int | None:
    """A symbol's address in the binary (None when it has no such symbol)."""
    from elftools.elf.elffile import ELFFile

    elf = ELFFile(io.BytesIO(binary))
    symtab = elf.get_section_by_name(".symtab") or elf.get_section_by_name(".dynsym")
    found = symtab.get_symbol_by_name(name) if symtab is not None else None
    return found[0]["st_value"] if found else None
