"""Migration of a grid dataset to this format version, one new dataset version that rewrites only the
tables whose columns changed (`schema.tables_changed_since`) and hard-links every other file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from sacrum_data.dataset.commit import VersionPlan, commit_version, history_entry
from sacrum_data.dataset.reader import open_dataset
from sacrum_data.dataset.schema import FORMAT_VERSION, TABLES, HistoryAction, tables_changed_since
from sacrum_data.dataset.tables import sort_table


@dataclass(frozen=True)
class MigrationResult:
    """What `migrate_dataset` did."""

    root: Path
    from_format_version: int
    to_format_version: int
    version: str
    """The dataset version after the migration (the same as before when there was nothing to do)."""
    rewritten: tuple[str, ...] = ()
    """The table files written anew, in the new format."""
    linked: int = 0
    """Files the new version shares with the previous one (frames and unchanged tables, hard-linked)."""

    @property
    def migrated(self) -> bool:
        """Whether a new dataset version was written."""
        return self.from_format_version != self.to_format_version


def migrate_dataset(root: Path | str, *, tool_version: str) -> MigrationResult:
    """Write the dataset at `root` as a new version in this format version, with a `migrate` history
    entry; a dataset already in it is left as it is. Labels, splits and pixels keep their values: the
    columns the format added hold what they stood for in the older version (`FieldSpec.before`).

    Raises:
        DatasetFormatError: no readable dataset at `root` (a table that differs from dataset.json too).
        DatasetLockedError: another process is writing the dataset.
        StaleVersionError: the dataset changed while the migration was prepared.
    """
    root = Path(root)
    dataset = open_dataset(root)
    old = dataset.format_version
    if old == FORMAT_VERSION:
        return MigrationResult(root, old, old, dataset.version)
    rewrite = tables_changed_since(old)
    rewritten = {name.file for name in rewrite}
    files = dataset.manifest["files"]
    plan = VersionPlan(linked={rel: entry for rel, entry in files.items() if rel not in rewritten})
    for name in rewrite:
        plan.tables[name] = sort_table(TABLES[name], dataset.arrow_table(name))
    parameters = {"from_format_version": old, "to_format_version": FORMAT_VERSION}
    entry = history_entry(HistoryAction.MIGRATE, tool_version, parameters, [])
    entry["summary"] = (
        f"migrate: format version {old} -> {FORMAT_VERSION}; rewrote {', '.join(sorted(rewritten))}; "
        f"{len(plan.linked)} files kept (hard-linked)"
    )
    manifest = commit_version(root, plan, dataset.manifest, {}, entry)
    return MigrationResult(
        root, old, FORMAT_VERSION, manifest["dataset_version"], tuple(sorted(rewritten)), len(plan.linked)
    )
