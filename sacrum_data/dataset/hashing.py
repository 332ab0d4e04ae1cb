"""The checksums of a dataset: file sha256, the content hash that is its version, the manifest's own."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

MANIFEST_CHECKSUM_KEY = "manifest_sha256"
"""dataset.json cannot list its own hash, so it carries a checksum of the rest of its content."""


def hash_file(path: Path | str) -> str:
    """The sha256 of a file as lowercase hex, read in chunks (the file is never loaded whole)."""
    with open(path, "rb") as stream:
        return hashlib.file_digest(stream, "sha256").hexdigest()


def hash_content(file_hashes: Mapping[str, str]) -> str:
    """The dataset version: sha256 over the sorted (relative path, sha256) of every data file.

    Timestamps and history are not part of it, so the same data gives the same version.

    Args:
        file_hashes: relative POSIX path -> sha256 hex of every data file (not dataset.json).
    """
    digest = hashlib.sha256()
    for relpath in sorted(file_hashes):
        digest.update(f"{relpath}\0{file_hashes[relpath]}\n".encode())
    return digest.hexdigest()


def dump_manifest(manifest: Mapping[str, Any]) -> str:
    """dataset.json's text as the writer writes it: 2-space indent, ASCII, key order kept, newline."""
    return json.dumps(manifest, indent=2, ensure_ascii=True, allow_nan=False) + "\n"


def hash_manifest(manifest: Mapping[str, Any]) -> str:
    """The checksum stored under MANIFEST_CHECKSUM_KEY: sha256 of the rest, as sorted compact JSON."""
    rest = {key: value for key, value in manifest.items() if key != MANIFEST_CHECKSUM_KEY}
    text = json.dumps(rest, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()
